"""System tests: the real node graph over DDS (loopback, leased domain) on the bundled heart bags.

* both controllers reach their accuracy bars on bags/benchmark_heart (RMS of |p(theta) - y_truth|
  at the truth samples after 2 s: regulator <= 0.15 mm (issue 3), MPC <= 0.20 mm (src/mpc_pkg/
  README.md measures 0.175 mm at 1 kHz); measured here 0.112 / 0.175 mm);
* the recorder's counts equal every publisher's counts, topic by topic;
* the ROS graph equals the offline core loop to 1e-9 m;
* two lockstep runs record identical message payloads;
* the reference MCAP decoder (``mcap`` + ``mcap-ros2-support``) reads every message of both run
  bags: exactly the per-topic counts the recorder and the publishers wrote in their stats files,
  the same fields as rosbags, and the counts ``cardiac bag info`` takes from the MCAP summary.
"""

from collections import Counter
from dataclasses import fields, is_dataclass
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from heart_tracking_bringup.bag_tools import mcap_files, read_summary
from heart_tracking_bringup.compare import ACCURACY_BARS_MM
from heart_tracking_bringup.experiment import load_preset
from heart_tracking_bringup.run_bag import bag_payloads, read_run_bag
from heart_tracking_bringup.runner import GraphRunner
from heart_tracking_bringup.scoring import score_run
from tracking_common_pkg.ros_env import lease_domain_id
from tracking_common_pkg.stats import read_stats

pytestmark = pytest.mark.ros

WORKSPACE = Path(__file__).resolve().parents[1]
BENCHMARK = WORKSPACE / 'bags' / 'benchmark_heart'
SHORT = WORKSPACE / 'bags' / 'short_heart'


def run_graph(out: Path, controller: str, bag: Path, duration: float = 0.0, overrides=()):
    exp = load_preset('benchmark')
    from dataclasses import replace

    exp = replace(exp, bag=bag, controller=controller, duration=duration).with_overrides(list(overrides))
    lease = lease_domain_id()
    try:
        result = GraphRunner(exp, out, domain_id=lease.domain_id).run()
    finally:
        lease.release()
    return result


def _check_complete(result):
    assert result.exit_code == 0, result.message
    assert result.counts, 'no counts'
    for topic, (published, recorded) in result.counts.items():
        assert published == recorded, f'{topic}: published {published}, recorded {recorded}'
    k = round(result.sim_duration_s * 1000.0)
    for topic in ('/clock', '/joint_states', '/robot/tip', '/effort_controller/commands', '/tracking/error'):
        assert result.counts[topic][0] == k, (topic, result.counts[topic])


@pytest.fixture(scope='module')
def benchmark_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp('benchmark')
    return {c: run_graph(out / c, c, BENCHMARK) for c in ('output_regulator', 'mpc_controller')}


@pytest.mark.slow
@pytest.mark.parametrize('controller', ['output_regulator', 'mpc_controller'])
def test_controller_reaches_its_bar_and_nothing_is_lost(benchmark_runs, controller):
    result = benchmark_runs[controller]
    _check_complete(result)
    assert result.counts['/heart/poi'][0] == 7711
    score = score_run(result.bag, 2.0)
    bar = ACCURACY_BARS_MM[controller]
    assert score.tracking.rms_after_mm <= bar, (
        f'{controller}: {score.tracking.rms_after_mm:.4f} mm > {bar} mm'
    )
    # Every truth sample the joint states cover is scored: steps k = 0 .. K-1 (the state at t_K = 30 s
    # is not published), so the samples with stamp <= 29.999 s: all but the last.
    assert score.tracking.times.size == 7710
    assert np.all(score.effort.peak_per_joint <= np.array([1.72, 1.44, 1.44]) + 1e-12)


def _offline_regulator(duration_s: float):
    from heart_motion_pkg.core.frequency_estimator import FrequencyEstimator
    from heart_motion_pkg.heart_bag import read_heart_bag
    from regulator_pkg.core.output_regulator import OutputRegulator
    from regulator_pkg.core.regulator_params import RegulatorParams
    from robot_sim_pkg.core.phantom_model import PhantomParams
    from robot_sim_pkg.core.phantom_plant import PhantomPlant, PlantParams
    from robot_sim_pkg.core.safety_supervisor import SafetySupervisor, SafetySupervisorParams
    from tracking_controller_pkg.core.lockstep_loop import LoopConfig, run_lockstep

    rec = read_heart_bag(SHORT)
    stamps = rec.stamps_ns - rec.stamps_ns[0]
    phantom = PhantomParams()
    return run_lockstep(
        stamps,
        rec.positions,
        OutputRegulator(RegulatorParams(control_rate=1000.0), phantom),
        PhantomPlant(phantom, PlantParams(control_rate=1000.0, substeps=2)),
        FrequencyEstimator(),
        LoopConfig(control_rate=1000.0, duration_s=duration_s),
        phantom,
        supervisor=SafetySupervisor(SafetySupervisorParams(), phantom, 1000.0),  # robot_sim's
    )


SHORT_DURATION_S = 4.0


@pytest.fixture(scope='module')
def short_runs(tmp_path_factory):
    """Two 4 s regulator runs on the short bag (the first estimates are applied at 3.01 s)."""
    out = tmp_path_factory.mktemp('short')
    return tuple(
        run_graph(out / name, 'output_regulator', SHORT, SHORT_DURATION_S) for name in ('first', 'second')
    )


def test_graph_equals_offline_loop_and_runs_are_identical(short_runs):
    """Two graph runs, compared with each other payload by payload and with the offline core loop
    to 1e-9 m."""
    duration = SHORT_DURATION_S
    first, second = short_runs
    _check_complete(first)
    _check_complete(second)

    # Determinism: identical payloads topic by topic (deserialised and re-serialised by rosbags,
    # because rclpy's CDR leaves alignment padding bytes uninitialised).
    typestore = get_typestore(Stores.ROS2_JAZZY)
    a, b = bag_payloads(first.bag), bag_payloads(second.bag)
    assert sorted(a) == sorted(b)
    from rosbags.rosbag2 import Reader

    with Reader(first.bag) as reader:
        msgtypes = {c.topic: c.msgtype for c in reader.connections}
    for topic in a:
        assert len(a[topic]) == len(b[topic]), topic
        for i, (x, y) in enumerate(zip(a[topic], b[topic], strict=True)):
            if x != y:
                mx = typestore.serialize_cdr(typestore.deserialize_cdr(x, msgtypes[topic]), msgtypes[topic])
                my = typestore.serialize_cdr(typestore.deserialize_cdr(y, msgtypes[topic]), msgtypes[topic])
                assert bytes(mx) == bytes(my), f'{topic} message {i} differs between two lockstep runs'

    # Graph == offline core loop.
    record = read_run_bag(first.bag)
    offline = _offline_regulator(duration)
    assert record.joint_t.size == offline.stamps_ns.size == 4000
    np.testing.assert_array_equal(np.round(record.joint_t * 1e9).astype(np.int64), offline.stamps_ns)
    from robot_sim_pkg.core.kinematics import forward_kinematics_rows

    tip_graph = forward_kinematics_rows(record.theta)
    tip_offline = forward_kinematics_rows(offline.theta)
    assert np.max(np.abs(tip_graph - tip_offline)) <= 1e-9
    np.testing.assert_allclose(record.tau, offline.tau, rtol=0, atol=1e-9)
    assert len(record.estimate_t) == len(offline.estimates)


def _plain(value):
    """A decoded message as nested dicts and lists (rosbags dataclasses, mcap_ros2 namespaces).

    rosbags also stores the type name and the constants (upper case, as ROS 2 requires) as
    dataclass fields; those are not message fields."""
    if is_dataclass(value):
        names = [f.name for f in fields(value) if not (f.name.startswith('__') or f.name.isupper())]
    elif isinstance(value, SimpleNamespace):
        names = list(value.__slots__)
    else:
        names = None
    if names is not None:
        return {name: _plain(getattr(value, name)) for name in names}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def test_reference_decoder_reads_every_recorded_message(short_runs):
    """Every message of both run bags decodes with mcap + mcap-ros2-support (DecoderFactory); per
    topic, as many as the recorder received and the publishers published (their stats files) and
    as the MCAP summary says; log times and, for the first, middle and last message of each topic,
    every field equal rosbags' reading."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.rosbag2 import Reader

    typestore = get_typestore(Stores.ROS2_JAZZY)
    for result in short_runs:
        _check_complete(result)
        stats_dir = result.bag.parent / 'stats'
        recorded = read_stats(stats_dir / 'bag_recorder.json')['received']
        published = Counter()
        for path in sorted(stats_dir.glob('*.json')):
            if path.name != 'bag_recorder.json':
                published.update(read_stats(path)['published'])
        decoded: dict[str, list] = {}
        for file in mcap_files(result.bag):
            with file.open('rb') as stream:
                reader = make_reader(stream, decoder_factories=[DecoderFactory()])
                for _, channel, message, msg in reader.iter_decoded_messages():
                    decoded.setdefault(channel.topic, []).append((message.log_time, msg))
        counts = {topic: len(msgs) for topic, msgs in decoded.items()}
        assert counts == {t: n for t, n in recorded.items() if n}
        assert counts == {t: n for t, n in published.items() if n}
        summary = {c.topic: c.message_count for c in read_summary(result.bag).channels}
        assert counts == {t: n for t, n in summary.items() if n}

        with Reader(result.bag) as reader:
            by_rosbags: dict[str, list] = {}
            for conn, log_time, raw in reader.messages():
                by_rosbags.setdefault(conn.topic, []).append((log_time, raw, conn.msgtype))
        assert sorted(by_rosbags) == sorted(decoded)
        for topic, msgs in decoded.items():
            theirs = by_rosbags[topic]
            assert [t for t, _ in msgs] == [t for t, _, _ in theirs], topic
            for i in sorted({0, len(msgs) // 2, len(msgs) - 1}):
                _, raw, msgtype = theirs[i]
                expected = _plain(typestore.deserialize_cdr(raw, msgtype))
                assert _plain(msgs[i][1]) == expected, f'{topic} message {i}'
        joint_states = [msg for _, msg in decoded['/joint_states']]
        assert len(joint_states[-1].position) == 3 and all(np.isfinite(joint_states[-1].position))
