"""cardiac: run, record, compare and report beating-heart tracking experiments.

Typical session (from any directory, after `. scripts/env.sh` in the workspace):

  cardiac compare                          # both controllers on bags/benchmark_heart, table + report
  cardiac suite                            # every controller on every suite bag + the phantom, one table
  cardiac sweep                            # bags x controllers x a gain grid on a Dask LocalCluster, cached
  cardiac run --controller mpc_controller  # one run, recorded to runs/<timestamp>/mpc_controller/bag
  cardiac run --preset short --set output_regulator.default.observer_decay_rate=3.0
  cardiac params output_regulator          # the parameters a node declares (names for --set)
  cardiac report runs/<timestamp>          # markdown + PNG figures from the recorded bags
  cardiac bag info runs/<timestamp>/output_regulator/bag
  cardiac bag play bags/short_heart        # republish a bag at its recorded pace (--rate, --loop, --clock)
  cardiac topic list | echo /heart/poi | hz /joint_states   # live graph (same ROS_DOMAIN_ID)
  cardiac import data.csv bags/my_heart --units mm --rate 257   # user data -> heart bag
  cardiac faults --fault kill_controller --controller output_regulator   # fault campaign

Every run starts heart_source, frequency_estimator, robot_sim, one controller and bag_recorder
as separate processes over DDS (found through the ament index, as `ros2 run` does), on loopback
(ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST) and a fresh ROS_DOMAIN_ID unless you set one.
Parameters: config/<node>.yaml and config/phantom.yaml, then the preset
(config/experiments/<name>.yaml), then --set NODE.PARAM=VALUE; a name the node does not declare
stops the run before it starts (exit 2, with the closest names; `cardiac params NODE` lists them).
Works from any directory: relative paths are yours, bags not found there are the bundled ones
(share/heart_motion_pkg/bags), outputs go to runs/... there. Lockstep (deterministic) by
default; --wall-clock for latency measurements.

Exit codes: 0 ok, 2 bad usage or bad input (bag, preset, parameter), 3 a node crashed or
stalled, 4 the recorder lost messages, 5 a controller missed its accuracy bar (compare --check),
6 the safety supervisor had to act (the robot's safe state: envelope 3 mm around the measured
POI, workspace, speed, acceleration, stale or non-finite commands, heart data stopped, controller
failure; run and compare print the events and the largest tip-to-POI distance), or the run
diverged: its recorded tip went more than 1 mm past that envelope (grown by the latest sample's
age) whatever the supervisor said, e.g. with robot_sim.safety.enabled=false (DIVERGED in the
message: how far, when); also `cardiac suite` when a controller diverged or needed the supervisor; 5 also `cardiac faults` when a row broke an invariant, 130 Ctrl-C; `cardiac import` returns heart_bag_tool's codes (1 bad input file, 2 bad usage).
"""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
import threading

from .cardiac_commands import (  # _experiment_from_args, _names: the handlers' helpers, as before
    _experiment_from_args,  # noqa: F401
    _names,  # noqa: F401
    cmd_bag,
    cmd_compare,
    cmd_faults,
    cmd_import,
    cmd_params,
    cmd_report,
    cmd_run,
    cmd_suite,
    cmd_sweep,
    cmd_topic,
)
from .experiment import CONTROLLERS, ExperimentError
from .runner import EXIT_BAD_INPUT


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='cardiac',
        description=__doc__.split('\n\n')[0],
        epilog=__doc__.split('\n\n', 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')
    _add_graph_run_commands(sub)
    _add_case_table_commands(sub)
    _add_tool_commands(sub)
    return parser


def _experiment_args(p, single: bool) -> None:
    """The options of a run from a preset (``cardiac run``, ``cardiac compare``)."""
    p.add_argument(
        '--preset',
        default='benchmark',
        help='experiment preset: a name in config/experiments/ or a .yaml path (default: benchmark)',
    )
    p.add_argument('--bag', help='heart bag to replay (overrides the preset), e.g. bags/short_heart')
    if single:
        p.add_argument('--controller', choices=CONTROLLERS, help="controller (default: the preset's)")
    else:
        p.add_argument('--controllers', help="comma-separated controllers (default: the preset's)")
    p.add_argument('--duration', type=float, help='simulated seconds (default: the whole bag)')
    p.add_argument('--rate', type=float, help='control rate [Hz] (default 1000; 257 works)')
    p.add_argument(
        '--wall-clock',
        action='store_true',
        help='wall-clock mode instead of lockstep (not deterministic; the lockstep gains do not '
        'tolerate the 2-5 ms DDS loop latency: --preset wall_clock has gains that do)',
    )
    p.add_argument(
        '--set',
        action='append',
        metavar='NODE.PARAM=VALUE',
        help='override a node parameter, e.g. output_regulator.default.observer_decay_rate=3.0 '
        '(repeatable; `cardiac params NODE` lists the names; an undeclared name is exit 2)',
    )
    p.add_argument('--out', help='output directory (default: runs/<UTC timestamp>[/<controller>])')


def _case_selection_args(p) -> None:
    """Which cases of a suite / sweep file run (``cardiac suite``, ``cardiac sweep``)."""
    p.add_argument('--bags', help='comma-separated scenarios (bag names) to run (default: all)')
    p.add_argument('--controllers', help='comma-separated controllers to run (default: all)')


def _every_case_set_arg(p) -> None:
    p.add_argument(
        '--set',
        action='append',
        metavar='NODE.PARAM=VALUE',
        help='override a node parameter in every case (repeatable)',
    )


def _add_graph_run_commands(sub) -> None:
    """run, compare: the real graph, one run per controller of a preset."""
    p = sub.add_parser(
        'run',
        help='run the graph once with one controller and record it',
        description='Start the five nodes, record every topic to <out>/bag, score the run.',
    )
    _experiment_args(p, single=True)
    p.add_argument('--quiet', action='store_true', help='no progress lines')
    p.set_defaults(func=cmd_run)

    p = sub.add_parser(
        'compare',
        help='run each controller on the same bag, print the table, write the report',
        description='Runs every controller of the preset (or --controllers) on the same heart bag '
        'and prints RMS/peak tracking error [mm], torque effort, estimator error '
        'and real-time factor; writes <out>/report.md with figures.',
    )
    _experiment_args(p, single=False)
    p.add_argument('--no-report', action='store_true', help='only the table')
    p.add_argument(
        '--check',
        action='store_true',
        help='exit 5 if a controller misses its accuracy bar (regulator 0.15 mm RMS after transient)',
    )
    p.set_defaults(func=cmd_compare)


def _add_case_table_commands(sub) -> None:
    """suite, sweep, faults: many cases, one table."""
    p = sub.add_parser(
        'suite',
        help='every controller on every suite bag and the recorded phantom: one table',
        description='Scores every case of the suite (config/experiments/suite.yaml: bags x controllers '
        '+ extra cases) through the offline core loop (equal to the lockstep graph) or, with --graph, '
        'the real ROS graph: RMS / peak error after the transient, against the truth or (recordings) '
        'the measured POI, dynamic torque, estimator error where the truth is known, diverged. '
        'Writes table.txt, table.md and results.csv to --out; exit 6 if a controller diverged.',
    )
    p.add_argument(
        '--suite', default='suite', help='suite file: a name in config/experiments/ or a .yaml path'
    )
    _case_selection_args(p)
    p.add_argument('--duration', type=float, help='simulated seconds per case (default: each whole bag)')
    p.add_argument('--rate', type=float, help="control rate [Hz] (default: the suite file's, 1000)")
    p.add_argument('--graph', action='store_true', help='run the cases through the real ROS graph (slow)')
    p.add_argument(
        '--jobs',
        type=int,
        default=1,
        help='offline cases run on a Dask LocalCluster of this many processes (default 1: in this process)',
    )
    _every_case_set_arg(p)
    p.add_argument('--out', help='output directory (default: runs/suite-<UTC timestamp>)')
    p.add_argument('--cache', help='reuse / store case results in this directory (default: no cache)')
    p.add_argument('--scheduler', help='run the offline cases on the Dask cluster at tcp://HOST:PORT')
    p.set_defaults(func=cmd_suite)

    p = sub.add_parser(
        'sweep',
        help='a grid of cases (bags x controllers x parameters) on a Dask cluster: table + figures',
        description='Expands the sweep file (config/experiments/gain_sweep.yaml by default; '
        'suite.yaml is the suite as a sweep) into cases, runs them through the offline core loop on a '
        'Dask LocalCluster bound to 127.0.0.1 (or --scheduler tcp://HOST:PORT), reuses cached results '
        '(keyed by the inputs, the bag content and the code version), prints the table grouped by '
        'scenario and writes results.csv, table.txt/.md and figures to --out. A failing case is a row.',
    )
    p.add_argument(
        '--sweep', default='gain_sweep', help='sweep file: a name in config/experiments/ or a .yaml'
    )
    _case_selection_args(p)
    p.add_argument(
        '--grid',
        action='append',
        metavar='NODE.PARAM=V1,V2',
        help='add a grid axis, e.g. output_regulator.observer_decay_rate=2,3,4 (repeatable)',
    )
    p.add_argument('--duration', type=float, help="simulated seconds per case (default: the file's)")
    p.add_argument('--rate', type=float, help="control rate [Hz] (default: the sweep file's)")
    p.add_argument('--graph', action='store_true', help='run every case through the real ROS graph (slow)')
    p.add_argument(
        '--workers', type=int, help='LocalCluster worker processes (default: the cores; 1 = in process)'
    )
    p.add_argument(
        '--scheduler', help='an existing Dask scheduler, tcp://HOST:PORT, instead of a LocalCluster'
    )
    p.add_argument(
        '--host', default='127.0.0.1', help='address the LocalCluster binds to (default 127.0.0.1)'
    )
    p.add_argument(
        '--cache', help='result cache directory (default $CARDIAC_CACHE_DIR or ~/.cache/cardiac/cases)'
    )
    p.add_argument('--no-cache', action='store_true', help='compute every case, store nothing')
    _every_case_set_arg(p)
    p.add_argument(
        '--strict',
        action='store_true',
        help='exit 6 if a case diverged or needed the supervisor, 3 if one failed',
    )
    p.add_argument('--no-figures', action='store_true', help='only the table and the CSV')
    p.add_argument('--out', help='output directory (default: runs/sweep-<UTC timestamp>)')
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser(
        'faults',
        help='fault campaign: inject each fault into the real graph, print the table',
        description='Runs each fault (heart data, estimator, processes, wall-clock timing) through '
        'the real graph on a short bag, per controller, and prints: largest tip-to-POI distance, '
        'time to the safe state, recovery, messages lost, exit code, invariants held. Exit 0 when '
        'every row holds its invariants, 5 otherwise (src/heart_tracking_bringup/README.md).',
    )
    p.add_argument('--fault', action='append', metavar='NAME', help='only this fault (repeatable)')
    p.add_argument(
        '--controller', action='append', choices=CONTROLLERS, help='only this controller (repeatable)'
    )
    p.add_argument('--bag', help='heart bag (default bags/short_heart)')
    p.add_argument('--duration', type=float, help='simulated seconds per run (default 4)')
    p.add_argument('--out', help='output directory (default runs/faults_<UTC timestamp>)')
    p.set_defaults(func=cmd_faults)


def _add_tool_commands(sub) -> None:
    """report, params, bag, topic, import: look at and convert what runs and bags hold."""
    p = sub.add_parser(
        'report',
        help='markdown + PNG figures from recorded run bags',
        description='Figures 1-5 of the paper redone from the bags alone, plus error vs effort.',
    )
    p.add_argument('runs', nargs='+', help='a compare output directory, run directories or bag directories')
    p.add_argument(
        '--out', help='report directory (default: the first argument if it is a directory of runs)'
    )
    p.add_argument('--transient', type=float, default=2.0, help='transient excluded from "after" figures [s]')
    p.set_defaults(func=cmd_report)

    p = sub.add_parser(
        'params',
        help='the parameters a node declares (the names --set, presets and params files may use)',
        description='Lists every parameter NODE declares, dotted as in a params file '
        '(mode blocks: <mode>.<name>, e.g. default.observer_decay_rate).',
    )
    from .experiment import NODE_PACKAGES

    p.add_argument('node', choices=sorted(NODE_PACKAGES))
    p.set_defaults(func=cmd_params)

    p = sub.add_parser('bag', help='inspect or replay a bag (info | play)')
    bag_sub = p.add_subparsers(dest='bag_command', required=True, metavar='SUBCOMMAND')
    q = bag_sub.add_parser('info', help='topics, types, counts, duration')
    q.add_argument('bag')
    q = bag_sub.add_parser('play', help="republish a bag's topics at the recorded pace (log times)")
    q.add_argument('bag')
    q.add_argument('--rate', type=float, default=1.0, help='playback speed factor (default 1.0)')
    q.add_argument('--topics', nargs='*', help='only these topics')
    q.add_argument('--loop', action='store_true', help='play again and again until Ctrl-C')
    q.add_argument(
        '--clock',
        type=float,
        nargs='?',
        const=40.0,
        default=0.0,
        metavar='HZ',
        help='also publish /clock at the bag time, HZ times a second (default 40 when given)',
    )
    p.set_defaults(func=cmd_bag)

    p = sub.add_parser('topic', help='live topics of the graph (list | echo | hz), in this ROS_DOMAIN_ID')
    topic_sub = p.add_subparsers(dest='topic_command', required=True, metavar='SUBCOMMAND')
    q = topic_sub.add_parser('list', help='topics and types currently in the graph')
    q.add_argument('--wait', type=float, default=1.0, help='discovery time [s]')
    q = topic_sub.add_parser('echo', help='print messages of a topic')
    q.add_argument('topic')
    q.add_argument('--count', type=int, default=0, help='stop after this many messages (0: until Ctrl-C)')
    q.add_argument('--once', action='store_true', help='print the first message and exit')
    q.add_argument('--no-arr', action='store_true', help="print arrays' type and length only")
    q.add_argument(
        '--truncate-length',
        type=int,
        default=128,
        help='arrays longer than this end in "..." (0: no limit; default 128)',
    )
    q = topic_sub.add_parser('hz', help='message rate of a topic')
    q.add_argument('topic')
    q.add_argument('--window', type=int, default=1000, help='messages per rate estimate')
    q.add_argument('--duration', type=float, default=0.0, help='stop after this many seconds (0: Ctrl-C)')
    p.set_defaults(func=cmd_topic)

    p = sub.add_parser(
        'import',
        help='turn a CSV/.mat POI series into a heart bag (heart_bag_tool import)',
        description='Delegates to heart_motion_pkg: cardiac import INPUT OUT_BAG [--units mm] '
        '[--rate HZ] [--time-column C] [--columns X,Y,Z] [--variable V] [--point P] '
        '[--time-axis auto|rows|columns] [--centre auto|mean|none] [--description TEXT].',
        add_help=False,
    )
    p.add_argument('rest', nargs=argparse.REMAINDER)
    p.set_defaults(func=cmd_import)


def _bad_bag(exc: ValueError) -> bool:
    """A bag that cannot be read or is not what the command needs (its message names the bag and
    what is wrong): bad input, exit 2."""
    from heart_motion_pkg.heart_bag import HeartBagError

    from .bag_tools import BagError
    from .run_bag import RunBagError

    return isinstance(exc, (HeartBagError, BagError, RunBagError))


@contextlib.contextmanager
def ctrl_c_interrupts():
    """SIGINT raises KeyboardInterrupt while the command runs, whatever the disposition inherited.

    Python turns SIGINT into KeyboardInterrupt only when it starts with the default disposition;
    a process started with SIGINT ignored (a background job of a non-interactive shell, and
    everything it starts) would ignore Ctrl-C and ``kill -INT``: ``cardiac run`` ran on to the
    end and exited 0. The nodes install their own handler (``node_main.run_node``), as rclpy
    does. The previous handler is restored afterwards (``main`` is also called in-process).
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        yield
    finally:
        if previous is not None:  # None: a handler not installed from Python, left as it is
            signal.signal(signal.SIGINT, previous)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] == 'import':  # everything after 'import' belongs to heart_bag_tool, --help too
        with ctrl_c_interrupts():
            return cmd_import(argparse.Namespace(rest=argv[1:]))
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with ctrl_c_interrupts():
            return int(args.func(args) or 0)
    except ExperimentError as exc:
        print(f'cardiac {args.command}: error: {exc}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except ValueError as exc:
        if not _bad_bag(exc):
            raise
        print(f'cardiac {args.command}: error: {exc}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f'cardiac {args.command}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
