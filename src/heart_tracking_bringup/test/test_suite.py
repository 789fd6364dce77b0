"""``cardiac suite`` end to end on a small subset (offline loop), without DDS.

The table the command writes must equal metrics computed here independently: the loop run with
cores built from their dataclass defaults (which config/*.yaml repeat), scored with
``core.metrics`` directly. Also: the scored-against column and sentence for a truth bag and for
the recorded phantom, the suite file's cases, and the exit code of a diverged case.
"""

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from heart_motion_pkg.core.frequency_estimator import FrequencyEstimator
from heart_motion_pkg.heart_bag import read_heart_bag
from heart_tracking_bringup import cardiac
from heart_tracking_bringup.core.metrics import (
    SCORED_AGAINST_MEASURED,
    SCORED_AGAINST_TEXT,
    SCORED_AGAINST_TRUTH,
    MetricsParams,
    effort_score,
    estimator_score,
    tracking_score,
)
from heart_tracking_bringup.experiment import ExperimentError
from heart_tracking_bringup.suite import DIVERGED_RMS_MM, EXIT_DIVERGED, load_suite
from mpc_pkg.core.mpc_params import preset_params
from mpc_pkg.core.receding_horizon_mpc import RecedingHorizonMpc
from robot_sim_pkg.core.phantom_model import PhantomParams
from robot_sim_pkg.core.phantom_plant import PhantomPlant, PlantParams
from robot_sim_pkg.core.safety_supervisor import SafetySupervisor, SafetySupervisorParams
from tracking_controller_pkg.core.computed_torque_pd import ComputedTorquePd, ComputedTorquePdParams
from tracking_controller_pkg.core.lockstep_loop import LoopConfig, run_lockstep

WORKSPACE = Path(__file__).resolve().parents[3]
BAGS = ('short_heart', 'phantom_heart_p0_25hz')
CONTROLLERS = ('mpc_controller', 'computed_torque_pd')  # the suite file's order
DURATION_S = 3.0


def independent(bag: str, controller: str) -> dict:
    rec = read_heart_bag(WORKSPACE / 'bags' / bag)
    stamps = rec.stamps_ns - rec.stamps_ns[0]
    robot = PhantomParams()
    core = (
        ComputedTorquePd(ComputedTorquePdParams(control_rate=1000.0), robot)
        if controller == 'computed_torque_pd'
        else RecedingHorizonMpc(robot, preset_params('tuned', 1000.0))
    )
    res = run_lockstep(
        stamps,
        rec.positions,
        core,
        PhantomPlant(robot, PlantParams(control_rate=1000.0, substeps=2)),
        FrequencyEstimator(),
        LoopConfig(control_rate=1000.0, duration_s=DURATION_S),
        robot,
        supervisor=SafetySupervisor(SafetySupervisorParams(), robot, 1000.0),  # robot_sim's, as the graph
    )
    t = stamps * 1e-9
    reference = rec.truth_positions if rec.truth_positions is not None else rec.positions
    tracking = tracking_score(res.stamps_ns * 1e-9, res.theta, res.dtheta, t, reference, MetricsParams())
    effort = effort_score(res.theta, res.tau, robot)
    w = np.array([[e.w_r, e.w_c] for e in res.estimates]).reshape(-1, 2)
    truth_w = rec.truth_frequencies if rec.truth_frequencies is not None else np.zeros((0, 2))
    estimator = estimator_score(
        np.array([e.stamp for e in res.estimates]), w, t if truth_w.size else np.zeros(0), truth_w
    )
    return {
        'rms_after_mm': tracking.rms_after_mm,
        'peak_after_mm': tracking.peak_after_mm,
        'rms_mm': tracking.rms_mm,
        'dynamic_torque_rms_nm': effort.dynamic_rms,
        'w_c_rms_rad_s': estimator.rms_w_c,
        'scored_against': SCORED_AGAINST_TRUTH
        if rec.truth_positions is not None
        else SCORED_AGAINST_MEASURED,
    }


@pytest.fixture(scope='module')
def suite_run(tmp_path_factory):
    out = tmp_path_factory.mktemp('suite') / 'out'
    argv = ['suite', '--bags', ','.join(BAGS), '--controllers', ','.join(CONTROLLERS)]
    code = cardiac.main([*argv, '--duration', str(DURATION_S), '--out', str(out)])
    with (out / 'results.csv').open() as stream:
        rows = list(csv.DictReader(stream))
    return code, out, rows


def test_suite_table_equals_independently_computed_metrics(suite_run):
    code, out, rows = suite_run
    # 0: no case diverged nor needed the supervisor -- the recorded phantom at 25 Hz neither (until
    # 2026-12-24 every controller did: a fresh sample was 4-5 mm from any causal tracker there,
    # beyond the 3 mm envelope; robot_sim_pkg.core.safety_envelope)
    assert code == 0
    assert [(r['scenario'], r['controller']) for r in rows] == [(b, c) for b in BAGS for c in CONTROLLERS]
    for row in rows:
        expected = independent(row['scenario'], row['controller'])
        assert row['run'] == 'offline' and row['diverged'] == 'False' and row['safety_events'] == '0'
        assert row['scored_against'] == expected['scored_against']
        for key in ('rms_after_mm', 'peak_after_mm', 'rms_mm', 'dynamic_torque_rms_nm'):
            assert float(row[key]) == pytest.approx(expected[key], rel=1e-12, abs=0.0), (row['scenario'], key)
        if row['scenario'] == 'phantom_heart_p0_25hz':
            assert math.isnan(float(row['w_c_rms_rad_s']))  # no frequency truth: not scored
        else:
            assert float(row['w_c_rms_rad_s']) == pytest.approx(
                expected['w_c_rms_rad_s'], rel=1e-12, nan_ok=True
            )
    # The printed/markdown table holds the same figures, three decimals, and says what it scored against.
    table = (out / 'table.md').read_text()
    for row in rows:
        line = next(
            ln
            for ln in table.splitlines()
            if ln.startswith(f'| {row["scenario"]} |') and row['controller'] in ln
        )
        cells = [c.strip() for c in line.strip('|').split('|')]
        assert cells[4] == row['scored_against']
        assert cells[5] == f'{float(row["rms_after_mm"]):.3f}'
        assert cells[10] == row['safety_events'] and cells[11] == 'no'
    assert (out / 'table.txt').is_file()


def test_scored_against_wording_for_truth_and_recording():
    assert SCORED_AGAINST_TEXT[SCORED_AGAINST_TRUTH].startswith('scored against the noise-free heart truth')
    text = SCORED_AGAINST_TEXT[SCORED_AGAINST_MEASURED]
    assert text.startswith('scored against the measured POI') and 'no noise-free truth' in text


def test_suite_file_lists_every_bundled_bag_for_every_controller():
    suite = load_suite('suite')
    bags = sorted(p.name for p in (WORKSPACE / 'bags').iterdir() if (p / 'metadata.yaml').is_file())
    assert sorted({c.bag.name for c in suite.cases}) == bags
    assert len(suite.cases) == 3 * len(bags)


def _one_case(tmp_path, *args):
    out = tmp_path / 'out'
    code = cardiac.main(['suite', *args, '--out', str(out)])
    with (out / 'results.csv').open() as stream:
        (row,) = list(csv.DictReader(stream))
    return code, row


def test_a_case_that_needed_the_supervisor_exits_6(tmp_path):
    # A computed-torque PD with a feedback far too fast for its sample period at 100 Hz control
    # goes unstable; robot_sim's supervisor (in the loop, as in the graph) brings it to rest:
    # counted, exit 6, and not marked diverged (measured 0.99 mm RMS after, one event).
    code, row = _one_case(
        tmp_path, '--bags', 'short_heart', '--controllers', 'computed_torque_pd', '--duration', '2.5',
        '--rate', '100', '--set', 'computed_torque_pd.feedback_natural_frequency=1500.0',
    )  # fmt: skip
    assert code == EXIT_DIVERGED
    assert int(row['safety_events']) == 1 and row['diverged'] == 'False' and row['divergence'] == ''
    assert float(row['rms_after_mm']) < 2.0


def test_an_unsupervised_case_whose_tip_leaves_the_envelope_is_diverged_and_exits_6(tmp_path):
    # The regulator as the paper designs it on a wrong frequency hint (test/test_system_safety.py)
    # with robot_sim's supervisor disabled: nothing stops it, its RMS after 2 s (2.8 mm) is far
    # below DIVERGED_RMS_MM, and the tip goes 15.6 mm past the envelope at 1.04 s (measured): the
    # case is diverged, says so, and the suite exits 6.
    code, row = _one_case(
        tmp_path, '--bags', 'video_rate_25hz', '--controllers', 'output_regulator', '--duration', '2.5',
        '--set', 'output_regulator.default.observer_design=modal',
        '--set', 'output_regulator.default.engagement=initial',
        '--set', 'output_regulator.default.observer_decay_rate=2.0',
        '--set', 'robot_sim.safety.enabled=false',
    )  # fmt: skip
    assert code == EXIT_DIVERGED
    assert row['safety_events'] == '0' and row['diverged'] == 'True'
    assert float(row['rms_after_mm']) < DIVERGED_RMS_MM  # diverged by the envelope, not the RMS
    assert (
        row['divergence'].startswith('the tip went 15.')
        and 'past the safety envelope at 1.0' in row['divergence']
    )
    assert row['divergence'].endswith('the safety supervisor is disabled (robot_sim safety.enabled: false)')


def test_through_a_sensor_gap_the_engaged_regulator_rides_on_its_internal_model(tmp_path):
    """No heart sample for 150 ms at 3.5 s of bags/short_heart (engaged at 2 s): the regulator's
    internal model runs free and keeps the tip within 0.30 mm of the true heart (measured), the
    MPC's previous-cycle prediction 2.64 mm, the PD's extrapolation 5.60 mm; none needs the
    supervisor (the unseen motion the first sample after the gap brings shrinks as the controller
    catches up, ``safety_envelope.unseen_motion``)."""
    from dataclasses import replace

    from heart_tracking_bringup.experiment import load_preset
    from heart_tracking_bringup.fault_data import DataFault, write_fault_bag
    from heart_tracking_bringup.offline import run_offline
    from robot_sim_pkg.core.kinematics import forward_kinematics_rows

    source = WORKSPACE / 'bags' / 'short_heart'
    bag = write_fault_bag(source, [DataFault('dropout', 3.5, 0.15)], tmp_path / 'gap')
    heart = read_heart_bag(source)
    t_heart = (heart.stamps_ns - heart.stamps_ns[0]) * 1e-9
    worst = {}
    for controller in ('output_regulator', 'mpc_controller', 'computed_torque_pd'):
        run = run_offline(replace(load_preset('short'), bag=bag, controller=controller, duration=5.0))
        res = run.result
        t = res.stamps_ns * 1e-9
        truth = np.column_stack([np.interp(t, t_heart, heart.truth_positions[:, i]) for i in range(3)])
        off = np.linalg.norm(forward_kinematics_rows(res.theta, run.phantom) - truth, axis=1) * 1e3
        worst[controller] = float(off[(t >= 3.5) & (t < 3.75)].max())
        assert res.counters['safety_events'] == 0 and run.divergence == '', controller
    assert worst['output_regulator'] < 0.45, worst
    assert worst['output_regulator'] < 0.25 * worst['mpc_controller'] < worst['computed_torque_pd'], worst


@pytest.mark.parametrize('command', ['suite', 'sweep'])
def test_a_duration_not_past_the_transient_is_refused_not_scored_as_diverged(command, tmp_path, capsys):
    """Figures are scored after the 2 s transient: `--duration 2` left nothing to score and every
    case read 'diverged' (NaN figures). Now exit 2 with the reason before any case runs."""
    argv = [command, '--bags', 'short_heart', '--controllers', 'computed_torque_pd', '--duration', '2']
    code = cardiac.main(
        [*argv, '--out', str(tmp_path / 'out'), *(['--no-cache'] if command == 'sweep' else [])]
    )
    assert code == 2
    assert 'duration 2 s is not longer than the 2 s transient' in capsys.readouterr().err
    assert not (tmp_path / 'out').exists()
    suite = load_suite('suite')
    with pytest.raises(ExperimentError, match='not longer than the 2 s transient'):
        suite.experiment(suite.cases[0], duration=1.0)
    assert suite.experiment(suite.cases[0], duration=2.5).duration == 2.5
