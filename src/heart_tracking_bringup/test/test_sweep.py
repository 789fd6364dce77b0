"""``cardiac sweep`` (heart_tracking_bringup.sweep): grid expansion, the result cache, resuming an
interrupted sweep, the same numbers on every Dask worker, and a failing case reported as a row.

Core level (the offline loop, no DDS) on bags/short_heart, 2.5 s per case; one LocalCluster of
two processes on 127.0.0.1 for the module.
"""

from __future__ import annotations

import csv
from dataclasses import replace
import json
import math
from pathlib import Path

import pytest

from heart_tracking_bringup import cardiac
from heart_tracking_bringup.suite import SuiteCase, load_suite
from heart_tracking_bringup.sweep import (
    Cache,
    case_inputs,
    case_key,
    evaluate_case,
    run_cases,
    run_sweep,
    start_client,
    with_grid,
)

WORKSPACE = Path(__file__).resolve().parents[3]
DURATION_S = 2.5
REG_AXIS = 'output_regulator.feedback_natural_frequency'
PD_AXIS = 'computed_torque_pd.feedback_natural_frequency'


def sweep_file(tmp_path: Path, grid: dict, cases: list | None = None, controllers=None) -> Path:
    doc = {
        'experiment': {
            'bag': 'bags/short_heart',
            'controllers': ['output_regulator', 'mpc_controller', 'computed_torque_pd'],
            'duration': DURATION_S,
        },
        'sweep': {
            'bags': ['bags/short_heart'],
            'controllers': controllers or ['output_regulator', 'computed_torque_pd'],
            'grid': grid,
            'cases': cases or [],
        },
    }
    path = tmp_path / 'sweep.yaml'
    path.write_text(json.dumps(doc))  # JSON is YAML
    return path


@pytest.fixture(scope='module')
def client():
    client, cluster = start_client(None, 2, '127.0.0.1')
    yield client
    client.close()
    cluster.close()


def test_grid_expands_per_controller_then_explicit_cases(tmp_path):
    path = sweep_file(
        tmp_path,
        {REG_AXIS: [100.0, 150.0], 'frequency_estimator.varpro.w_c_init': [8.0, 12.0], PD_AXIS: [120.0]},
        cases=[{'bag': 'bags/short_heart', 'controller': 'mpc_controller', 'label': 'extra', 'graph': True}],
    )
    cases = load_suite(str(path)).cases
    # Regulator: its axis x the estimator's (2 x 2); PD: the estimator's x its own (2 x 1); then the case.
    assert [(c.controller, c.swept) for c in cases] == [
        ('output_regulator', ((REG_AXIS, 100.0), ('frequency_estimator.varpro.w_c_init', 8.0))),
        ('output_regulator', ((REG_AXIS, 100.0), ('frequency_estimator.varpro.w_c_init', 12.0))),
        ('output_regulator', ((REG_AXIS, 150.0), ('frequency_estimator.varpro.w_c_init', 8.0))),
        ('output_regulator', ((REG_AXIS, 150.0), ('frequency_estimator.varpro.w_c_init', 12.0))),
        ('computed_torque_pd', (('frequency_estimator.varpro.w_c_init', 8.0), (PD_AXIS, 120.0))),
        ('computed_torque_pd', (('frequency_estimator.varpro.w_c_init', 12.0), (PD_AXIS, 120.0))),
        ('mpc_controller', ()),
    ]
    assert cases[1].parameters == {
        'output_regulator': {'feedback_natural_frequency': 100.0},
        'frequency_estimator': {'varpro.w_c_init': 12.0},
    }
    assert cases[-1].scenario == 'extra' and cases[-1].graph and not cases[0].graph
    # A command-line axis crosses into the cases it applies to only.
    suite = with_grid(load_suite(str(path)), ['computed_torque_pd.tracker_bandwidth=100,200'])
    assert len(suite.cases) == 4 + 2 * 2 + 1
    assert suite.cases[4].parameters['computed_torque_pd'] == {
        'feedback_natural_frequency': 120.0,
        'tracker_bandwidth': 100,
    }
    # The suite file is a sweep: every bag x every controller, no grid.
    assert len(load_suite('suite').cases) == 24


def test_grid_errors_name_the_file_and_key(tmp_path):
    with pytest.raises(ValueError, match=r'sweep\.grid key .nonode\.x. must be NODE\.PARAMETER'):
        load_suite(str(sweep_file(tmp_path, {'nonode.x': [1]})))
    with pytest.raises(ValueError, match='must be a non-empty list'):
        load_suite(str(sweep_file(tmp_path, {REG_AXIS: 3.0})))


def test_case_key_follows_inputs_not_presentation(tmp_path):
    suite = load_suite(
        str(sweep_file(tmp_path, {REG_AXIS: [100.0, 150.0]}, controllers=['output_regulator']))
    )
    a, b = suite.cases
    key_a = case_key(case_inputs(suite, a, None))
    assert key_a == case_key(case_inputs(suite, replace(a, label='renamed'), None))
    assert key_a != case_key(case_inputs(suite, b, None))
    assert key_a != case_key(case_inputs(suite, a, 2.4))
    assert key_a != case_key(case_inputs(suite, a, None, ('robot_sim.initial_position=[0.0, 0.0, 0.0]',)))
    assert key_a != case_key(case_inputs(suite, replace(a, graph=True), None))


def test_cache_hit_on_rerun_and_resume_after_interruption(tmp_path, client):
    suite = load_suite(str(sweep_file(tmp_path, {REG_AXIS: [100.0, 150.0], PD_AXIS: [100.0, 150.0]})))
    cache_dir = tmp_path / 'cache'
    seen = []

    def interrupt_after_two(record):
        seen.append(record)
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_cases(
            suite, tmp_path / 'out', cache=Cache(cache_dir), client=client, on_record=interrupt_after_two
        )
    stored = sorted(p.stem for p in cache_dir.rglob('*.json'))
    assert stored == sorted(r['key'] for r in seen)  # stored as they arrived, nothing half-written
    # Resume: only the two missing cases run.
    resumed = run_cases(suite, tmp_path / 'out', cache=Cache(cache_dir), client=client)
    assert [r['controller'] for r in resumed] == [c.controller for c in suite.cases]  # case order
    assert sorted(r['key'] for r in resumed if r['cache'] == 'hit') == stored
    assert sum(r['cache'] == 'new' for r in resumed) == 2
    assert all(r['status'] == 'ok' for r in resumed)
    # A third run computes nothing and gives the same numbers.
    again = run_cases(suite, tmp_path / 'out', cache=Cache(cache_dir), client=client)
    assert all(r['cache'] == 'hit' for r in again)
    for old, new in zip(resumed, again, strict=True):
        for field in ('rms_after_mm', 'peak_after_mm', 'dynamic_torque_rms_nm', 'wall_s'):
            assert new[field] == old[field]
    # The gains make a difference (the grid is not a no-op): measured 0.26 / 0.23 mm (regulator).
    rms = [float(r['rms_after_mm']) for r in again]
    assert rms[0] != rms[1] and rms[2] != rms[3]
    assert all(0.05 < v < 1.0 for v in rms), rms


def test_same_case_gives_identical_numbers_on_every_worker(tmp_path, client):
    suite = load_suite(str(sweep_file(tmp_path, {REG_AXIS: [150.0]}, controllers=['output_regulator'])))
    (case,) = suite.cases
    key = case_key(case_inputs(suite, case, None))
    workers = sorted(client.scheduler_info()['workers'])
    assert len(workers) == 2
    futures = [
        client.submit(evaluate_case, suite, case, None, (), key, tmp_path, pure=False, workers=[w])
        for w in workers
    ]
    records = [f.result() for f in futures]
    records.append(evaluate_case(suite, case, None, (), key, tmp_path))  # and in this process
    for record in records:
        assert record['status'] == 'ok'
        for field, value in records[0].items():
            if field != 'wall_s':
                assert record[field] == value, field


def test_failing_case_is_a_row_not_the_end_of_the_sweep(tmp_path, client):
    path = sweep_file(
        tmp_path,
        {},
        cases=[
            {
                'bag': 'bags/short_heart',
                'controller': 'output_regulator',
                'parameters': {'output_regulator': {'feedback_natural_frequency': -5.0}},
                'label': 'bad_gain',
            }
        ],
        controllers=['computed_torque_pd'],
    )
    out = tmp_path / 'out'
    code, _ = run_sweep(load_suite(str(path)), out, cache_dir=tmp_path / 'cache', client=client)
    assert code == 0
    with (out / 'results.csv').open() as stream:
        rows = {r['scenario']: r for r in csv.DictReader(stream)}
    assert rows['short_heart']['status'] == 'ok' and float(rows['short_heart']['rms_after_mm']) < 1.0
    bad = rows['bad_gain']
    assert bad['status'].startswith('failed: ') and 'feedback_natural_frequency' in bad['status']
    assert math.isnan(float(bad['rms_after_mm']))
    assert 'failed: ' in (out / 'table.txt').read_text()
    assert (out / 'error_by_scenario.png').stat().st_size > 0
    # Failures are not cached: only the good case is stored.
    assert len(list((tmp_path / 'cache').rglob('*.json'))) == 1
    # --strict makes the failure the exit code (3).
    code, _ = run_sweep(load_suite(str(path)), out, cache_dir=tmp_path / 'cache', client=client, strict=True)
    assert code == 3


def test_cli_sweep_in_process_writes_table_csv_and_figures(tmp_path):
    path = sweep_file(tmp_path, {REG_AXIS: [100.0, 150.0]}, controllers=['output_regulator'])
    out = tmp_path / 'out'
    argv = [
        'sweep',
        '--sweep',
        str(path),
        '--workers',
        '1',
        '--cache',
        str(tmp_path / 'c'),
        '--out',
        str(out),
    ]
    assert cardiac.main(argv) == 0
    with (out / 'results.csv').open() as stream:
        rows = list(csv.DictReader(stream))
    assert [r['swept'] for r in rows] == [f'{REG_AXIS}=100.0', f'{REG_AXIS}=150.0']
    assert all(r['run'] == 'offline' and r['cache'] == 'new' for r in rows)
    assert (out / f'error_vs_{REG_AXIS}.png').is_file() and (out / 'error_by_scenario.png').is_file()
    assert cardiac.main(argv) == 0
    with (out / 'results.csv').open() as stream:
        assert [r['cache'] for r in csv.DictReader(stream)] == ['hit', 'hit']
    assert cardiac.main([*argv[:-2], '--scheduler', 'localhost:1', '--out', str(out)]) == 2


def test_scenario_seeds_are_cases_with_their_own_hearts(tmp_path, monkeypatch):
    monkeypatch.setenv('CARDIAC_SCENARIO_DIR', str(tmp_path / 'scenarios'))
    doc = json.loads(sweep_file(tmp_path, {}).read_text())
    doc['sweep'] = {
        'scenarios': ['config/scenarios/short_heart.yaml'],
        'seeds': [1, 2],
        'controllers': ['computed_torque_pd'],
    }
    path = tmp_path / 'seeds.yaml'
    path.write_text(json.dumps(doc))
    suite = load_suite(str(path))
    assert [c.scenario for c in suite.cases] == ['short_heart-seed1', 'short_heart-seed2']
    files = [Path(c.parameters['heart_source']['scenario_path']) for c in suite.cases]
    assert all(f.parent == tmp_path / 'scenarios' and f.is_file() for f in files)
    assert all(c.parameters['heart_source']['bag_path'] == '' for c in suite.cases)
    records = run_cases(suite, tmp_path / 'out', cache=Cache(tmp_path / 'cache'))
    assert [r['status'] for r in records] == ['ok', 'ok']
    assert [r['bag'] for r in records] == [str(f) for f in files]
    assert all(r['scored_against'] == 'truth' for r in records)
    # Another seed, another heart (noise and variability): other figures, both near the bag's 0.36 mm.
    rms = [float(r['rms_after_mm']) for r in records]
    assert rms[0] != rms[1] and all(0.1 < v < 1.0 for v in rms), rms
    doc['sweep']['seeds'] = ['one']
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r'sweep\.seeds must be a list of integers'):
        load_suite(str(path))


def scenario_case_rows(tmp_path: Path, monkeypatch, scenario: str, controller: str, experiment: dict) -> list:
    """The rows of a one-case sweep: config/scenarios/<scenario>.yaml, seed 1, ``controller``, the
    experiment section of ``sweep_file`` updated with ``experiment``; run in process, no cache."""
    monkeypatch.setenv('CARDIAC_SCENARIO_DIR', str(tmp_path / 'scenarios'))
    doc = json.loads(sweep_file(tmp_path, {}).read_text())
    doc['experiment'].update(experiment)
    doc['sweep'] = {
        'scenarios': [f'config/scenarios/{scenario}.yaml'],
        'seeds': [1],
        'controllers': [controller],
    }
    path = tmp_path / f'{scenario}_case.yaml'
    path.write_text(json.dumps(doc))
    return run_cases(load_suite(str(path)), tmp_path / 'out', cache=None)


def test_a_scenario_case_with_an_impossible_parameter_names_the_scenario_not_the_preset_bag(
    tmp_path, monkeypatch
):
    """A scenario case keeps its preset's bag (never replayed): a bad parameter once failed with
    'short_heart / output_regulator: ...' on a tachycardia case; the row names what the heart was."""
    experiment = {'parameters': {'output_regulator': {'w_r_range': [0.2, 1.0]}}}
    records = scenario_case_rows(tmp_path, monkeypatch, 'tachycardia', 'output_regulator', experiment)
    status = records[0]['status']
    assert status.startswith('failed: ExperimentError: scenario tachycardia-seed1'), status
    assert 'initial_w_r=2.146' in status and 'w_r_range (0.2, 1.0)' in status, status
    assert 'short_heart' not in status, status


def test_suite_case_defaults_keep_the_suite_unchanged():
    case = SuiteCase(WORKSPACE / 'bags' / 'short_heart', 'mpc_controller')
    assert case.swept == () and not case.graph and case.swept_text == ''


def test_a_case_longer_than_its_heart_data_is_a_failed_row_saying_so(tmp_path, monkeypatch):
    """A 12 s case on a 10 s scenario once counted the supervisor's heart-data timeout (at
    10.2 s) as every controller's safety event; now it is a failed row naming the duration, the
    data's end and the scenario, and the bag's own length runs."""
    from heart_tracking_bringup.experiment import ExperimentError
    from heart_tracking_bringup.offline import run_offline

    # short_heart's scenario lasts 8 s
    records = scenario_case_rows(
        tmp_path, monkeypatch, 'short_heart', 'computed_torque_pd', {'duration': 9.0}
    )
    assert [r['status'].split(':')[0] for r in records] == ['failed']
    assert 'duration 9 s is longer than the heart data (last sample at 8 s)' in records[0]['status']
    assert 'scenario short_heart-seed1' in records[0]['status']
    suite = load_suite('suite').select(['short_heart'], ['computed_torque_pd'])
    with pytest.raises(ExperimentError, match=r'bag short_heart .* or 0 for the whole bag'):
        run_offline(suite.experiment(suite.cases[0], 8.5))


@pytest.mark.parametrize('name', ['gain_sweep', 'seed_sweep', 'suite'])
def test_every_bundled_sweep_asks_only_for_heart_data_it_has(name):
    """The README's sweeps run without a failed row: no case is longer than its heart (the bag, or
    the scenario heart_source synthesizes). ``gain_sweep`` asked 10 s of the 8 s short_heart bag
    for every controller (6 failed rows of 48) from the day such cases became errors until this
    test."""
    import yaml

    from heart_tracking_bringup.experiment import heart_bag_duration

    suite = load_suite(name)
    assert suite.cases
    for case in suite.cases:
        experiment = suite.experiment(case)
        scenario = experiment.parameters.get('heart_source', {}).get('scenario_path')
        if scenario:
            heart_s = float(yaml.safe_load(Path(scenario).read_text())['scenario']['duration_s'])
        else:
            heart_s = heart_bag_duration(experiment.bag)
        assert experiment.duration <= heart_s + 1e-6, (
            f'{name}: {case.scenario} / {case.controller}: {experiment.duration} s of a {heart_s} s heart'
        )


def test_a_set_that_names_a_grid_axis_is_refused_before_any_case_runs(tmp_path, capsys):
    # It would run every grid point at the --set value while the table shows the grid's values.
    path = sweep_file(tmp_path, {REG_AXIS: [100.0, 150.0]}, controllers=['output_regulator'])
    out = tmp_path / 'out'
    argv = ['sweep', '--sweep', str(path), '--workers', '1', '--out', str(out)]
    assert cardiac.main([*argv, '--set', f'{REG_AXIS}=1500.0']) == 2
    err = capsys.readouterr().err
    assert f"--set {REG_AXIS}=1500.0: {REG_AXIS} is an axis of the sweep's grid ([100.0, 150.0])" in err
    assert not (out / 'results.csv').exists()
