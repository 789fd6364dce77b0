"""``cardiac suite``: every controller on every scenario of the suite, one table.

The suite (config/experiments/suite.yaml) is a base experiment plus a data-driven list of cases,
each (bag, controller, parameter overrides): every pair of ``suite.bags`` x ``suite.controllers``,
then the explicit ``suite.cases``. Each case runs through the offline core loop
(``offline.run_offline``: ``run_lockstep`` with the real estimator, controller and plant cores
built from the graph's own parameter sources, so equal to the lockstep graph), or with
``--graph`` through the real ROS graph (``runner.GraphRunner``, as ``cardiac run``), and is scored
with ``core.metrics`` through ``scoring.score_arrays`` -- the scoring of ``cardiac compare``:

* RMS and peak 3-D tracking error after the transient [mm], against the noise-free truth when
  the bag has ``/heart/poi_truth``, else against the measured POI (column "scored against");
* dynamic torque effort, RMS of tau - N(theta) over the run [N m];
* estimator error, RMS of estimate minus true instantaneous w_r and w_c [rad/s] where the bag
  has ``/heart/frequencies_truth`` ("no truth" otherwise); "k absent": k estimates reported no
  breathing (w_r = 0), scored against the truth like any other;
* diverged: any tracking figure non-finite, RMS after the transient above ``DIVERGED_RMS_MM``
  (10 mm: more than the whole peak-to-peak motion of any suite heart, 7.5-15 mm; a controller
  that tracks at all errs below 1 mm there), or the tip more than ``DIVERGED_MARGIN_MM`` past
  robot_sim's safety envelope (``safety_outcome.divergence``, as the runner judges a graph run:
  the run may have its supervisor disabled; the ``divergence`` column says when and how far).

Output (``--out``, default runs/suite-<UTC timestamp>): ``table.txt`` (the terminal table),
``table.md`` (ready to paste), ``results.csv`` (one row per case, every figure), and, with
``--graph``, each case's run directory ``<scenario>/<controller>/``. Exit code 6 when any case
diverged, 3 when a case failed (a graph run, or an exception: every other case still has its
row), 2 for a bad suite file or option.

The suite is a preset of ``cardiac sweep`` (``sweep.py``): the file is read by
``sweep_grid.expand_cases`` (``suite:`` or ``sweep:``, with ``grid:``, ``scenarios:`` and
``seeds:`` too) and run by ``sweep_dask.run_cases`` (``--jobs N``: a Dask LocalCluster of N
processes on 127.0.0.1; ``--cache DIR``: reuse results whose inputs and code are unchanged).
"""

from __future__ import annotations

from collections.abc import Mapping
import csv
from dataclasses import dataclass, field, replace
import json
import math
from pathlib import Path
import sys
import time
from typing import Any

import numpy as np
import yaml

from .core.metrics import MetricsParams
from .experiment import CONTROLLERS, Experiment, ExperimentError, load_preset, preset_path, resolve_path
from .safety_outcome import DIVERGED_MARGIN_MM
from .scoring import Scores, format_number, render_table, score_arrays, score_run

#: RMS tracking error after the transient above which a case counts as diverged [mm].
DIVERGED_RMS_MM = 10.0
#: Exit code when a case diverged or needed the safety supervisor (the runner's EXIT_SAFETY).
EXIT_DIVERGED = 6
EXIT_GRAPH_FAILED = 3


@dataclass(frozen=True)
class SuiteCase:
    """One case: a heart bag, a controller, parameter overrides ``{node: {parameter: value}}``."""

    bag: Path
    controller: str
    parameters: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    label: str = ''
    #: The grid values of this case, ``(('node.parameter', value), ...)`` (``cardiac sweep``).
    swept: tuple[tuple[str, Any], ...] = ()
    #: Run through the real ROS graph (a spot check) instead of the offline core loop.
    graph: bool = False

    @property
    def scenario(self) -> str:
        return self.label or self.bag.name

    @property
    def swept_text(self) -> str:
        """The grid values as ``node.parameter=value, ...`` ('' when the case has none)."""
        return ', '.join(f'{name}={value}' for name, value in self.swept)


@dataclass(frozen=True)
class Suite:
    """The base experiment and the cases (``load_suite``)."""

    base: Experiment
    cases: tuple[SuiteCase, ...]
    path: Path

    def select(self, bags: list[str] | None = None, controllers: list[str] | None = None) -> Suite:
        """The cases whose scenario / bag name is in ``bags`` and controller in ``controllers``."""
        for name in controllers or ():
            if name not in CONTROLLERS:
                raise ExperimentError(
                    f'--controllers: unknown controller {name!r} (controllers: {CONTROLLERS})'
                )
        known = {c.scenario for c in self.cases} | {c.bag.name for c in self.cases}
        for name in bags or ():
            if name not in known:
                raise ExperimentError(
                    f'--bags: no case for {name!r} in {self.path} (scenarios: {sorted(known)})'
                )
        cases = tuple(
            c
            for c in self.cases
            if (not bags or c.scenario in bags or c.bag.name in bags)
            and (not controllers or c.controller in controllers)
        )
        return replace(self, cases=cases)

    def experiment(self, case: SuiteCase, duration: float | None = None, overrides=()) -> Experiment:
        """The experiment of ``case``: the base, the case's bag, controller and parameters, then
        ``duration`` [s] (None: the base's) and the command line's ``NODE.PARAM=VALUE`` overrides."""
        params = {node: dict(values) for node, values in self.base.parameters.items()}
        for node, values in case.parameters.items():
            params.setdefault(node, {}).update(values)
        exp = replace(
            self.base,
            bag=case.bag,
            controller=case.controller,
            parameters=params,
            duration=self.base.duration if duration is None else float(duration),
        )
        check_scored_duration(exp.duration, exp.transient_s)
        return exp.with_overrides(list(overrides))


def check_scored_duration(duration_s: float, transient_s: float) -> None:
    """A case is scored after its transient: a duration [s] (0: the whole bag) not longer than
    ``transient_s`` leaves no sample to score, and its NaN figures read as 'diverged' (a 2 s sweep
    on the 2 s transient reported every case diverged). ``ExperimentError`` (exit 2): every case's
    experiment is built before anything runs or is written, so `suite` and `sweep` stop there."""
    if 0.0 < duration_s <= transient_s:
        raise ExperimentError(
            f'duration {duration_s:g} s is not longer than the {transient_s:g} s transient: the '
            f'tracking error is scored after it, so nothing would be; give more than {transient_s:g} s'
        )


_CASE_KEYS = {'bag', 'controller', 'parameters', 'label', 'graph'}


def load_suite(name_or_path: str = 'suite') -> Suite:
    """Read a suite or sweep file (module docstring, ``sweep_grid.expand_cases``); raises
    ``ExperimentError`` naming the file and key."""
    from .sweep_grid import expand_cases

    path = preset_path(name_or_path)
    base = load_preset(str(path))
    doc = yaml.safe_load(path.read_text())
    key = 'sweep' if 'sweep' in doc else 'suite'
    spec = doc.get(key)
    if not isinstance(spec, dict):
        raise ExperimentError(
            f"{path}: expected a top-level 'sweep:' or 'suite:' mapping (bags, controllers, grid, cases)"
        )
    return Suite(base, expand_cases(spec, base, path), path)


def _case(path: Path, entry: Any, swept: tuple[tuple[str, Any], ...] = ()) -> SuiteCase:
    if not isinstance(entry, dict) or 'bag' not in entry or 'controller' not in entry:
        raise ExperimentError(f'{path}: a case needs bag and controller, got {entry!r}')
    unknown = sorted(set(entry) - _CASE_KEYS)
    if unknown:
        raise ExperimentError(f'{path}: unknown case key(s) {unknown} (known: {sorted(_CASE_KEYS)})')
    bag = resolve_path(entry['bag'], 'bag')
    if not (bag / 'metadata.yaml').is_file():
        raise ExperimentError(f'{path}: case bag {entry["bag"]!r} is not a heart bag ({bag})')
    if entry['controller'] not in CONTROLLERS:
        raise ExperimentError(
            f'{path}: case controller must be one of {CONTROLLERS}, got {entry["controller"]!r}'
        )
    parameters = entry.get('parameters') or {}
    if not isinstance(parameters, dict) or not all(isinstance(v, dict) for v in parameters.values()):
        raise ExperimentError(f'{path}: case parameters must map nodes to mappings, got {parameters!r}')
    if not isinstance(entry.get('graph', False), bool):
        raise ExperimentError(f'{path}: case graph must be true or false, got {entry["graph"]!r}')
    return SuiteCase(
        bag, entry['controller'], parameters, str(entry.get('label') or ''), swept, bool(entry.get('graph'))
    )


@dataclass
class CaseResult:
    """A scored case. ``run``: 'offline' or 'graph'; ``sample_rate_hz``: the heart data's rate."""

    case: SuiteCase
    run: str
    scores: Scores
    sample_rate_hz: float
    duration_s: float
    wall_s: float
    has_frequency_truth: bool
    #: robot_sim's safety supervisor events (it acted: the run is not green, exit 6).
    safety_events: int = 0
    #: how the tip left the safety envelope ('' if it did not; ``safety_outcome.divergence``)
    divergence: str = ''

    @property
    def diverged(self) -> bool:
        tr = self.scores.tracking
        figures = (tr.rms_mm, tr.peak_mm, tr.rms_after_mm, tr.peak_after_mm)
        return (
            not all(math.isfinite(v) for v in figures)
            or tr.rms_after_mm > DIVERGED_RMS_MM
            or bool(self.divergence)
        )


def _rate(stamps_s: np.ndarray) -> float:
    return float(1.0 / np.median(np.diff(stamps_s))) if stamps_s.size > 1 else math.nan


def run_case_offline(
    suite: Suite, case: SuiteCase, duration: float | None = None, overrides=()
) -> CaseResult:
    """``case`` through the offline core loop, scored."""
    from .offline import run_offline

    exp = suite.experiment(case, duration, overrides)
    start = time.perf_counter()
    run = run_offline(exp)
    wall = time.perf_counter() - start
    res, stream = run.result, run.stream
    t_heart = stream.stamps_ns * 1e-9
    empty = (np.zeros(0), np.zeros((0, 3)))
    est_t = np.array([e.stamp for e in res.estimates], dtype=float)
    est_w = np.array([[e.w_r, e.w_c] for e in res.estimates], dtype=float).reshape(-1, 2)
    freq = stream.truth_frequencies
    scores = score_arrays(
        (res.stamps_ns * 1e-9, res.theta, res.dtheta),
        (res.theta, res.tau),
        (t_heart, stream.positions),
        empty if stream.truth_positions is None else (t_heart, stream.truth_positions),
        (est_t, est_w),
        (np.zeros(0), np.zeros((0, 2))) if freq is None else (t_heart, freq),
        MetricsParams(transient_s=exp.transient_s, robot=run.phantom),
    )
    return CaseResult(
        case,
        'offline',
        scores,
        _rate(t_heart),
        run.duration_s,
        wall,
        freq is not None,
        int(res.counters.get('safety_events', 0)),
        run.divergence,
    )


def run_case_graph(suite: Suite, case: SuiteCase, out: Path, duration: float | None = None, overrides=()):
    """``case`` through the ROS graph (``cardiac run``), scored from its bag; (result or None, run result)."""
    from .runner import EXIT_SAFETY, GraphRunner, print_progress

    exp = suite.experiment(case, duration, overrides)
    run = GraphRunner(exp, out, progress=print_progress).run()
    if run.exit_code not in (0, EXIT_SAFETY):
        return None, run
    score = score_run(run.bag, exp.transient_s, run.real_time_factor, case.controller)
    scores = Scores(score.tracking, score.effort, score.estimator, score.scored_against)
    rec = score.record
    return (
        CaseResult(
            case,
            'graph',
            scores,
            _rate(rec.heart_t),
            run.sim_duration_s,
            run.wall_time_s,
            rec.freq_truth_t.size > 0,
            run.safety_events,
            run.divergence,
        ),
        run,
    )


HEAD = [
    'scenario',
    'rate [Hz]',
    'controller',
    'run',
    'scored against',
    'RMS after [mm]',
    'peak after [mm]',
    'tau_dyn RMS [N m]',
    'w_r err RMS [rad/s]',
    'w_c err RMS [rad/s]',
    'safety events',
    'diverged',
]


def _w_r_cell(r: CaseResult) -> str:
    est = r.scores.estimator
    if not r.has_frequency_truth:
        return 'no truth'
    text = format_number(est.rms_w_r, 3)
    return f'{text} ({est.absent_w_r} absent)' if est.absent_w_r else text


def table_rows(results: list[CaseResult]) -> list[list[str]]:
    rows = []
    for r in results:
        tr, effort = r.scores.tracking, r.scores.effort
        rows.append(
            [
                r.case.scenario,
                format_number(r.sample_rate_hz, 0),
                r.case.controller,
                r.run,
                r.scores.scored_against,
                format_number(tr.rms_after_mm),
                format_number(tr.peak_after_mm),
                format_number(effort.dynamic_rms if effort else math.nan),
                _w_r_cell(r),
                format_number(r.scores.estimator.rms_w_c, 3) if r.has_frequency_truth else 'no truth',
                str(r.safety_events),
                'YES' if r.diverged else 'no',
            ]
        )
    return rows


def format_suite_table(results: list[CaseResult], markdown: bool = False) -> str:
    """The suite table (``scoring.render_table``), one row per case."""
    return render_table(HEAD, table_rows(results), markdown)


CSV_FIELDS = [
    'scenario', 'bag', 'sample_rate_hz', 'controller', 'run', 'scored_against', 'duration_s', 'rms_mm',
    'peak_mm', 'rms_after_mm', 'peak_after_mm', 'dynamic_torque_rms_nm', 'peak_tau_j1_nm', 'peak_tau_j2_nm',
    'peak_tau_j3_nm', 'w_r_rms_rad_s', 'w_c_rms_rad_s', 'estimates_w_r_scored', 'estimates_w_c_scored',
    'estimates_absent_w_r', 'estimates_unavailable', 'safety_events', 'diverged', 'divergence', 'wall_s',
    'parameters',
]  # fmt: skip


def csv_row(r: CaseResult) -> dict[str, Any]:
    tr, effort, est = r.scores.tracking, r.scores.effort, r.scores.estimator
    peaks = list(effort.peak_per_joint) if effort else [math.nan] * 3
    return {
        'scenario': r.case.scenario,
        'bag': str(r.case.bag),
        'sample_rate_hz': r.sample_rate_hz,
        'controller': r.case.controller,
        'run': r.run,
        'scored_against': r.scores.scored_against,
        'duration_s': r.duration_s,
        'rms_mm': tr.rms_mm,
        'peak_mm': tr.peak_mm,
        'rms_after_mm': tr.rms_after_mm,
        'peak_after_mm': tr.peak_after_mm,
        'dynamic_torque_rms_nm': effort.dynamic_rms if effort else math.nan,
        'peak_tau_j1_nm': float(peaks[0]),
        'peak_tau_j2_nm': float(peaks[1]),
        'peak_tau_j3_nm': float(peaks[2]),
        'w_r_rms_rad_s': est.rms_w_r if r.has_frequency_truth else math.nan,
        'w_c_rms_rad_s': est.rms_w_c if r.has_frequency_truth else math.nan,
        'estimates_w_r_scored': est.scored_w_r,
        'estimates_w_c_scored': est.scored_w_c,
        'estimates_absent_w_r': est.absent_w_r,
        'estimates_unavailable': est.unavailable,
        'safety_events': r.safety_events,
        'diverged': r.diverged,
        'divergence': r.divergence,
        'wall_s': r.wall_s,
        'parameters': json.dumps(r.case.parameters, sort_keys=True),
    }


def write_outputs(results: list[CaseResult], out: Path, header: str) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / 'table.txt').write_text(header + '\n' + format_suite_table(results) + '\n')
    (out / 'table.md').write_text(header + '\n\n' + format_suite_table(results, markdown=True) + '\n')
    with (out / 'results.csv').open('w', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=CSV_FIELDS)
        writer.writeheader()
        for r in results:
            writer.writerow(csv_row(r))


def run_suite(
    suite: Suite,
    out: Path,
    *,
    graph: bool = False,
    duration: float | None = None,
    overrides=(),
    jobs: int = 1,
    command: str = 'cardiac suite',
    cache_dir: Path | None = None,
    scheduler: str | None = None,
) -> int:
    """Run every case, print and write the table (module docstring); returns the exit code.

    The suite is a preset of ``cardiac sweep`` (``sweep_dask.run_cases``): ``jobs`` > 1 runs the
    offline cases on a Dask LocalCluster of that many processes (127.0.0.1), ``cache_dir``
    reuses results whose inputs and code are unchanged (None: no cache)."""
    from .sweep_cache import Cache
    from .sweep_dask import run_cases
    from .sweep_output import format_grouped, write_sweep_outputs

    start = time.perf_counter()
    mode = 'the ROS graph' if graph else 'the offline core loop'
    print(
        f'cardiac suite: {len(suite.cases)} cases from {suite.path} through {mode} -> {out}', file=sys.stderr
    )
    if graph:
        suite = replace(suite, cases=tuple(replace(c, graph=True) for c in suite.cases))
    records = run_cases(
        suite,
        out,
        duration=duration,
        overrides=tuple(overrides),
        cache=Cache(cache_dir),
        scheduler=scheduler,
        workers=jobs,
    )
    wall = time.perf_counter() - start
    header = (
        f'`{command}`: {len(records)} cases through {mode}, {wall:.0f} s wall. Tracking error after '
        f't = {suite.base.transient_s:g} s against the truth (synthetic bags) or the measured POI '
        f'(recordings: no noise-free truth); tau_dyn = RMS of tau - N(theta); estimator error vs the '
        f"true instantaneous frequency; safety events = robot_sim's safety supervisor had to act "
        f'(the tip was brought to rest in its envelope); diverged = non-finite, RMS after > '
        f'{DIVERGED_RMS_MM:g} mm, or the tip {DIVERGED_MARGIN_MM:g} mm past the safety envelope.'
    )
    write_sweep_outputs(records, out, header, figures=False)
    print(header)
    print(format_grouped(records))
    print('\nMarkdown (ready to paste):\n')
    print(format_grouped(records, markdown=True))
    print(f'\ntable, markdown and CSV: {out}', file=sys.stderr)
    failed = [r for r in records if r['status'] != 'ok']
    for r in failed:
        print(f'cardiac suite: {r["scenario"]} / {r["controller"]}: {r["status"]}', file=sys.stderr)
    diverged = [r for r in records if str(r['diverged']) == 'True']
    for r in diverged:
        why = r.get('divergence') or f'{float(r["rms_after_mm"]):.3g} mm RMS after the transient'
        print(f'cardiac suite: {r["controller"]} diverged on {r["scenario"]} ({why})', file=sys.stderr)
    supervised = [r for r in records if r['status'] == 'ok' and int(r['safety_events']) and r not in diverged]
    for r in supervised:
        print(
            f'cardiac suite: the safety supervisor had to act for {r["controller"]} on '
            f'{r["scenario"]} ({r["safety_events"]} event(s))',
            file=sys.stderr,
        )
    if failed:
        return EXIT_GRAPH_FAILED
    return EXIT_DIVERGED if diverged or supervised else 0


__all__ = [
    'DIVERGED_RMS_MM',
    'EXIT_DIVERGED',
    'CaseResult',
    'Suite',
    'SuiteCase',
    'format_suite_table',
    'load_suite',
    'run_case_graph',
    'run_case_offline',
    'run_suite',
]
