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

One module per job: ``sweep_grid`` (the cases from the file and ``--grid``), ``sweep_cache``
(case keys, the code version, the store), ``sweep_dask`` (one case's record, running the cases),
``sweep_output`` (table, CSV, figures); this module runs, prints and writes a whole sweep
(``run_sweep``) and names their public functions, so ``from heart_tracking_bringup.sweep import
...`` finds them.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
import sys
import time
from typing import Any

from .experiment import ExperimentError
from .safety_outcome import DIVERGED_MARGIN_MM
from .suite import DIVERGED_RMS_MM, EXIT_DIVERGED, EXIT_GRAPH_FAILED, Suite
from .sweep_cache import Cache, case_inputs, case_key, code_version, default_cache_dir
from .sweep_dask import evaluate_case, run_cases, start_client
from .sweep_grid import expand_cases, with_grid
from .sweep_output import format_grouped, truthy, write_figures, write_sweep_outputs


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
    _check_overrides(suite, overrides)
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
    diverged = [r for r in records if truthy(r['diverged'])]
    supervised = [
        r for r in records if r['status'] == 'ok' and int(r['safety_events']) and not truthy(r['diverged'])
    ]
    graph_runs = sum(1 for r in records if r['run'] == 'graph')
    header = (
        f'`{command}`: {len(records)} cases ({len(records) - graph_runs} offline core loop, '
        f'{graph_runs} ROS graph; {hits} from the cache), {wall:.0f} s wall. Tracking error after '
        f't = {suite.base.transient_s:g} s against the truth (synthetic bags) or the measured POI '
        f"(recordings); tau_dyn = RMS of tau - N(theta); safety events = robot_sim's supervisor "
        f'acted; diverged = non-finite, RMS after > {DIVERGED_RMS_MM:g} mm or the tip '
        f'{DIVERGED_MARGIN_MM:g} mm past the safety envelope; swept = the grid '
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


def _check_overrides(suite: Suite, overrides: tuple[str, ...]) -> None:
    """A ``--set`` naming a grid axis would run every grid point at its value while the table
    shows the grid's: refused (``ExperimentError``, exit 2) before any case runs."""
    axes: dict[str, list] = {}
    for case in suite.cases:
        for name, value in case.swept:
            axes.setdefault(name, []).append(value)
    for text in overrides:
        name = text.split('=', 1)[0].strip()
        if name in axes:
            values = list(dict.fromkeys(axes[name]))
            raise ExperimentError(
                f"--set {text}: {name} is an axis of the sweep's grid ({values}); the --set would "
                'run every grid point at its value. Remove it, or the axis'
            )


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
