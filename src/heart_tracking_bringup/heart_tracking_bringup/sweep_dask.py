"""Running a sweep's cases: one case's record (``evaluate_case``: offline or through the graph,
a failure is a row), and every case of a suite (``run_cases``: read from the cache, the rest on
a Dask cluster or in this process, graph cases after them, each stored as it arrives)."""

from __future__ import annotations

from collections.abc import Callable, Mapping
import importlib.util
import json
import logging
import math
import os
from pathlib import Path
import sys
import time
from typing import Any

from .experiment import ExperimentError
from .suite import Suite, SuiteCase, csv_row, run_case_graph, run_case_offline
from .sweep_cache import Cache, case_inputs, case_key
from .sweep_output import RECORD_FIELDS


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
