"""``cardiac sweep``: a grid of cases (heart bag x controller x parameter overrides) on Dask.

A sweep file (config/experiments/*.yaml, e.g. gain_sweep.yaml) is a base ``experiment:`` plus a
``sweep:`` mapping (``suite:`` is read the same way: ``cardiac suite`` is this sweep's preset
config/experiments/suite.yaml)::

    sweep:
      bags: [bags/short_heart, ...]          # every bag ...
      scenarios: [config/scenarios/x.yaml]   # ... and every synthesized scenario x seed ...
      seeds: [1, 2, 3]                       #     (default: the scenario's own seed)
      controllers: [output_regulator, ...]   # ... x every controller (default: the base's)
      grid:                                  # ... x the product of the axes that apply to it
        output_regulator.observer_decay_rate: [2.0, 3.0]
        mpc_controller.tuned.horizon_s: [0.1, 0.2]
      cases:                                 # then explicit cases
        - {bag: bags/short_heart, controller: mpc_controller, parameters: {...}, label: x, graph: true}

An axis ``NODE.PARAMETER`` applies to the cases of that controller when NODE is a controller,
to every case otherwise (``frequency_estimator.*``, ``robot_sim.*``); a case gets the axes'
values as parameter overrides after the base's and before the command line's ``--set``.

Each case is a pure function of its inputs and runs through the offline core loop
(``suite.run_case_offline``: ``run_lockstep`` with robot_sim's supervisor, equal to the lockstep
graph to 1e-9 m) on a Dask cluster: a ``LocalCluster`` of single-threaded worker processes bound
to 127.0.0.1 (its dashboard too, when bokeh is installed) by default, any cluster with
``--scheduler tcp://HOST:PORT`` (its workers need this workspace installed at the same code
version). A case with ``graph: true`` (or every case with ``--graph``) runs through the real ROS
graph in this process instead (``suite.run_case_graph``), after the offline ones; the table's
``run`` column says which.

Cache: a case's result is stored as ``<cache>/<key[:2]>/<key>.json``, the key a SHA-256 of the
case's resolved experiment (controller, rates, durations, every parameter override), the content
of its heart bag, the run mode and the code version (the source of every workspace package and
the config/ parameter files, ``code_version``). A re-run computes only the cases whose key is not
there; results are stored as they arrive, so an interrupted sweep resumes where it stopped.
Failed cases (an exception: a bad parameter, a controller that raised) are rows with status
``failed: ...`` and are not cached; diverged cases are results like any other. Graph cases are
spot checks of the offline figures over DDS: always run, never cached (their run directories
are ``<out>/<scenario>/<controller>/[<key[:8]>/]``).

Output (``--out``): ``table.txt`` / ``table.md`` (grouped by scenario), ``results.csv`` (one row
per case: the suite's columns plus ``swept`` (text), ``swept_values`` (JSON), ``status``,
``cache`` (hit or new), ``key``), and figures
``error_by_scenario.png`` and ``error_vs_<parameter>.png`` per swept parameter.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping
import csv
from dataclasses import fields, replace
import functools
import hashlib
import importlib.util
import itertools
import json
import logging
import math
import os
from pathlib import Path
import sys
import time
from typing import Any

from .experiment import CONTROLLERS, Experiment, ExperimentError, config_dir, parse_value
from .scoring import format_number, render_table
from .suite import (
    CSV_FIELDS,
    DIVERGED_RMS_MM,
    EXIT_DIVERGED,
    EXIT_GRAPH_FAILED,
    HEAD,
    Suite,
    SuiteCase,
    _case,
    csv_row,
    run_case_graph,
    run_case_offline,
)

#: The workspace packages whose source is the code version of a result.
CODE_PACKAGES = (
    'heart_motion_pkg',
    'heart_tracking_bringup',
    'mpc_pkg',
    'regulator_pkg',
    'robot_sim_pkg',
    'tracking_common_pkg',
    'tracking_controller_pkg',
)
SWEEP_KEYS = {'bags', 'scenarios', 'seeds', 'controllers', 'grid', 'cases'}
RECORD_FIELDS = [*CSV_FIELDS, 'frequency_truth', 'swept', 'swept_values', 'status', 'cache', 'key']
TABLE_HEAD = [*HEAD, 'swept', 'status']
#: Bump when the record's layout changes (old cache entries then miss).
RECORD_VERSION = 2


# ---------------------------------------------------------------------------------------------
# The grid


def _axes(path: Path, grid: Any) -> list[tuple[str, str, list[Any]]]:
    """``grid:`` as [(node, parameter, values)], validated."""
    from .experiment import NODE_PACKAGES

    if grid is None:
        return []
    if not isinstance(grid, Mapping):
        raise ExperimentError(f'{path}: sweep.grid must map NODE.PARAMETER to a list of values, got {grid!r}')
    axes = []
    for name, values in grid.items():
        node, _, param = str(name).partition('.')
        if not param or node not in NODE_PACKAGES:
            raise ExperimentError(
                f'{path}: sweep.grid key {name!r} must be NODE.PARAMETER with NODE one of '
                f'{sorted(NODE_PACKAGES)}'
            )
        if not isinstance(values, list) or not values:
            raise ExperimentError(f'{path}: sweep.grid.{name} must be a non-empty list, got {values!r}')
        axes.append((node, param, list(values)))
    return axes


def expand_cases(spec: Mapping[str, Any], base: Experiment, path: Path) -> tuple[SuiteCase, ...]:
    """The cases of a ``sweep:`` / ``suite:`` mapping (module docstring), in order: bag, then
    controller, then the grid (the first axis slowest), then the explicit ``cases``."""
    unknown = sorted(set(spec) - SWEEP_KEYS)
    if unknown:
        raise ExperimentError(f'{path}: unknown sweep key(s) {unknown} (known: {sorted(SWEEP_KEYS)})')
    axes = _axes(path, spec.get('grid'))
    controllers = spec.get('controllers') or base.controllers
    # Hearts: replayed bags, then synthesized scenarios, one heart per seed.
    hearts: list[tuple[Any, dict[str, dict[str, Any]], str]] = [
        (bag, {}, '') for bag in spec.get('bags') or []
    ]
    hearts += _scenario_hearts(path, spec, base)
    cases: list[SuiteCase] = []
    for bag, heart_parameters, label in hearts:
        for controller in controllers:
            mine = [(n, p, v) for n, p, v in axes if n == controller or n not in CONTROLLERS]
            for combo in itertools.product(*(values for _, _, values in mine)):
                parameters: dict[str, dict[str, Any]] = {n: dict(v) for n, v in heart_parameters.items()}
                for (node, param, _), value in zip(mine, combo, strict=True):
                    parameters.setdefault(node, {})[param] = value
                swept = tuple((f'{n}.{p}', value) for (n, p, _), value in zip(mine, combo, strict=True))
                entry = {'bag': bag, 'controller': controller, 'parameters': parameters, 'label': label}
                cases.append(_case(path, entry, swept))
    cases += [_case(path, entry) for entry in spec.get('cases') or []]
    if not cases:
        raise ExperimentError(f'{path}: the sweep has no case (give bags or cases)')
    return tuple(cases)


def scenario_dir() -> Path:
    """Where seeded scenario files are written: $CARDIAC_SCENARIO_DIR, else ~/.cache/cardiac/scenarios."""
    env = os.environ.get('CARDIAC_SCENARIO_DIR')
    return Path(env) if env else Path.home() / '.cache' / 'cardiac' / 'scenarios'


def seeded_scenario(scenario: Path, seed: int | None) -> Path:
    """``scenario`` (a config/scenarios file) with its ``scenario.seed`` replaced, written under
    ``scenario_dir()`` with its content's hash in the name (so a case key covers the content)."""
    import yaml

    doc = yaml.safe_load(scenario.read_text())
    if not isinstance(doc, dict) or not isinstance(doc.get('scenario'), dict):
        raise ExperimentError(f"{scenario}: expected a top-level 'scenario:' mapping")
    if seed is not None:
        doc['scenario']['seed'] = int(seed)
    text = yaml.safe_dump(doc, sort_keys=False)
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    out = scenario_dir() / f'{scenario.stem}-seed{doc["scenario"].get("seed")}-{digest}.yaml'
    if not out.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_suffix(f'.tmp{os.getpid()}')
        tmp.write_text(text)
        os.replace(tmp, out)
    return out


def _scenario_hearts(path: Path, spec: Mapping[str, Any], base: Experiment):
    """(bag, heart_source parameters, label) per scenario x seed: heart_source synthesizes the
    seeded scenario (``scenario_path``) instead of replaying a bag (the base bag stays the
    experiment's, unused)."""
    from .experiment import resolve_path

    scenarios = spec.get('scenarios') or []
    seeds = spec.get('seeds')
    if seeds is not None and (
        not isinstance(seeds, list) or not all(isinstance(v, int) and not isinstance(v, bool) for v in seeds)
    ):
        raise ExperimentError(f'{path}: sweep.seeds must be a list of integers, got {seeds!r}')
    if seeds and not scenarios:
        raise ExperimentError(f'{path}: sweep.seeds needs sweep.scenarios (bags have their recorded heart)')
    if scenarios and base.duration <= 0.0:
        raise ExperimentError(f'{path}: scenario cases need experiment.duration > 0 [s]')
    hearts = []
    for text in scenarios:
        scenario = resolve_path(text, 'scenario')
        if not scenario.is_file():
            raise ExperimentError(f'{path}: sweep.scenarios entry {text!r} is not a file ({scenario})')
        for seed in seeds or [None]:
            seeded = seeded_scenario(scenario, seed)
            label = scenario.stem if seed is None else f'{scenario.stem}-seed{seed}'
            hearts.append(
                (str(base.bag), {'heart_source': {'bag_path': '', 'scenario_path': str(seeded)}}, label)
            )
    return hearts


def with_grid(suite: Suite, texts: Iterable[str]) -> Suite:
    """``suite`` with command-line axes ``NODE.PARAMETER=V1,V2,...`` (or ``=[V1, V2]``) crossed
    into every case they apply to."""
    cases = list(suite.cases)
    for text in texts:
        if '=' not in text:
            raise ExperimentError(f'--grid {text!r}: expected NODE.PARAMETER=V1,V2,...')
        name, _, raw = text.partition('=')
        values = parse_value(raw) if raw.strip().startswith('[') else [parse_value(v) for v in raw.split(',')]
        ((node, param, values),) = _axes(Path('--grid'), {name: values})
        expanded = []
        for case in cases:
            if node in CONTROLLERS and node != case.controller:
                expanded.append(case)
                continue
            for value in values:
                parameters = {n: dict(v) for n, v in case.parameters.items()}
                parameters.setdefault(node, {})[param] = value
                expanded.append(replace(case, parameters=parameters, swept=(*case.swept, (name, value))))
        cases = expanded
    return replace(suite, cases=tuple(cases))


# ---------------------------------------------------------------------------------------------
# Cache keys


def _hash_files(digest: Any, files: Iterable[Path], root: Path) -> None:
    for file in sorted(files):
        digest.update(str(file.relative_to(root)).encode())
        digest.update(b'\0')
        digest.update(hashlib.sha256(file.read_bytes()).digest())


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """SHA-256 over the source of every workspace package (as imported) and config/'s parameter
    and scenario files: a result computed by other code or other defaults never matches."""
    digest = hashlib.sha256()
    for package in CODE_PACKAGES:
        spec = importlib.util.find_spec(package)
        if spec is None or not spec.submodule_search_locations:
            raise ExperimentError(f'cannot find package {package} (source the workspace: . scripts/env.sh)')
        root = Path(next(iter(spec.submodule_search_locations)))
        digest.update(package.encode())
        _hash_files(digest, (p for p in root.rglob('*.py') if '__pycache__' not in p.parts), root)
    config = config_dir()
    _hash_files(digest, [*config.glob('*.yaml'), *config.glob('scenarios/*.yaml')], config)
    return digest.hexdigest()


@functools.lru_cache(maxsize=64)
def _bag_digest(bag: str, stamp: tuple[tuple[str, int, int], ...]) -> str:
    digest = hashlib.sha256()
    root = Path(bag)
    _hash_files(digest, (root / name for name, _, _ in stamp), root)
    return digest.hexdigest()


def bag_digest(bag: Path) -> str:
    """SHA-256 of a heart bag's files (names and content; memoized by size and mtime)."""
    if not bag.is_dir():
        raise ExperimentError(f'heart bag {bag} does not exist')
    stamp = tuple(
        (p.name, p.stat().st_size, p.stat().st_mtime_ns) for p in sorted(bag.iterdir()) if p.is_file()
    )
    return _bag_digest(str(bag), stamp)


def case_inputs(suite: Suite, case: SuiteCase, duration: float | None, overrides=()) -> dict[str, Any]:
    """Everything a case's result depends on, as a JSON-able mapping (what its key hashes)."""
    exp = suite.experiment(case, duration, overrides)
    experiment = {
        f.name: getattr(exp, f.name) for f in fields(exp) if f.name not in ('bag', 'name', 'controllers')
    }
    return {
        'record_version': RECORD_VERSION,
        'experiment': experiment,
        'bag_sha256': bag_digest(exp.bag),
        'run': 'graph' if case.graph else 'offline',
        'code': code_version(),
    }


def case_key(inputs: Mapping[str, Any]) -> str:
    return hashlib.sha256(json.dumps(inputs, sort_keys=True, default=str).encode()).hexdigest()


class Cache:
    """Results by key, one JSON file each (``None``: no cache)."""

    def __init__(self, root: Path | None):
        self.root = root

    def _path(self, key: str) -> Path:
        assert self.root is not None
        return self.root / key[:2] / f'{key}.json'

    def get(self, key: str) -> dict[str, Any] | None:
        if self.root is None:
            return None
        try:
            document = json.loads(self._path(key).read_text())
        except (OSError, ValueError):
            return None
        record = document.get('record') if isinstance(document, dict) else None
        return record if isinstance(record, dict) and record.get('key') == key else None

    def put(self, key: str, inputs: Mapping[str, Any], record: Mapping[str, Any]) -> None:
        if self.root is None:
            return
        path = self._path(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f'.tmp{os.getpid()}')
        tmp.write_text(json.dumps({'inputs': inputs, 'record': record}, indent=1, default=str))
        os.replace(tmp, path)  # atomic: an interrupted write leaves no half entry


# ---------------------------------------------------------------------------------------------
# One case


def _jsonable(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)  # 'nan', 'inf': JSON has no such numbers
    if hasattr(value, 'item'):
        return _jsonable(value.item())
    return value


def _base_record(case: SuiteCase, run: str) -> dict[str, Any]:
    record: dict[str, Any] = dict.fromkeys(RECORD_FIELDS, 'nan')
    record.update(
        scenario=case.scenario,
        bag=str(case.bag),
        controller=case.controller,
        run=run,
        scored_against='-',
        parameters=json.dumps(case.parameters, sort_keys=True),
        swept=case.swept_text,
        swept_values=json.dumps(dict(case.swept), sort_keys=True, default=str),
        frequency_truth=False,
        safety_events=0,
        diverged=False,
    )
    return record


def evaluate_case(
    suite: Suite, case: SuiteCase, duration: float | None, overrides: tuple[str, ...], key: str, out: Path
) -> dict[str, Any]:
    """Run ``case`` (offline, or through the graph when ``case.graph``) and return its record;
    an exception or a failed graph run is a record with status ``failed: ...``, never raised."""
    start = time.perf_counter()
    record = _base_record(case, 'graph' if case.graph else 'offline')
    try:
        if case.graph:
            run_dir = out / case.scenario / case.controller
            if case.parameters:
                run_dir = run_dir / key[:8]
            result, run = run_case_graph(suite, case, run_dir, duration, overrides)
            if result is None:
                record.update(status=f'failed: graph exit {run.exit_code} ({run.message})', key=key)
                record['wall_s'] = time.perf_counter() - start
                return record
        else:
            result = run_case_offline(suite, case, duration, overrides)
    except Exception as exc:  # a failing case is a row, not the end of the sweep
        text = ' '.join(str(exc).split())[:300]
        record.update(status=f'failed: {type(exc).__name__}: {text}', key=key)
        record['wall_s'] = time.perf_counter() - start
        return record
    record.update({name: _jsonable(value) for name, value in csv_row(result).items()})
    scenario_path = case.parameters.get('heart_source', {}).get('scenario_path')
    if scenario_path:
        record['bag'] = str(scenario_path)  # a synthesized heart: its (seeded) scenario file
    record.update(
        frequency_truth=result.has_frequency_truth,
        swept=case.swept_text,
        status='ok',
        key=key,
        safety_events=int(result.safety_events),
        diverged=bool(result.diverged),
    )
    return record


# ---------------------------------------------------------------------------------------------
# Running on Dask


def start_client(scheduler: str | None, workers: int, host: str = '127.0.0.1'):
    """A ``dask.distributed.Client``: of the cluster at ``scheduler`` (tcp://HOST:PORT), or of a
    new ``LocalCluster`` of ``workers`` single-threaded processes on ``host`` (scheduler, workers
    and dashboard; 127.0.0.1 unless asked). Returns (client, cluster or None)."""
    from dask.distributed import Client, LocalCluster

    os.environ.setdefault('OMP_NUM_THREADS', '1')  # workers inherit it: one core per case
    if scheduler:
        try:
            return Client(scheduler, timeout='20s'), None
        except (OSError, TimeoutError) as exc:
            raise ExperimentError(f'--scheduler {scheduler}: cannot connect ({exc})') from None
    cluster = LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host=host,
        dashboard_address=f'{host}:0',
        worker_dashboard_address=None,
        silence_logs=logging.ERROR,
    )
    return Client(cluster), cluster


def _dashboard(client: Any) -> str:
    if importlib.util.find_spec('bokeh') is None:
        return 'off (needs bokeh, not a dependency: pip install bokeh to see it)'
    return str(client.dashboard_link)


def _progress_line(done: int, total: int, record: Mapping[str, Any], started: float) -> str:
    width = 24
    filled = int(width * done / max(total, 1))
    rms = record.get('rms_after_mm')
    try:
        figure = f'{float(rms):.3f} mm'
    except (TypeError, ValueError):
        figure = '-'
    status = record['status'] if record['status'] != 'ok' else figure
    swept = f' [{record["swept"]}]' if record.get('swept') else ''
    return (
        f'[{"#" * filled}{"." * (width - filled)}] {done}/{total} {time.perf_counter() - started:5.0f} s  '
        f'{record["scenario"]} / {record["controller"]}{swept} ({record["run"]}, {record["cache"]}): {status}'
    )


def run_cases(
    suite: Suite,
    out: Path,
    *,
    duration: float | None = None,
    overrides: tuple[str, ...] = (),
    cache: Cache | None = None,
    client: Any = None,
    scheduler: str | None = None,
    workers: int = 1,
    host: str = '127.0.0.1',
    on_record: Callable[[dict[str, Any]], None] | None = None,
    say: Callable[[str], None] = lambda text: print(text, file=sys.stderr, flush=True),
) -> list[dict[str, Any]]:
    """Every case's record, in the suite's case order. Cached cases are read; the rest run on
    ``client`` (or a cluster started here: ``scheduler`` or a LocalCluster of ``workers``; with
    one worker and neither, in this process), the graph cases in this process after them. Each
    new result is cached as it arrives and passed to ``on_record`` (a KeyboardInterrupt there or
    from the user stops the sweep; what was stored stays)."""
    cache = cache or Cache(None)
    overrides = tuple(overrides)
    started = time.perf_counter()
    inputs = [case_inputs(suite, case, duration, overrides) for case in suite.cases]
    keys = [case_key(i) for i in inputs]
    records: list[dict[str, Any] | None] = [None] * len(keys)
    todo: list[int] = []
    for i, key in enumerate(keys):
        hit = None if suite.cases[i].graph else cache.get(key)
        if hit is not None:
            # The label, bag path and swept text are presentation: take them from this sweep.
            hit = dict(hit, cache='hit', scenario=suite.cases[i].scenario, bag=str(suite.cases[i].bag))
            hit['swept'] = suite.cases[i].swept_text
            hit['swept_values'] = json.dumps(dict(suite.cases[i].swept), sort_keys=True, default=str)
            records[i] = hit
        else:
            todo.append(i)
    total, done = len(keys), len(keys) - len(todo)
    say(f'cardiac sweep: {total} cases, {done} from the cache, {len(todo)} to run')

    def finish(i: int, record: dict[str, Any]) -> None:
        nonlocal done
        record['cache'] = 'new'
        if record['status'] == 'ok' and record['run'] == 'offline':
            cache.put(keys[i], inputs[i], record)
        records[i] = record
        done += 1
        say(_progress_line(done, total, record, started))
        if on_record is not None:
            on_record(record)

    offline = [i for i in todo if not suite.cases[i].graph]
    graph = [i for i in todo if suite.cases[i].graph]
    own_client = None
    if offline and client is None and (scheduler or workers > 1):
        own_client, cluster = start_client(scheduler, workers, host)
        client = own_client
        where = scheduler or f'LocalCluster of {workers} worker processes on {host}'
        say(f'cardiac sweep: on {where}; dashboard {_dashboard(client)}')
    try:
        if offline and client is not None:
            from dask.distributed import as_completed

            futures = {
                client.submit(
                    evaluate_case, suite, suite.cases[i], duration, overrides, keys[i], out, pure=False
                ): i
                for i in offline
            }
            try:
                for future in as_completed(futures):
                    i = futures[future]
                    if future.status == 'finished':
                        finish(i, future.result())
                    else:  # the worker died or the task was lost: a row, like any failure
                        record = _base_record(suite.cases[i], 'offline')
                        record.update(status=f'failed: worker: {future.exception()!r}'[:300], key=keys[i])
                        finish(i, record)
            finally:
                for future in futures:
                    if not future.done():
                        future.cancel()
        else:
            for i in offline:
                finish(i, evaluate_case(suite, suite.cases[i], duration, overrides, keys[i], out))
        for i in graph:
            finish(i, evaluate_case(suite, suite.cases[i], duration, overrides, keys[i], out))
    finally:
        if own_client is not None:
            cluster = getattr(own_client, 'cluster', None)
            own_client.close()
            if cluster is not None:
                cluster.close()
    return [r for r in records if r is not None]


# ---------------------------------------------------------------------------------------------
# Table and figures


def _float(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def _truthy(value: Any) -> bool:
    return value is True or str(value) == 'True'


def record_cells(r: Mapping[str, Any]) -> list[str]:
    """A record as the suite table's row (``suite.HEAD``) plus swept and status."""
    truth = _truthy(r.get('frequency_truth'))
    absent = int(_float(r.get('estimates_absent_w_r')) or 0) if truth else 0
    w_r = format_number(_float(r['w_r_rms_rad_s']), 3) if truth else 'no truth'
    if truth and absent:
        w_r = f'{w_r} ({absent} absent)'
    rate = _float(r['sample_rate_hz'])
    return [
        str(r['scenario']),
        format_number(rate, 0),
        str(r['controller']),
        str(r['run']),
        str(r['scored_against']),
        format_number(_float(r['rms_after_mm'])),
        format_number(_float(r['peak_after_mm'])),
        format_number(_float(r['dynamic_torque_rms_nm'])),
        w_r,
        format_number(_float(r['w_c_rms_rad_s']), 3) if truth else 'no truth',
        str(r['safety_events']),
        'YES' if _truthy(r['diverged']) else 'no',
        str(r.get('swept') or '-'),
        str(r['status']),
    ]


def format_grouped(records: list[dict[str, Any]], markdown: bool = False) -> str:
    """One table per scenario (in first-seen order), rows by controller then grid point."""
    order: dict[str, list[dict[str, Any]]] = {}
    for r in records:
        order.setdefault(str(r['scenario']), []).append(r)
    blocks = []
    for scenario, rows in order.items():
        controllers = list(dict.fromkeys(r['controller'] for r in rows))
        rows = sorted(rows, key=lambda r: controllers.index(r['controller']))
        title = f'**{scenario}**' if markdown else f'-- {scenario}'
        blocks.append(
            title
            + '\n\n' * markdown
            + '\n' * (not markdown)
            + render_table(TABLE_HEAD, [record_cells(r) for r in rows], markdown)
        )
    return '\n\n'.join(blocks)


def _label(name: str) -> str:
    return ''.join(c if c.isalnum() or c in '._-' else '_' for c in name)


def write_figures(records: list[dict[str, Any]], out: Path) -> list[Path]:
    """error_by_scenario.png (median RMS after the transient per scenario and controller, bars
    from the best to the worst grid point) and error_vs_<parameter>.png per swept parameter."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np

    ok = [r for r in records if r['status'] == 'ok' and math.isfinite(_float(r['rms_after_mm']))]
    if not ok:
        return []
    written = []
    scenarios = list(dict.fromkeys(r['scenario'] for r in ok))
    controllers = list(dict.fromkeys(r['controller'] for r in ok))
    fig, ax = plt.subplots(figsize=(max(6.0, 1.2 * len(scenarios) * max(1, len(controllers)) / 2), 4.5))
    width = 0.8 / len(controllers)
    for j, controller in enumerate(controllers):
        med, lo, hi = [], [], []
        for scenario in scenarios:
            v = [
                _float(r['rms_after_mm'])
                for r in ok
                if r['scenario'] == scenario and r['controller'] == controller
            ]
            m = float(np.median(v)) if v else math.nan
            med.append(m)
            lo.append(m - min(v) if v else 0.0)
            hi.append(max(v) - m if v else 0.0)
        x = np.arange(len(scenarios)) + (j - (len(controllers) - 1) / 2) * width
        ax.bar(x, med, width, yerr=[lo, hi], capsize=3, label=controller)
    ax.set_xticks(np.arange(len(scenarios)), scenarios, rotation=30, ha='right')
    ax.set_yscale('log')
    ax.axhline(DIVERGED_RMS_MM, color='red', lw=0.8, ls='--', label=f'diverged ({DIVERGED_RMS_MM:g} mm)')
    ax.set_ylabel('RMS tracking error after the transient [mm]')
    ax.set_title('Error by scenario and controller (median; bars: best to worst grid point)')
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = out / 'error_by_scenario.png'
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)

    swept_names = list(dict.fromkeys(name for r in ok for name in _swept(r)))
    for name in swept_names:
        fig, ax = plt.subplots(figsize=(6.4, 4.5))
        series: dict[str, list[tuple[float, float]]] = {}
        for r in ok:
            value = _float(_swept(r).get(name))
            if math.isfinite(value):
                series.setdefault(f'{r["scenario"]} / {r["controller"]}', []).append(
                    (value, _float(r['rms_after_mm']))
                )
        for label, points in series.items():
            points.sort()
            ax.plot([p[0] for p in points], [p[1] for p in points], 'o-', label=label)
        ax.set_xlabel(name)
        ax.set_ylabel('RMS tracking error after the transient [mm]')
        ax.set_yscale('log')
        ax.set_title(f'Error against {name}')
        ax.legend(fontsize=7)
        fig.tight_layout()
        path = out / f'error_vs_{_label(name)}.png'
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def _swept(record: Mapping[str, Any]) -> dict[str, Any]:
    try:
        values = json.loads(str(record.get('swept_values') or '{}'))
    except ValueError:
        return {}
    return values if isinstance(values, dict) else {}


def write_sweep_outputs(records: list[dict[str, Any]], out: Path, header: str, figures: bool = True) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / 'table.txt').write_text(header + '\n\n' + format_grouped(records) + '\n')
    (out / 'table.md').write_text(header + '\n\n' + format_grouped(records, markdown=True) + '\n')
    with (out / 'results.csv').open('w', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=RECORD_FIELDS, extrasaction='ignore')
        writer.writeheader()
        for r in records:
            writer.writerow(r)
    if figures:
        write_figures(records, out)


def default_cache_dir() -> Path:
    """$CARDIAC_CACHE_DIR, else ~/.cache/cardiac/cases."""
    env = os.environ.get('CARDIAC_CACHE_DIR')
    return Path(env) if env else Path.home() / '.cache' / 'cardiac' / 'cases'


def run_sweep(
    suite: Suite,
    out: Path,
    *,
    duration: float | None = None,
    overrides: tuple[str, ...] = (),
    cache_dir: Path | None = None,
    client: Any = None,
    scheduler: str | None = None,
    workers: int = 1,
    host: str = '127.0.0.1',
    command: str = 'cardiac sweep',
    strict: bool = False,
    figures: bool = True,
    on_record: Callable[[dict[str, Any]], None] | None = None,
) -> tuple[int, list[dict[str, Any]]]:
    """Run, print and write the sweep (module docstring); (exit code, records). Exit 0 when every
    case has its row; with ``strict`` 6 when a case diverged or needed the supervisor, 3 when one
    failed."""
    start = time.perf_counter()
    print(f'cardiac sweep: {len(suite.cases)} cases from {suite.path} -> {out}', file=sys.stderr)
    records = run_cases(
        suite,
        out,
        duration=duration,
        overrides=overrides,
        cache=Cache(cache_dir),
        client=client,
        scheduler=scheduler,
        workers=workers,
        host=host,
        on_record=on_record,
    )
    wall = time.perf_counter() - start
    hits = sum(1 for r in records if r['cache'] == 'hit')
    failed = [r for r in records if r['status'] != 'ok']
    diverged = [r for r in records if _truthy(r['diverged'])]
    supervised = [
        r for r in records if r['status'] == 'ok' and int(r['safety_events']) and not _truthy(r['diverged'])
    ]
    graph_runs = sum(1 for r in records if r['run'] == 'graph')
    header = (
        f'`{command}`: {len(records)} cases ({len(records) - graph_runs} offline core loop, '
        f'{graph_runs} ROS graph; {hits} from the cache), {wall:.0f} s wall. Tracking error after '
        f't = {suite.base.transient_s:g} s against the truth (synthetic bags) or the measured POI '
        f"(recordings); tau_dyn = RMS of tau - N(theta); safety events = robot_sim's supervisor "
        f'acted; diverged = non-finite or RMS after > {DIVERGED_RMS_MM:g} mm; swept = the grid '
        f'values; status = ok or why the case failed.'
    )
    write_sweep_outputs(records, out, header, figures)
    print(header)
    print(format_grouped(records))
    print(
        f'\n{len(records)} cases: {len(failed)} failed, {len(diverged)} diverged, {len(supervised)} '
        f'needed the supervisor; {hits} from the cache; table, CSV and figures in {out}',
        file=sys.stderr,
    )
    for r in failed:
        print(
            f'cardiac sweep: {r["scenario"]} / {r["controller"]} [{r["swept"]}]: {r["status"]}',
            file=sys.stderr,
        )
    code = 0
    if strict and failed:
        code = EXIT_GRAPH_FAILED
    elif strict and (diverged or supervised):
        code = EXIT_DIVERGED
    return code, records


__all__ = [
    'Cache',
    'case_inputs',
    'case_key',
    'code_version',
    'default_cache_dir',
    'evaluate_case',
    'expand_cases',
    'format_grouped',
    'run_cases',
    'run_sweep',
    'start_client',
    'with_grid',
    'write_figures',
]
