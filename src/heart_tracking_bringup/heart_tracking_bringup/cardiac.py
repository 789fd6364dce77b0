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
failure; run and compare print the events and the largest tip-to-POI distance); also `cardiac suite` when a controller diverged or needed the supervisor; 5 also `cardiac faults` when a row broke an invariant, 130 Ctrl-C; `cardiac import` returns heart_bag_tool's codes (1 bad input file, 2 bad usage).
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from datetime import UTC, datetime
from pathlib import Path
import sys

from .experiment import CONTROLLERS, ExperimentError, load_preset
from .runner import EXIT_BAD_INPUT, EXIT_SAFETY, GraphRunner, print_progress


def _timestamp() -> str:
    return datetime.now(UTC).strftime('%Y%m%d_%H%M%S')


def _experiment_from_args(args):
    exp = load_preset(args.preset)
    changes = {}
    if getattr(args, 'bag', None):
        from .experiment import resolve_path

        changes['bag'] = resolve_path(args.bag, 'bag')
    if getattr(args, 'controller', None):
        changes['controller'] = args.controller
    if getattr(args, 'controllers', None):
        changes['controllers'] = tuple(c.strip() for c in args.controllers.split(',') if c.strip())
    if getattr(args, 'duration', None) is not None:
        changes['duration'] = float(args.duration)
    if getattr(args, 'rate', None) is not None:
        changes['control_rate'] = float(args.rate)
    if getattr(args, 'wall_clock', False):
        changes['lockstep'] = False

    exp = replace(exp, **changes) if changes else exp
    return exp.with_overrides(getattr(args, 'set', None) or [])


def cmd_run(args) -> int:
    exp = _experiment_from_args(args)
    out = Path(args.out) if args.out else Path('runs') / _timestamp() / exp.controller
    print(
        f'cardiac run: {exp.controller} on {exp.bag} ({"lockstep" if exp.lockstep else "wall clock"}, '
        f'{exp.control_rate:g} Hz) -> {out}',
        file=sys.stderr,
    )
    runner = GraphRunner(exp, out, progress=None if args.quiet else print_progress)
    result = runner.run()
    print(result.message, file=sys.stderr if result.exit_code else sys.stdout)
    if result.exit_code in (0, EXIT_SAFETY):
        from .scoring import format_table, score_run

        print(format_table([score_run(result.bag, exp.transient_s, result.real_time_factor, exp.controller)]))
        print(f'bag: {result.bag}')
    return result.exit_code


def cmd_compare(args) -> int:
    from .compare import run_compare

    exp = _experiment_from_args(args)
    out = Path(args.out) if args.out else Path('runs') / _timestamp()
    return run_compare(exp, out, report=not args.no_report, check=args.check)


def _names(text: str | None) -> list[str] | None:
    return [v.strip() for v in text.split(',') if v.strip()] if text else None


def cmd_suite(args) -> int:
    from .suite import load_suite, run_suite

    suite = load_suite(args.suite)
    suite = suite.select(_names(args.bags), _names(args.controllers))
    if args.rate is not None:
        from dataclasses import replace

        suite = replace(suite, base=replace(suite.base, control_rate=float(args.rate)))
    if args.jobs < 1:
        raise ExperimentError(f'--jobs must be >= 1, got {args.jobs}')
    out = Path(args.out) if args.out else Path('runs') / f'suite-{_timestamp()}'
    command = (
        'scripts/cardiac suite'
        + ''.join(
            f' {flag} {value}'
            for flag, value in (
                ('--suite', args.suite if args.suite != 'suite' else None),
                ('--bags', args.bags),
                ('--controllers', args.controllers),
                ('--duration', args.duration),
                ('--rate', args.rate),
            )
            if value is not None
        )
        + (' --graph' if args.graph else '')
        + ''.join(f' --set {o}' for o in args.set or [])
    )
    return run_suite(
        suite,
        out,
        graph=args.graph,
        duration=args.duration,
        overrides=tuple(args.set or ()),
        jobs=args.jobs,
        command=command,
        cache_dir=Path(args.cache) if args.cache else None,
        scheduler=args.scheduler,
    )


def cmd_sweep(args) -> int:
    import os

    from .suite import load_suite
    from .sweep import default_cache_dir, run_sweep, with_grid

    suite = load_suite(args.sweep)
    suite = with_grid(suite.select(_names(args.bags), _names(args.controllers)), args.grid or ())
    if args.rate is not None:
        suite = replace(suite, base=replace(suite.base, control_rate=float(args.rate)))
    if args.graph:
        suite = replace(suite, cases=tuple(replace(c, graph=True) for c in suite.cases))
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    if workers < 1:
        raise ExperimentError(f'--workers must be >= 1, got {workers}')
    if args.scheduler and not args.scheduler.startswith(('tcp://', 'tls://', 'inproc://', 'ws://', 'wss://')):
        raise ExperimentError(f'--scheduler must be an address like tcp://HOST:PORT, got {args.scheduler!r}')
    out = Path(args.out) if args.out else Path('runs') / f'sweep-{_timestamp()}'
    cache = None if args.no_cache else Path(args.cache) if args.cache else default_cache_dir()
    command = (
        'scripts/cardiac sweep ' + ' '.join(sys.argv[2:]) if sys.argv[1:2] == ['sweep'] else 'cardiac sweep'
    )
    code, _ = run_sweep(
        suite,
        out,
        duration=args.duration,
        overrides=tuple(args.set or ()),
        cache_dir=cache,
        scheduler=args.scheduler,
        workers=workers,
        host=args.host,
        command=command.strip(),
        strict=args.strict,
        figures=not args.no_figures,
    )
    return code


def cmd_faults(args) -> int:
    import time

    from .fault_campaign import CampaignSettings, format_table, run_campaign, selected

    settings = CampaignSettings()
    if args.bag:
        settings = replace(settings, bag=Path(args.bag))
    if args.duration is not None:
        settings = replace(settings, duration_s=float(args.duration))
    try:
        pairs = selected(args.fault, args.controller, settings)
    except ValueError as exc:
        raise ExperimentError(str(exc)) from None
    out = Path(args.out) if args.out else Path('runs') / f'faults_{_timestamp()}'
    t0 = time.monotonic()
    rows = run_campaign(pairs, out, settings, say=lambda text: print(text, file=sys.stderr, flush=True))
    table = format_table(rows)
    (out / 'table.md').write_text(table + '\n')
    print(table)
    print(f'{len(rows)} runs in {time.monotonic() - t0:.0f} s; evidence in {out}', file=sys.stderr)
    return 0 if all(r.passed for r in rows) else 5


def cmd_report(args) -> int:
    from .report import write_report

    path = write_report(
        [Path(p) for p in args.runs], Path(args.out) if args.out else None, transient_s=args.transient
    )
    print(f'report: {path}')
    return 0


def cmd_params(args) -> int:
    from .parameter_names import declared_parameters

    print('\n'.join(sorted(declared_parameters(args.node))))
    return 0


def cmd_bag(args) -> int:
    from . import bag_tools
    from .experiment import resolve_path

    args.bag = str(resolve_path(args.bag, 'bag'))
    if args.bag_command == 'info':
        try:
            print(bag_tools.bag_info(Path(args.bag)))
        except bag_tools.BagError as exc:
            print(f'cardiac bag info: error: {exc}', file=sys.stderr)
            return EXIT_BAD_INPUT
        return 0
    return bag_tools.play(
        Path(args.bag), rate=args.rate, topics=args.topics or None, loop=args.loop, clock=args.clock
    )


def cmd_topic(args) -> int:
    from . import topic_tools

    if args.topic_command == 'list':
        return topic_tools.topic_list(wait=args.wait)
    if args.topic_command == 'echo':
        return topic_tools.topic_echo(
            args.topic,
            count=1 if args.once else args.count,
            no_arr=args.no_arr,
            truncate_length=args.truncate_length,
        )
    return topic_tools.topic_hz(args.topic, window=args.window, duration=args.duration)


def cmd_import(args) -> int:
    from heart_motion_pkg import heart_bag_tool

    return heart_bag_tool.main(['import', *args.rest])


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='cardiac',
        description=__doc__.split('\n\n')[0],
        epilog=__doc__.split('\n\n', 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')

    def experiment_args(p, single: bool) -> None:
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
        p.add_argument('--wall-clock', action='store_true', help='wall-clock mode instead of lockstep')
        p.add_argument(
            '--set',
            action='append',
            metavar='NODE.PARAM=VALUE',
            help='override a node parameter, e.g. output_regulator.default.observer_decay_rate=3.0 '
            '(repeatable; `cardiac params NODE` lists the names; an undeclared name is exit 2)',
        )
        p.add_argument('--out', help='output directory (default: runs/<UTC timestamp>[/<controller>])')

    p = sub.add_parser(
        'run',
        help='run the graph once with one controller and record it',
        description='Start the five nodes, record every topic to <out>/bag, score the run.',
    )
    experiment_args(p, single=True)
    p.add_argument('--quiet', action='store_true', help='no progress lines')
    p.set_defaults(func=cmd_run)

    p = sub.add_parser(
        'compare',
        help='run each controller on the same bag, print the table, write the report',
        description='Runs every controller of the preset (or --controllers) on the same heart bag '
        'and prints RMS/peak tracking error [mm], torque effort, estimator error '
        'and real-time factor; writes <out>/report.md with figures.',
    )
    experiment_args(p, single=False)
    p.add_argument('--no-report', action='store_true', help='only the table')
    p.add_argument(
        '--check',
        action='store_true',
        help='exit 5 if a controller misses its accuracy bar (regulator 0.15 mm RMS after transient)',
    )
    p.set_defaults(func=cmd_compare)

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
    p.add_argument('--bags', help='comma-separated scenarios (bag names) to run (default: all)')
    p.add_argument('--controllers', help='comma-separated controllers to run (default: all)')
    p.add_argument('--duration', type=float, help='simulated seconds per case (default: each whole bag)')
    p.add_argument('--rate', type=float, help="control rate [Hz] (default: the suite file's, 1000)")
    p.add_argument('--graph', action='store_true', help='run the cases through the real ROS graph (slow)')
    p.add_argument(
        '--jobs',
        type=int,
        default=1,
        help='offline cases run on a Dask LocalCluster of this many processes (default 1: in this process)',
    )
    p.add_argument(
        '--set',
        action='append',
        metavar='NODE.PARAM=VALUE',
        help='override a node parameter in every case (repeatable)',
    )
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
    p.add_argument('--bags', help='comma-separated scenarios (bag names) to run (default: all)')
    p.add_argument('--controllers', help='comma-separated controllers to run (default: all)')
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
    p.add_argument(
        '--set',
        action='append',
        metavar='NODE.PARAM=VALUE',
        help='override a node parameter in every case (repeatable)',
    )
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
    return parser


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] == 'import':  # everything after 'import' belongs to heart_bag_tool, --help too
        return cmd_import(argparse.Namespace(rest=argv[1:]))
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except ExperimentError as exc:
        print(f'cardiac {args.command}: error: {exc}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f'cardiac {args.command}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
