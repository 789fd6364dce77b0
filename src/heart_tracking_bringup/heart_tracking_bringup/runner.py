"""Run the node graph of one experiment as separate processes over DDS, record it, check it.

Start order: bag_recorder, frequency_estimator, the controller, heart_source, robot_sim (each
waits for its subscribers through the min_*_subscribers gates, so order only saves time).
robot_sim is the time master: when it exits 0 the run is over; the others are stopped with
SIGINT (they write their stats_file), the recorder last, once it holds every message the
publishers counted (or after ``drain_timeout``). Any node that exits non-zero during the run is
reported by name with the tail of its log and every process is stopped.

Output directory layout::

    <out>/bag/            the recorded rosbag2 bag (MCAP)
    <out>/logs/<node>.log every node's stdout/stderr
    <out>/stats/<node>.json  each node's counters (stats_file)
    <out>/params/<node>.yaml the runner's parameters for the node (given after config/<node>.yaml)
    <out>/run.json        the experiment, timings, counts and exit status

Exit codes (``RunResult.exit_code``): 0 ok, 2 bad input (bag, preset, a parameter a node refused:
the node's own exit code 2, a ROS_DOMAIN_ID that is invalid or leased by another run, a foreign
publisher on the run's topics, see ``graph_guard``), 3 a node crashed (any other non-zero code) or
stalled (also: no progress for ``stall_timeout`` s), 4 the recorder's counts differ from the publishers', 6 (``EXIT_SAFETY``) the
run completed but robot_sim's safety supervisor had to act (docs/architecture.md "Safety
supervisor"; the message names each event's cause and the largest tip-to-POI distance, recomputed
from the bag by ``safety_outcome``), 130 interrupted. Hooks (substitute or add
nodes, signal a node at a simulated time): ``runner_hooks``. The exit codes, ``RunResult`` and
the checks on the nodes' stats files (counts, the recorder's drain, run.json): ``run_result``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
import math
import os
from pathlib import Path
import signal
import sys
import threading
import time

import yaml

from robot_sim_pkg.core.safety_params import SafetySupervisorParams
from tracking_common_pkg.ros_env import (
    DomainTakenError,
    ProcessGroup,
    claim_domain,
    loopback_env,
    package_executable,
    ros_args,
)
from tracking_common_pkg.stats import read_stats

from . import graph
from .envelope_judge import EnvelopeModel
from .experiment import (
    CONTROLLER_PACKAGES,
    NODE_PACKAGES,
    Experiment,
    ExperimentError,
    dropped_samples_note,
    heart_bag_recording,
    scenario_data_duration,
)
from .graph import GraphSettings
from .run_bag import RunBagError
from .run_result import (
    EXIT_BAD_INPUT,
    EXIT_INTERRUPTED,
    EXIT_LOST_MESSAGES,
    EXIT_NODE_FAILED,
    EXIT_OK,
    EXIT_SAFETY,
    NodeFailureError,
    RunInterrupted,
    RunResult,
    RunStats,
    judge_counts,
    write_run_json,
)
from .runner_hooks import ActionScheduler, NodeLaunch, ProcessAction, ProgressReport, StallWatch
from .safety_outcome import apply_safety_outcome


class GraphRunner:
    """Runs one ``Experiment``; ``run()`` always stops every process it started."""

    def __init__(
        self,
        experiment: Experiment,
        out_dir: str | os.PathLike,
        *,
        domain_id: int | None = None,
        progress: Callable[[str], None] | None = None,
        progress_period: float = 2.0,
        startup_timeout: float = 120.0,
        drain_timeout: float = 15.0,
        recorder_niceness: int = 10,
        launches: Mapping[str, NodeLaunch] | None = None,
        extra_nodes: Mapping[str, NodeLaunch] | None = None,
        actions: Sequence[ProcessAction] = (),
        stall_timeout: float = 30.0,
        past_heart_data: bool = False,
    ) -> None:  # launches, extra_nodes, actions, stall_timeout [s, 0 = off]: runner_hooks
        # past_heart_data: run past the bag's last sample (the fault campaign's 'heart data ends
        # early'); otherwise a duration longer than the bag is a configuration error (exit 2)
        self.experiment = experiment
        self.out_dir = Path(out_dir)
        self.past_heart_data = past_heart_data
        self.domain_id = domain_id
        self.progress = progress
        self.progress_period = progress_period
        self.startup_timeout = startup_timeout
        self.drain_timeout = drain_timeout
        self.recorder_niceness = recorder_niceness
        self.group: ProcessGroup | None = None
        self.launches = dict(launches or {})
        self.extra_nodes = dict(extra_nodes or {})
        self.actions = ActionScheduler(actions)
        self.stall_timeout = stall_timeout

    # -- parameters -----------------------------------------------------------------------
    def graph_settings(self, duration_s: float) -> GraphSettings:
        """This run as the graph description (``graph``) the launch files use too."""
        exp = self.experiment
        return GraphSettings(
            controller=exp.controller,
            bag=str(exp.bag),
            duration=float(duration_s),
            control_rate=float(exp.control_rate),
            lockstep=exp.lockstep,
            estimator_cycle=float(exp.estimator_cycle),
            estimate_latency=float(exp.estimate_latency),
            record=True,
            recorded_topics=tuple(exp.parameters.get('bag_recorder', {}).get('topics', ())),
            bag_out=str(self.out_dir / 'bag'),
        )

    def node_parameters(self, node: str, duration_s: float) -> dict[str, object]:
        """``graph.node_parameters`` (nodes of the graph), the stats file, then the preset's and
        ``--set`` overrides and a hook's parameters (later wins)."""
        params: dict[str, object] = {}
        if node in NODE_PACKAGES:
            params.update(graph.node_parameters(node, self.graph_settings(duration_s)))
        params['stats_file'] = str(self.out_dir / 'stats' / f'{node}.json')
        if (
            node == 'heart_source'
            and self.experiment.parameters.get('robot_sim', {}).get('safety.enabled') is False
        ):
            params['min_poi_subscribers'] = int(params['min_poi_subscribers']) - 1  # no supervisor input
        from .offline import flatten
        from .parameter_names import as_declared_numbers

        # --set x=3 for a DOUBLE parameter: 3.0, which ROS takes (it refuses an INTEGER there)
        params.update(as_declared_numbers(node, flatten(self.experiment.parameters.get(node, {}))))
        launch = self.launches.get(node) or self.extra_nodes.get(node)
        params.update(launch.parameters if launch is not None else {})
        return params

    def node_params_files(self, node: str) -> list[Path]:
        return graph.params_files(node)

    def check_parameters(self, duration_s: float) -> None:
        """Every parameter a params file, the preset or ``--set`` gives a node of the graph is one it
        declares (``parameter_names``); else ``ExperimentError`` naming it and the closest names.
        Nodes substituted or added through ``runner_hooks`` are not checked."""
        from .offline import file_values, flatten
        from .parameter_names import check_parameters

        exp = self.experiment
        for node in self.nodes():
            if node in self.launches or node in self.extra_nodes:
                continue
            for path in self.node_params_files(node):
                check_parameters(node, file_values(path, node), f'params file {path}')
            overrides = flatten(exp.parameters.get(node, {}))
            check_parameters(node, overrides, f'--set / preset {exp.name!r} parameters')
            check_parameters(node, flatten(self.node_parameters(node, duration_s)), 'the runner')

    def nodes(self) -> list[str]:
        order = graph.node_order(self.experiment.controller)
        return [*order[:-1], *self.extra_nodes, order[-1]]

    # -- run ------------------------------------------------------------------------------
    def _say(self, text: str) -> None:
        if self.progress is not None:
            self.progress(text)

    def run(self) -> RunResult:
        exp = self.experiment
        result = RunResult(EXIT_OK, '', self.out_dir, exp.controller)
        note = ''
        try:
            recording = heart_bag_recording(exp.bag)
            bag_duration = float(recording.duration_s)
            duration = exp.duration if exp.duration > 0.0 else bag_duration
            scenario = exp.parameters.get('heart_source', {}).get('scenario_path')
            if scenario:
                data_s, source, whole = (
                    scenario_data_duration(scenario),
                    f'heart scenario {Path(scenario).stem}',
                    '',
                )
            else:
                data_s, source, whole = bag_duration, f'heart bag {exp.bag.name}', ', or 0 for the whole bag'
                note = dropped_samples_note(exp.bag, recording)
            if not self.past_heart_data and duration > data_s + 1e-6:
                raise ExperimentError(
                    f'duration {duration:g} s is longer than the {source} ({data_s:g} s): past its last '
                    f'sample the safety supervisor stops the robot for lack of heart data; give a '
                    f'duration <= that{whole}'
                )
            if self.out_dir.exists() and any(self.out_dir.iterdir()):
                raise ExperimentError(f'output directory {self.out_dir} exists and is not empty')
            self.check_parameters(duration)
        except ExperimentError as exc:
            result.exit_code, result.message = EXIT_BAD_INPUT, str(exc)
            return result
        if note:
            self._say(f'  {note}')
        result.sim_duration_s = duration
        # A domain_id given to the runner is the caller's (leased by it); a user's ROS_DOMAIN_ID
        # is leased like a free one, so two runs never share a domain.
        lease, domain = None, self.domain_id
        if domain is None:
            try:
                lease, domain = claim_domain(os.environ.get('ROS_DOMAIN_ID'))
            except (ValueError, DomainTakenError) as exc:
                result.exit_code, result.message = EXIT_BAD_INPUT, str(exc)
                return result
        self.out_dir.mkdir(parents=True, exist_ok=True)
        (self.out_dir / 'stats').mkdir(exist_ok=True)
        env = loopback_env(domain, self.out_dir / 'logs' / 'ros')
        if lease is not None:
            lease.mark(env)
        result.domain_id = domain
        self._say(
            f'  ROS_DOMAIN_ID={result.domain_id} ({env["ROS_AUTOMATIC_DISCOVERY_RANGE"]}); '
            f'node logs in {self.out_dir / "logs"}'
        )
        previous = {sig: signal.getsignal(sig) for sig in (signal.SIGTERM,)}

        def _on_term(signum, frame):
            raise RunInterrupted()

        in_main_thread = threading.current_thread() is threading.main_thread()
        if in_main_thread:
            signal.signal(signal.SIGTERM, _on_term)
        self.group = ProcessGroup(env, self.out_dir / 'logs')
        try:
            self._run_graph(result, duration)
        except (KeyboardInterrupt, RunInterrupted):
            result.exit_code, result.message = EXIT_INTERRUPTED, 'interrupted: stopped every node'
        except (ExperimentError, FileNotFoundError) as exc:
            result.exit_code, result.message = EXIT_BAD_INPUT, str(exc)
        except NodeFailureError as exc:
            result.exit_code, result.message = EXIT_NODE_FAILED, str(exc)
        finally:
            self.actions.resume_stopped()
            result.actions = list(self.actions.done)
            # heart_source, then the other publishers together (each waits for its subscribers'
            # acknowledgement), then the recorder and anything left.
            running = [p for p in self.group.processes if p.name != 'bag_recorder']
            codes = self.group.stop_many([p for p in running if p.name == 'heart_source'])
            codes.update(self.group.stop_many([p for p in running if p.name != 'heart_source']))
            codes.update(self.group.stop_all())
            for name, code in codes.items():
                result.node_exit_codes.setdefault(name, code)
            if in_main_thread:
                for sig, handler in previous.items():
                    signal.signal(sig, handler)
            if lease is not None:
                lease.release()
            if note:
                result.message += f'; {note}'
            write_run_json(self.out_dir / 'run.json', exp, result)
        return result

    def write_node_params(self, node: str, duration: float) -> Path:
        """The runner's parameters for ``node`` as a node-specific params file (given last).

        rcl applies params files and ``-p`` overrides in command-line order, later wins
        (docs/architecture.md "Parameter precedence"); the runner's values (and the user's --set)
        go into ``<out>/params/<node>.yaml`` under the node's own key, given after
        config/phantom.yaml and config/<node>.yaml.
        """
        nested: dict = {}
        for name, value in self.node_parameters(node, duration).items():
            level = nested
            *parents, leaf = name.split('.')
            for part in parents:
                level = level.setdefault(part, {})
            level[leaf] = value
        path = self.out_dir / 'params' / f'{node}.yaml'
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(yaml.safe_dump({node: {'ros__parameters': nested}}, default_flow_style=None))
        return path

    def _start(self, node: str, duration: float):
        package = NODE_PACKAGES.get(node, '')
        files = [*self.node_params_files(node), self.write_node_params(node, duration)]
        launch = self.launches.get(node) or self.extra_nodes.get(node)
        if launch is not None:
            rename = node if node in self.extra_nodes else None
            exe = package_executable(launch.package, launch.executable)
            return self.group.start(node, [exe, *ros_args(rename, None, files), *launch.ros_arguments])
        if node == 'bag_recorder' and self.recorder_niceness and self.experiment.lockstep:
            # The recorder is off the lockstep critical path (robot_sim <-> controller): let the
            # scheduler prefer the graph; reliable keep-all QoS buffers what it has not read yet.
            # (Not in wall-clock mode, where its receive times measure latency.)
            argv = [
                'nice',
                '-n',
                str(self.recorder_niceness),
                package_executable(package, node),
                *ros_args(None, None, files),
            ]
            return self.group.start(node, argv)
        return self.group.start_node(package, node, params_files=files)

    def _failed(self, result: RunResult, proc, what: str) -> None:
        tail = proc.log_tail(25)
        result.exit_code = EXIT_NODE_FAILED
        if proc.poll() == EXIT_BAD_INPUT:  # run_node: the node refused its configuration
            result.exit_code, what = EXIT_BAD_INPUT, 'refused its configuration'
        result.message = (
            f'{proc.name} {what} (exit code {proc.poll()}); last lines of {proc.log_path}:\n'
            + '\n'.join('    ' + line for line in tail.splitlines())
        )

    def _run_graph(self, result: RunResult, duration: float) -> None:
        from .graph_guard import GraphGuard

        guard = GraphGuard(int(result.domain_id or 0), self.experiment.controller)
        try:
            self._run_guarded(result, duration, guard)
        finally:
            guard.close()

    def _run_guarded(self, result: RunResult, duration: float, guard) -> None:
        exp = self.experiment
        stats = RunStats(self.out_dir / 'stats', exp.controller, self.drain_timeout)
        procs = {}
        guard.check(())  # before anything of ours exists, every publisher is foreign
        for node in self.nodes():
            procs[node] = self._start(node, duration)
            result.pids[node] = procs[node].pid
        robot = procs['robot_sim']
        t_start = time.monotonic()
        progress = ProgressReport(exp.controller, duration, exp.control_rate, self.progress_period)
        stall = StallWatch(self.stall_timeout)
        while True:
            for name, proc in procs.items():
                code = proc.poll()
                if code is not None and (code != 0 or name != 'robot_sim'):
                    self._failed(result, proc, 'exited during the run' if code == 0 else 'failed')
                    stats.wait_recorder_quiet()  # what was published before it reaches the bag
                    return
            if robot.poll() == 0:
                break
            guard.check(result.pids.values())
            now = time.monotonic()
            steps = stats.recorder_counts().get('/joint_states', 0)
            progress_line = progress.update(now, steps)
            if progress.first_step_s is None and now - t_start > self.startup_timeout:
                result.exit_code = EXIT_NODE_FAILED
                result.message = (
                    f'the graph did not start within {self.startup_timeout:.0f} s (no /joint_states recorded)'
                )
                return
            for line in self.actions.fire(steps / exp.control_rate if steps else 0.0, result.pids):
                self._say(line)
            if progress.first_step_s is not None and (stalled := stall.check(steps, result.pids)):
                result.exit_code, result.message = EXIT_NODE_FAILED, stalled
                stats.wait_recorder_quiet()
                return
            if progress_line:
                self._say(progress_line)
            time.sleep(0.1)
        # A participant that was on the domain first is discovered 0.3-3.5 s after the guard's
        # (measured here): one discovered in the run's last moments still fails it.
        guard.check(result.pids.values())
        t_end = time.monotonic()
        begin = progress.first_step_s if progress.first_step_s is not None else t_start
        result.wall_time_s = t_end - begin
        result.real_time_factor = duration / result.wall_time_s if result.wall_time_s > 0 else math.nan
        result.node_exit_codes['robot_sim'] = 0
        # robot_sim waited for the recorder's acknowledgement of its last messages: wait until the
        # recorder counts them; then stop the other publishers together (each waits for its
        # subscribers' acknowledgement, ``node_main.run_node``, and writes its stats), check the
        # recorder holds everything they counted, stop it last.
        stats.wait_recorder_has(stats.published_counts(('robot_sim',)))
        # Upstream first: heart_source (it still streams in wall-clock mode), then the estimator,
        # then the controller, then the relays, which forward what their upstream
        # published until they stop (stopped with it, a relay lost heart_source's last samples).
        # The estimator before the controller, which subscribes to its estimates.
        for stage in (
            ('heart_source',),
            ('frequency_estimator',),
            (exp.controller,),
            tuple(self.extra_nodes),
        ):
            result.node_exit_codes.update(self.group.stop_many([procs[node] for node in stage]))
        published = stats.published_counts()
        stats.wait_recorder_has(published)
        code = self.group.stop(procs['bag_recorder'], timeout=10.0)
        result.node_exit_codes['bag_recorder'] = code
        recorded = stats.recorder_counts()
        result.counts = {t: (n, int(recorded.get(t, 0))) for t, n in sorted(published.items())}
        bad_exit = {n: c for n, c in result.node_exit_codes.items() if c != 0}
        if bad_exit:
            name = next(iter(bad_exit))
            self._failed(result, procs[name], 'failed at shutdown')
        else:
            judge_counts(result, duration)  # exit 4 when the recorder lost messages
        robot_stats = self.out_dir / 'stats' / 'robot_sim.json'
        if result.exit_code == EXIT_OK:
            safety = self.safety_params(duration)
            try:
                acted = apply_safety_outcome(
                    result, read_stats(robot_stats), EnvelopeModel.of(safety), safety.enabled
                )
            except RunBagError as exc:  # the recorder's own bag: a node's failure, not bad input
                result.exit_code = EXIT_NODE_FAILED
                result.message = f'the recorded bag cannot be judged: {exc}'
                return
            if acted:
                result.exit_code = EXIT_SAFETY

    def safety_params(self, duration_s: float) -> SafetySupervisorParams:
        """robot_sim's ``safety.*`` parameters in this run (its params files, the preset, ``--set``)."""
        from .offline import build_dataclass, node_values

        return build_dataclass(
            SafetySupervisorParams, node_values(self, 'robot_sim', duration_s), prefix='safety.'
        )[1]


def print_progress(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


__all__ = [
    'CONTROLLER_PACKAGES',
    'EXIT_BAD_INPUT',
    'EXIT_INTERRUPTED',
    'EXIT_LOST_MESSAGES',
    'EXIT_NODE_FAILED',
    'EXIT_OK',
    'EXIT_SAFETY',
    'GraphRunner',
    'NodeFailureError',
    'RunInterrupted',
    'RunResult',
]
