"""System tests: the real node graph over DDS (loopback, leased domain) on the benchmark heart bag.

* both controllers reach their accuracy bars on bags/benchmark_heart (RMS of |p(theta) - y_truth|
  at the truth samples after 2 s: regulator <= 0.15 mm (issue 3), MPC <= 0.20 mm (src/mpc_pkg/
  README.md measures 0.175 mm at 1 kHz); measured here 0.122 / 0.175 mm). The regulator (the
  method under study) runs through the graph, 30 s; the MPC runs on the offline loop
  (``offline.run_offline``: the graph's cores, parameters and supervisor), which equals the graph
  to 1e-9 for every controller (test_system_lockstep.py, test_system_suite.py for the MPC): the
  same figures in a fraction of the time (the MPC graph was the suite's longest run);
* nothing is lost over 30 s of the graph: per topic, the messages read back from the bag equal
  what the publishers counted in their stats files (and what the recorder counted);
* effort near the README's figures: dynamic torque RMS (tau - N(theta), whole run) measured
  0.0490 N m (regulator; main's regulator before issue 9: 0.0317) and 0.1037 N m (MPC), bars
  +-20 %; the regulator's peak |tau| after the 2 s transient, measured 0.259 / 0.175 / 0.091 N m
  (main before issue 9: 0.260 / 0.124 / 0.076), stays within 1.25x of that, which is under
  the continuous limits 0.38 / 0.32 / 0.32 N m (the peak limits, which the controllers clip to,
  could not fail).

Every controller over short lockstep runs (determinism, graph == offline, /tracking/error,
compare and report): test_system_lockstep.py; losses and wall clock: test_system_recording.py.
"""

from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from heart_tracking_bringup.compare import ACCURACY_BARS_MM
from heart_tracking_bringup.core.metrics import SCORED_AGAINST_TRUTH, MetricsParams
from heart_tracking_bringup.experiment import load_preset
from heart_tracking_bringup.offline import run_offline
from heart_tracking_bringup.runner import GraphRunner
from heart_tracking_bringup.scoring import score_arrays, score_run
from tracking_common_pkg.ros_env import lease_domain_id
from tracking_common_pkg.stats import read_stats

pytestmark = pytest.mark.ros

WORKSPACE = Path(__file__).resolve().parents[1]
BENCHMARK = WORKSPACE / 'bags' / 'benchmark_heart'
#: Measured on the benchmark (module docstring): dynamic torque RMS [N m], regulator peak after 2 s.
DYNAMIC_TORQUE_RMS_NM = {'output_regulator': 0.0490, 'mpc_controller': 0.1037}
REGULATOR_PEAK_AFTER_NM = np.array([0.259, 0.175, 0.091])
CONTINUOUS_LIMITS_NM = np.array([0.38, 0.32, 0.32])


def run_graph(out: Path, controller: str, bag: Path, duration: float = 0.0, overrides=()):
    exp = load_preset('benchmark')
    exp = replace(exp, bag=bag, controller=controller, duration=duration).with_overrides(list(overrides))
    lease = lease_domain_id()
    try:
        result = GraphRunner(exp, out, domain_id=lease.domain_id).run()
    finally:
        lease.release()
    return result


def publisher_counts(run_dir: Path) -> dict[str, int]:
    """Messages per topic the publishers counted (every stats file but the recorder's)."""
    total: Counter = Counter()
    for path in sorted((run_dir / 'stats').glob('*.json')):
        if path.name != 'bag_recorder.json':
            total.update(read_stats(path)['published'])
    return {topic: n for topic, n in total.items() if n}


def _check_complete(result, bag_counts: dict[str, int]):
    """Exit 0; the bag read back (``bag_counts``) holds what every publisher counted, per topic."""
    assert result.exit_code == 0, result.message
    published = publisher_counts(result.out_dir)
    assert bag_counts == published
    assert {t: p for t, (p, _) in result.counts.items() if p} == published
    assert all(p == r for p, r in result.counts.values()), result.counts
    k = round(result.sim_duration_s * 1000.0)
    for topic in ('/clock', '/joint_states', '/robot/tip', '/effort_controller/commands', '/tracking/error'):
        assert published[topic] == k, (topic, published[topic])


@pytest.fixture(scope='module')
def regulator_run(tmp_path_factory):
    out = tmp_path_factory.mktemp('benchmark')
    return run_graph(out / 'output_regulator', 'output_regulator', BENCHMARK)


def _check_bars_and_effort(controller: str, rms_after_mm: float, scored: int, dynamic_rms: float) -> None:
    bar = ACCURACY_BARS_MM[controller]
    assert rms_after_mm <= bar, f'{controller}: {rms_after_mm:.4f} mm > {bar} mm'
    # Every truth sample the joint states cover is scored: steps k = 0 .. K-1 (the state at t_K = 30 s
    # is not published), so the samples with stamp <= 29.999 s: all but the last.
    assert scored == 7710
    measured = DYNAMIC_TORQUE_RMS_NM[controller]
    assert 0.8 * measured <= dynamic_rms <= 1.2 * measured, dynamic_rms


@pytest.mark.slow
def test_regulator_reaches_its_bars_through_the_graph_and_nothing_is_lost(regulator_run):
    result = regulator_run
    score = score_run(result.bag, 2.0)
    record = score.record
    _check_complete(result, record.counts)
    assert record.counts['/heart/poi'] == 7711
    _check_bars_and_effort(
        'output_regulator', score.tracking.rms_after_mm, score.tracking.times.size, score.effort.dynamic_rms
    )
    peak_after = np.max(np.abs(record.tau[record.command_t >= 2.0]), axis=0)
    assert np.all(peak_after <= 1.25 * REGULATOR_PEAK_AFTER_NM), peak_after
    assert np.all(1.25 * REGULATOR_PEAK_AFTER_NM < CONTINUOUS_LIMITS_NM)


@pytest.mark.slow
def test_mpc_reaches_its_bars_on_the_benchmark():
    """The MPC on the offline loop of the graph (module docstring), the whole 30 s bag."""
    run = run_offline(
        replace(load_preset('benchmark'), bag=BENCHMARK, controller='mpc_controller', duration=0.0)
    )
    res, stream = run.result, run.stream
    assert res.counters['safety_events'] == 0
    t_heart = stream.stamps_ns * 1e-9
    assert t_heart.size == 7711
    no_estimates = (np.zeros(0), np.zeros((0, 2)))
    scores = score_arrays(
        (res.stamps_ns * 1e-9, res.theta, res.dtheta),
        (res.theta, res.tau),
        (t_heart, stream.positions),
        (t_heart, stream.truth_positions),
        no_estimates,
        no_estimates,
        MetricsParams(transient_s=2.0, robot=run.phantom),
    )
    assert scores.scored_against == SCORED_AGAINST_TRUTH
    _check_bars_and_effort(
        'mpc_controller', scores.tracking.rms_after_mm, scores.tracking.times.size, scores.effort.dynamic_rms
    )
