"""heart_source and frequency_estimator as real processes over DDS (loopback, leased domain).

The test process plays robot_sim's part (publishes /clock ticks) and checks, against the bundled
short_heart bag: every sample arrives unchanged, the watermark rule, one estimate per boundary
that equals the offline core bit for bit and meets the accuracy targets, the end-of-data marker,
the stats files, and the handling of bad samples and bad bags.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import time

import numpy as np
import pytest

from heart_motion_pkg.core.frequency_estimator import FrequencyEstimator
from heart_motion_pkg.core.frequency_estimator_params import FrequencyEstimatorParams, preset_params
from heart_motion_pkg.heart_bag import read_heart_bag
from heart_motion_pkg.replay import source_stream
from tracking_common_pkg.testing import assert_config_error

WORKSPACE = Path(__file__).resolve().parents[3]
SHORT_BAG = WORKSPACE / 'bags' / 'short_heart'
BENCHMARK_BAG = WORKSPACE / 'bags' / 'benchmark_heart'
CONFIG = WORKSPACE / 'config'
#: Targets of issue 2 (RMS over cycles after the first window, t_b >= 3 s).
W_R_RMS_TARGET = 0.05
W_C_RMS_TARGET = 0.02
TIMEOUT_S = 60.0

pytestmark = pytest.mark.ros


class Probe:
    """An in-test rclpy node: /clock publisher and recorder of the heart topics."""

    def __init__(
        self, with_clock: bool = True, with_poi_publisher: bool = False, with_estimates: bool = True
    ) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PointStamped, Vector3Stamped
        import rclpy
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import Header

        from tracking_common_pkg import topics

        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('heart_nodes_probe', context=self.context)
        from rclpy.executors import SingleThreadedExecutor

        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.poi: list[PointStamped] = []
        self.truth: list[PointStamped] = []
        self.freq_truth: list[Vector3Stamped] = []
        self.estimates: list[DiagnosticArray] = []
        self.end: list[Header] = []
        self.clock_pub = (
            self.node.create_publisher(Clock, topics.CLOCK, topics.STREAM_QOS) if with_clock else None
        )
        self.poi_pub = (
            self.node.create_publisher(PointStamped, topics.HEART_POI, topics.STREAM_QOS)
            if with_poi_publisher
            else None
        )
        self.end_pub = (
            self.node.create_publisher(Header, topics.HEART_END_OF_DATA, topics.MARKER_QOS)
            if with_poi_publisher
            else None
        )
        if not with_poi_publisher:
            self.node.create_subscription(PointStamped, topics.HEART_POI, self.poi.append, topics.STREAM_QOS)
            self.node.create_subscription(
                PointStamped, topics.HEART_POI_TRUTH, self.truth.append, topics.STREAM_QOS
            )
            self.node.create_subscription(
                Vector3Stamped, topics.HEART_FREQUENCIES_TRUTH, self.freq_truth.append, topics.STREAM_QOS
            )
            self.node.create_subscription(
                Header, topics.HEART_END_OF_DATA, self.end.append, topics.MARKER_QOS
            )
        if with_estimates:
            self.node.create_subscription(
                DiagnosticArray, topics.HEART_FREQUENCIES, self.estimates.append, topics.LATCHED_QOS
            )
        self.Clock = Clock

    def spin_until(self, condition, timeout: float, what: str, processes=None) -> None:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                logs = (
                    ''
                    if processes is None
                    else '\n'.join(f'--- {p.name}\n{p.log_tail()}' for p in processes.processes)
                )
                raise AssertionError(f'timed out after {timeout} s waiting for {what}\n{logs}')
            if processes is not None and processes.crashed():
                crashed = processes.crashed()[0]
                raise AssertionError(f'{crashed.name} exited {crashed.poll()}:\n{crashed.log_tail()}')
            self.executor.spin_once(timeout_sec=0.05)

    def publish_clock(self, t_ns: int) -> None:
        from tracking_common_pkg.conversions import ns_to_time

        self.clock_pub.publish(self.Clock(clock=ns_to_time(t_ns)))

    def close(self) -> None:
        if not self.rclpy.ok(context=self.context):
            return
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


@pytest.fixture
def probe_factory():
    probes = []

    def make(**kwargs) -> Probe:
        probe = Probe(**kwargs)
        probes.append(probe)
        return probe

    yield make
    for probe in probes:
        probe.close()


def offline_estimates(stamps_ns, positions, end_ns, params=None) -> list:
    """What the node must publish: the core fed the same samples, boundaries n * 1 s <= end."""
    est = FrequencyEstimator(params or FrequencyEstimatorParams())
    est.add_samples(stamps_ns, positions)
    return [est.estimate(n * 1_000_000_000) for n in range(1, int(end_ns // 1_000_000_000) + 1)]


# One bag: the node's output equals the offline core's bit for bit, so a longer bag (the benchmark,
# 25 s of the suite's time) proved nothing more about the node; the estimator's accuracy on the
# benchmark bag is the core's, tested in test_frequency_estimator.py.
@pytest.mark.parametrize('bag_name', ['short_heart'])
def test_lockstep_replay_and_estimates_match_truth_and_offline_core(
    ros_processes, probe_factory, tmp_path, bag_name
):
    from tracking_common_pkg.conversions import estimate_from_msg, point_from_msg, time_to_ns

    bag = WORKSPACE / 'bags' / bag_name
    rest = [0.01, -0.02, 0.005]
    stream = source_stream(str(bag), '', rest)  # what the node must publish (offline loop's input)
    expected_stamps = stream.stamps_ns
    n = len(expected_stamps)
    n_cycles = int(expected_stamps[-1] // 1_000_000_000)
    probe = probe_factory()
    ros_processes.start_node(
        'heart_motion_pkg',
        'frequency_estimator',
        params_files=[CONFIG / 'frequency_estimator.yaml'],
        params={'stats_file': str(tmp_path / 'fe.json')},
    )
    ros_processes.start_node(
        'heart_motion_pkg',
        'heart_source',
        params_files=[CONFIG / 'heart_source.yaml'],
        params={
            'bag_path': str(bag),
            'min_poi_subscribers': 2,
            'rest_position': rest,
            'stats_file': str(tmp_path / 'hs.json'),
        },
    )
    probe.spin_until(
        lambda: probe.clock_pub.get_subscription_count() >= 1,
        TIMEOUT_S,
        'heart_source to subscribe to /clock',
        ros_processes,
    )
    # A 100 Hz clock, first tick t = 0; stop one tick after the last sample.
    ticks = [k * 10_000_000 for k in range(int(expected_stamps[-1] // 10_000_000) + 2)]
    for t_k in ticks:
        probe.publish_clock(t_k)
    probe.spin_until(
        lambda: len(probe.end) == 1 and len(probe.poi) == len(probe.truth) == len(probe.freq_truth) == n,
        TIMEOUT_S,
        'all samples, their truth and /heart/end_of_data',
        ros_processes,
    )
    probe.spin_until(lambda: len(probe.estimates) >= n_cycles, TIMEOUT_S, 'all estimates', ros_processes)
    for _ in range(10):  # anything extra would arrive now
        probe.executor.spin_once(timeout_sec=0.05)

    stamps = np.array([point_from_msg(m)[0] for m in probe.poi], dtype=np.int64)
    positions = np.array([point_from_msg(m)[1] for m in probe.poi])
    np.testing.assert_array_equal(stamps, expected_stamps)
    np.testing.assert_array_equal(positions, stream.positions)
    recording = read_heart_bag(bag)
    np.testing.assert_array_equal(positions, recording.positions + np.array(rest))
    np.testing.assert_array_equal(
        [point_from_msg(m)[1] for m in probe.truth], recording.truth_positions + np.array(rest)
    )
    np.testing.assert_array_equal(
        [(m.vector.x, m.vector.y) for m in probe.freq_truth], recording.truth_frequencies
    )
    assert time_to_ns(probe.end[0].stamp) == int(expected_stamps[-1])
    assert probe.end[0].frame_id == bag_name

    estimates = [estimate_from_msg(m) for m in probe.estimates]
    assert [e.stamp_ns for e in estimates] == [k * 1_000_000_000 for k in range(1, n_cycles + 1)]
    offline = offline_estimates(
        expected_stamps, recording.positions + np.array(rest), int(expected_stamps[-1])
    )
    for got, want in zip(estimates, offline, strict=True):
        assert (got.status, got.w_r_status, got.w_c_status) == (want.status, want.w_r_status, want.w_c_status)
        for name in ('w_r', 'w_c', 'residual'):
            a, b = getattr(got, name), getattr(want, name)
            assert (math.isnan(a) and math.isnan(b)) or a == b, (got.stamp_ns, name, a, b)
    # Before the 2 s minimum window there is nothing to fit and no initial guess (varpro); w_c
    # is fitted from 2 s, w_r claimed once the window spans two breaths (t_b = 6 s here).
    assert [e.status for e in estimates[:2]] == ['unavailable', 'unavailable']
    assert estimates[0].w_c_status == 'unavailable'
    assert all(e.w_c_status == 'fitted' for e in estimates[1:])
    fitted = estimates[5:]
    assert all(e.status == 'ok' for e in fitted)
    truth = np.array(
        [recording.truth_frequencies[np.searchsorted(expected_stamps, e.stamp_ns)] for e in fitted]
    )
    err_r = np.array([e.w_r for e in fitted]) - truth[:, 0]
    err_c = np.array([e.w_c for e in fitted]) - truth[:, 1]
    assert math.sqrt(np.mean(err_r**2)) <= W_R_RMS_TARGET, err_r
    assert math.sqrt(np.mean(err_c**2)) <= W_C_RMS_TARGET, err_c

    codes = ros_processes.stop_all()
    assert codes == {'heart_source': 0, 'frequency_estimator': 0}, codes
    hs = json.loads((tmp_path / 'hs.json').read_text())
    fe = json.loads((tmp_path / 'fe.json').read_text())
    assert hs['published']['/heart/poi'] == n and hs['published']['/heart/end_of_data'] == 1
    assert hs['received']['/clock'] == len(ticks)
    assert fe['received']['/heart/poi'] == n and fe['published']['/heart/frequencies'] == n_cycles
    assert fe['counters']['non_finite_samples'] == 0 and fe['counters']['non_monotonic_samples'] == 0


def test_watermark_rule_one_sample_ahead(ros_processes, probe_factory):
    """On /clock = t_k the source publishes every sample <= t_k plus exactly one later sample."""
    from tracking_common_pkg.conversions import point_from_msg

    recording = read_heart_bag(SHORT_BAG)
    stamps = recording.stamps_ns - recording.stamps_ns[0]
    probe = probe_factory()
    ros_processes.start_node(
        'heart_motion_pkg', 'heart_source', params={'bag_path': str(SHORT_BAG), 'min_poi_subscribers': 1}
    )
    probe.spin_until(
        lambda: probe.clock_pub.get_subscription_count() >= 1,
        TIMEOUT_S,
        'heart_source to subscribe to /clock',
        ros_processes,
    )
    for t_k, expected in ((0, 2), (1_000_000, 2), (3_891_051, 3), (50_000_000, 14), (49_000_000, 14)):
        # t = 0: sample 0 and the watermark 1; 1 ms: nothing new; t = stamp 1: sample 2 as
        # watermark; 50 ms: samples <= 50 ms (0..12) plus 13; a tick back in time is ignored.
        probe.publish_clock(t_k)
        probe.spin_until(
            lambda e=expected: len(probe.poi) >= e, TIMEOUT_S, f'{expected} samples', ros_processes
        )
        for _ in range(6):
            probe.executor.spin_once(timeout_sec=0.05)
        assert len(probe.poi) == expected, (t_k, len(probe.poi))
        assert point_from_msg(probe.poi[-1])[0] == stamps[expected - 1]
    assert probe.end == []


@pytest.mark.parametrize('mode', ['varpro', 'paper'])
def test_estimator_drops_and_counts_bad_samples(ros_processes, probe_factory, tmp_path, mode):
    """NaN/inf and non-increasing samples are counted and never fitted; end of data flushes."""
    from tracking_common_pkg.conversions import estimate_from_msg, ns_to_time, point_msg

    recording = read_heart_bag(SHORT_BAG)
    stamps = recording.stamps_ns - recording.stamps_ns[0]
    positions = recording.positions
    probe = probe_factory(with_clock=False, with_poi_publisher=True)
    ros_processes.start_node(
        'heart_motion_pkg',
        'frequency_estimator',
        params={'stats_file': str(tmp_path / 'fe.json'), 'mode': mode},
    )
    probe.spin_until(
        lambda: probe.poi_pub.get_subscription_count() >= 1,
        TIMEOUT_S,
        'frequency_estimator to subscribe to /heart/poi',
        ros_processes,
    )
    bad_nan = {100, 1500}
    bad_inf = {700}
    for j in range(len(stamps)):
        p = positions[j].copy()
        if j in bad_nan:
            p[1] = math.nan
        if j in bad_inf:
            p[0] = math.inf
        probe.poi_pub.publish(point_msg(int(stamps[j]), p))
        if j == 900:  # a repeated and an older stamp
            probe.poi_pub.publish(point_msg(int(stamps[j]), positions[j]))
            probe.poi_pub.publish(point_msg(int(stamps[j - 5]), positions[j - 5]))
    from std_msgs.msg import Header

    probe.end_pub.publish(Header(stamp=ns_to_time(int(stamps[-1])), frame_id='test'))
    probe.spin_until(lambda: len(probe.estimates) >= 8, TIMEOUT_S, '8 estimates', ros_processes)
    keep = np.array([j not in bad_nan | bad_inf for j in range(len(stamps))])
    offline = offline_estimates(stamps[keep], positions[keep], int(stamps[-1]), preset_params(mode))
    got = [estimate_from_msg(m) for m in probe.estimates]
    assert [(e.stamp_ns, e.status) for e in got] == [(e.stamp_ns, e.status) for e in offline]
    for a, b in zip(got, offline, strict=True):
        for name in ('w_r', 'w_c', 'residual'):
            x, y = getattr(a, name), getattr(b, name)
            assert x == y or (math.isnan(x) and math.isnan(y)), (mode, a.stamp_ns, name, x, y)
    if mode == 'paper':
        assert all(e.status == 'ok' for e in got)
    assert ros_processes.stop_all() == {'frequency_estimator': 0}
    counters = json.loads((tmp_path / 'fe.json').read_text())['counters']
    assert counters['non_finite_samples'] == 3
    assert counters['non_monotonic_samples'] == 2
    assert counters['samples_accepted'] == len(stamps) - 3


@pytest.mark.parametrize('case', ['waits', 'no_quota', 'seen_before', 'one_after_another'])
def test_a_stopped_estimator_waits_for_its_estimate_subscribers_then_delivers(
    ros_processes, probe_factory, tmp_path, case
):
    """Stopped with estimates nobody has matched yet, the estimator with
    ``min_estimate_subscribers: 1`` stays until a subscriber appears, which gets every estimate
    (latched), then exits 0 (``waits``). Without the quota it is gone first and the subscriber
    gets none (``no_quota``: what lost a 1.5 s run's estimate to a recorder matched late). A
    subscriber matched and gone before the stop counts (``seen_before``: every node stopped at
    once, as ``ros2 launch`` does): it exits at once, saying nothing. With a quota of 2, one gone
    before the stop and one matched after it count together (``one_after_another``)."""
    import signal

    from tracking_common_pkg.conversions import estimate_from_msg, point_msg

    quota = {'no_quota': 0, 'one_after_another': 2}.get(case, 1)
    waits = case in ('waits', 'one_after_another')
    recording = read_heart_bag(SHORT_BAG)
    stamps = recording.stamps_ns - recording.stamps_ns[0]
    feeder = probe_factory(with_clock=False, with_poi_publisher=True, with_estimates=False)
    proc = ros_processes.start_node(
        'heart_motion_pkg', 'frequency_estimator', params={'min_estimate_subscribers': quota}
    )
    feeder.spin_until(
        lambda: feeder.poi_pub.get_subscription_count() >= 1,
        TIMEOUT_S,
        'the /heart/poi subscription',
        ros_processes,
    )
    last = int(np.searchsorted(stamps, 2_100_000_000))  # boundaries 1 s and 2 s complete
    for j in range(last + 1):
        feeder.poi_pub.publish(point_msg(int(stamps[j]), recording.positions[j]))
    deadline = time.monotonic() + TIMEOUT_S
    while 't_b=2.000 s' not in proc.log_tail(50):
        assert time.monotonic() < deadline and proc.poll() is None, proc.log_tail()
        feeder.executor.spin_once(timeout_sec=0.05)
    if case in ('seen_before', 'one_after_another'):
        early = probe_factory(with_clock=False)
        early.spin_until(lambda: len(early.estimates) >= 2, TIMEOUT_S, 'the estimates', ros_processes)
        time.sleep(1.0)  # the estimator takes the matched event while it spins (1 s: a loaded host)
        early.close()
    os.killpg(proc.pid, signal.SIGINT)
    if waits:
        # still waiting for its subscriber (within its 5 s: the late one below has 4.5 s to match)
        assert ros_processes.wait(proc, 0.5) is None, proc.log_tail()
    else:
        assert ros_processes.wait(proc, 10.0) == 0, proc.log_tail()  # gone at once
    late = probe_factory(with_clock=False)
    late.spin_until(lambda: len(late.estimates) >= 2 or proc.poll() is not None, TIMEOUT_S, 'the estimates')
    for _ in range(10):
        late.executor.spin_once(timeout_sec=0.05)
    assert ros_processes.wait(proc, 10.0) == 0, proc.log_tail()
    assert 'at shutdown, not acknowledged' not in proc.log_tail()
    got = [estimate_from_msg(m).stamp_ns for m in late.estimates]
    assert got == ([1_000_000_000, 2_000_000_000] if waits else []), got


@pytest.mark.parametrize('case', ['missing', 'corrupt', 'both_sources', 'bad_scenario'])
def test_heart_source_bad_input_exits_2_naming_it(ros_processes, tmp_path, case):
    import shutil

    if case == 'missing':
        params = {'bag_path': str(tmp_path / 'no_such_bag')}
        expect = ("parameter 'bag_path'", 'no_such_bag')
    elif case == 'corrupt':
        bag = tmp_path / 'corrupt_bag'
        shutil.copytree(SHORT_BAG, bag)
        mcap = next(bag.glob('*.mcap'))
        data = mcap.read_bytes()
        mcap.write_bytes(data[: len(data) // 2])
        params = {'bag_path': str(bag)}
        expect = ("parameter 'bag_path'", 'corrupt_bag')
    elif case == 'both_sources':
        params = {'bag_path': str(SHORT_BAG), 'scenario_path': str(CONFIG / 'scenarios' / 'short_heart.yaml')}
        expect = ('bag_path', 'scenario_path', 'exactly one')
    else:
        scenario = tmp_path / 'bad.yaml'
        scenario.write_text(
            (CONFIG / 'scenarios' / 'short_heart.yaml')
            .read_text()
            .replace('sample_rate_hz: 257.0', 'sample_rate_hz: -5.0')
        )
        params = {'scenario_path': str(scenario)}
        expect = ("parameter 'scenario_path'", 'bad.yaml', 'sample_rate_hz')
    proc = ros_processes.start_node('heart_motion_pkg', 'heart_source', params=params)
    assert_config_error(proc, 'heart_source', *expect, timeout=TIMEOUT_S)


def test_wall_clock_synthesis_at_recorded_pace(ros_processes, probe_factory, tmp_path):
    """scenario_path source, wall-clock mode: stamps = t0 + data time, published at that pace;
    the estimator's boundaries count from the first sample."""
    from tracking_common_pkg.conversions import point_from_msg, time_to_ns

    scenario = tmp_path / 'two_seconds.yaml'
    scenario.write_text(
        (CONFIG / 'scenarios' / 'short_heart.yaml').read_text().replace('duration_s: 8.0', 'duration_s: 2.0')
    )
    probe = probe_factory(with_clock=False)
    ros_processes.start_node('heart_motion_pkg', 'frequency_estimator', params={'lockstep': False})
    ros_processes.start_node(
        'heart_motion_pkg',
        'heart_source',
        params={'scenario_path': str(scenario), 'lockstep': False, 'min_poi_subscribers': 2},
    )
    probe.spin_until(lambda: len(probe.poi) >= 1, TIMEOUT_S, 'the first sample', ros_processes)
    first_arrival = time.time_ns()
    probe.spin_until(lambda: len(probe.end) == 1, TIMEOUT_S, '/heart/end_of_data', ros_processes)
    publishing_ns = time.time_ns() - first_arrival
    probe.spin_until(lambda: len(probe.poi) == 2 * 257 + 1, TIMEOUT_S, 'all 515 samples', ros_processes)
    stamps = np.array([point_from_msg(m)[0] for m in probe.poi], dtype=np.int64)
    expected = np.round(np.arange(515) * 1e9 / 257.0).astype(np.int64)
    np.testing.assert_array_equal(stamps - stamps[0], expected)
    assert abs(stamps[0] - first_arrival) < 1_000_000_000  # stamped with the wall clock
    assert 1.5e9 < publishing_ns < 3.0e9  # the 2 s recording took about 2 s to publish
    assert time_to_ns(probe.end[0].stamp) == stamps[-1] and probe.end[0].frame_id == 'two_seconds'
    probe.spin_until(lambda: len(probe.estimates) == 2, TIMEOUT_S, '2 estimates', ros_processes)
    assert [time_to_ns(m.header.stamp) - stamps[0] for m in probe.estimates] == [1_000_000_000, 2_000_000_000]


def test_nothing_is_published_before_enough_subscribers_then_pending_ticks_are_served(
    ros_processes, probe_factory, tmp_path
):
    """min_poi_subscribers = 2 with only the probe listening: ticks are queued, nothing is sent;
    once the estimator subscribes, the queued ticks are processed in order."""
    recording = read_heart_bag(SHORT_BAG)
    probe = probe_factory()
    ros_processes.start_node(
        'heart_motion_pkg',
        'heart_source',
        params={
            'bag_path': str(SHORT_BAG),
            'min_poi_subscribers': 2,
            'stats_file': str(tmp_path / 'hs.json'),
        },
    )
    probe.spin_until(
        lambda: probe.clock_pub.get_subscription_count() >= 1,
        TIMEOUT_S,
        'the /clock subscription',
        ros_processes,
    )
    for t_k in (0, 500_000_000, 1_000_000_000):
        probe.publish_clock(t_k)
    for _ in range(30):  # 1.5 s: the ticks arrive, the gate stays shut
        probe.executor.spin_once(timeout_sec=0.05)
    assert probe.poi == []
    ros_processes.start_node('heart_motion_pkg', 'frequency_estimator')
    expected = (
        int(np.searchsorted(recording.stamps_ns - recording.stamps_ns[0], 1_000_000_000, side='right')) + 1
    )
    probe.spin_until(lambda: len(probe.poi) >= expected, TIMEOUT_S, f'{expected} samples', ros_processes)
    for _ in range(6):
        probe.executor.spin_once(timeout_sec=0.05)
    assert len(probe.poi) == expected  # samples <= 1 s plus the watermark
    assert ros_processes.stop_all()['heart_source'] == 0
    stats = json.loads((tmp_path / 'hs.json').read_text())
    assert stats['counters']['ticks_before_gate'] == 3 and stats['published']['/heart/poi'] == expected


@pytest.mark.parametrize(
    ('params', 'expect'),
    [
        ({'mode': 'fast'}, 'mode'),
        ({'w_r_band': [4.0, 1.0]}, 'w_r_band'),
        ({'w_c_band': [5.0]}, 'w_c_band'),
        ({'varpro.n_c': 2, 'varpro.n_h': 3}, 'n_h'),
    ],
)
def test_frequency_estimator_bad_parameters_exit_2_naming_them(ros_processes, params, expect):
    proc = ros_processes.start_node('heart_motion_pkg', 'frequency_estimator', params=params)
    assert_config_error(proc, 'frequency_estimator', expect, timeout=TIMEOUT_S)


def test_alone_in_wall_clock_mode_it_replays_the_bundled_bag(
    ros_processes, probe_factory, tmp_path, monkeypatch
):
    """`ros2 run heart_motion_pkg heart_source --ros-args -p lockstep:=false` from any directory:
    the bundled benchmark bag (share/heart_motion_pkg/bags), and the log says what it waits for."""
    from tracking_common_pkg.conversions import point_from_msg

    monkeypatch.chdir(tmp_path)  # the process inherits this working directory: not the checkout
    probe = probe_factory(with_clock=False)
    proc = ros_processes.start_node('heart_motion_pkg', 'heart_source', params={'lockstep': False})
    probe.spin_until(lambda: len(probe.poi) >= 50, TIMEOUT_S, '50 samples', ros_processes)
    expected = read_heart_bag(BENCHMARK_BAG)
    got = np.array([point_from_msg(m)[1] for m in probe.poi[:50]])
    np.testing.assert_allclose(got, expected.positions[:50], atol=1e-12)
    log = proc.log_tail(50)
    assert 'benchmark_heart' in log and 'wall clock at the recorded pace' in log
    assert 'waiting for 1 /heart/poi subscriber(s) (min_poi_subscribers)' in log


def test_in_lockstep_it_says_it_waits_for_clock_and_how_to_use_the_wall_clock(ros_processes, tmp_path):
    proc = ros_processes.start_node('heart_motion_pkg', 'heart_source', params={'bag_path': str(SHORT_BAG)})
    deadline = time.monotonic() + TIMEOUT_S
    while 'lockstep:=false' not in proc.log_tail(50) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert 'publishes on each /clock tick (robot_sim); run alone, pass -p lockstep:=false' in proc.log_tail(
        50
    )
