"""System tests of every controller over short lockstep runs, and of `cardiac compare` / `report`.

One ``cardiac compare --preset short --duration 5.1 --check`` (the CLI, end to end: three
controllers on bags/short_heart) and one more ``GraphRunner`` run of the regulator and of the MPC
(``TWICE``); 5.1 s applies
the estimates of the boundaries t_b = 3, 4, 5 s (the first two are ``initial``: the estimator is
given 2.5 s as its minimum window, ``ESTIMATOR_HINT``), so every controller has re-tuned itself
three times. Over those runs:

* determinism: the two runs of the regulator and of the MPC record identical payloads, topic by
  topic (the PD's run equals its offline loop, below);
* graph == offline: /joint_states and the commands equal ``run_lockstep`` (the same cores without
  ROS) to 1e-9, and /tracking/error equals FK(theta_k) - reference_k, theta_k from the bag's
  /joint_states at t_k and reference_k the offline controller's POI estimate, to 1e-9 m;
* the recorder loses nothing: per topic, the messages read back from each bag equal what the
  publishers counted (their stats files); the reference MCAP decoder (``mcap`` +
  ``mcap-ros2-support``) reads every message of one bag, as rosbags does;
* compare: the table, ``summary.json`` and the report hold the figures computed here from the
  bags; ``--check`` exits 5 naming exactly the controllers whose RMS after the transient exceeds
  its bar (on these 5.1 s runs, measured on 2026-12-23: regulator 0.196 mm > 0.15, MPC 0.168 mm
  <= 0.20, PD 0.355 mm <= 0.45); ``cardiac report`` rebuilds the report from the bags alone;
* effort of the computed-torque PD on this run (the benchmark bars are in test_system_graph.py).
"""

from collections import Counter
from dataclasses import fields, is_dataclass, replace
import json
import math
import os
from pathlib import Path
import re
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from heart_tracking_bringup.bag_tools import mcap_files, read_summary
from heart_tracking_bringup.compare import ACCURACY_BARS_MM, EXIT_MISSED_BAR
from heart_tracking_bringup.experiment import CONTROLLERS, load_preset
from heart_tracking_bringup.run_bag import bag_payloads
from heart_tracking_bringup.runner import GraphRunner
from heart_tracking_bringup.scoring import score_run
from tracking_common_pkg.ros_env import lease_domain_id
from tracking_common_pkg.stats import read_stats

pytestmark = pytest.mark.ros

WORKSPACE = Path(__file__).resolve().parents[1]
SHORT = WORKSPACE / 'bags' / 'short_heart'
CARDIAC = [sys.executable, '-m', 'heart_tracking_bringup.cardiac']
DURATION_S = 5.1
RATE = 1000.0
STEPS = round(DURATION_S * RATE)
TRANSIENT_S = 2.0
STEP_TOPICS = ('/clock', '/joint_states', '/robot/tip', '/effort_controller/commands', '/tracking/error')


def cli_env() -> dict[str, str]:
    """The test's environment without its ROS_DOMAIN_ID, so the runner leases one of its own."""
    env = dict(os.environ)
    env.pop('ROS_DOMAIN_ID', None)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    return env


def publisher_counts(run_dir: Path) -> dict[str, int]:
    """Messages per topic the publishers counted (every stats file but the recorder's)."""
    total: Counter = Counter()
    for path in sorted((run_dir / 'stats').glob('*.json')):
        if path.name != 'bag_recorder.json':
            total.update(read_stats(path)['published'])
    return {topic: n for topic, n in total.items() if n}


def bag_counts(bag: Path) -> dict[str, int]:
    """Messages per topic read back from the bag (every message, not the metadata's summary)."""
    counts: Counter = Counter()
    with Reader(bag) as reader:
        for conn, _, _ in reader.messages():
            counts[conn.topic] += 1
    return dict(counts)


@pytest.fixture(scope='module')
def compare_run(tmp_path_factory):
    out = tmp_path_factory.mktemp('compare') / 'out'
    proc = subprocess.run(
        [
            *CARDIAC,
            'compare',
            '--preset',
            'short',
            '--duration',
            str(DURATION_S),
            '--check',
            *[arg for text in ESTIMATOR_HINT for arg in ('--set', text)],
            '--out',
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
        env=cli_env(),
    )
    return SimpleNamespace(out=out, returncode=proc.returncode, stdout=proc.stdout, stderr=proc.stderr)


@pytest.fixture(scope='module')
def scores(compare_run):
    """Each compare bag scored here, from the bag alone."""
    assert compare_run.returncode in (0, EXIT_MISSED_BAR), compare_run.stderr[-3000:]
    return {c: score_run(compare_run.out / c / 'bag', TRANSIENT_S, label=c) for c in CONTROLLERS}


#: The controllers run twice for determinism: the two with a heart model (the PD's graph run equals
#: its offline loop to 1e-9 m below, and the loop is a pure function; its second run cost ~10 s).
TWICE = ('output_regulator', 'mpc_controller')


@pytest.fixture(scope='module')
def second_runs(tmp_path_factory):
    out = tmp_path_factory.mktemp('second')
    exp = replace(load_preset('short'), duration=DURATION_S).with_overrides(list(ESTIMATOR_HINT))
    results = {}
    for controller in TWICE:
        lease = lease_domain_id()
        try:
            results[controller] = GraphRunner(
                replace(exp, controller=controller), out / controller, domain_id=lease.domain_id
            ).run()
        finally:
            lease.release()
    return results


#: The estimator starts from given frequencies (the benchmark's 2.146 / 12.591 rad/s) so that a
#: 5.1 s run applies several estimates: from data alone w_r is claimed only after two breaths (6 s).
#: Its first fit waits for 2.5 s of data (the default until 2026-12-23; now 2 s): the regulator is
#: then still converging in these 5.1 s (0.196 mm > its 0.15 bar; with the 2 s default 0.145 meets
#: it), so that ``--check`` is exercised on a miss and on a pass.
ESTIMATOR_HINT = (
    'frequency_estimator.varpro.start=given',
    'frequency_estimator.varpro.w_r_init=2.146',
    'frequency_estimator.varpro.w_c_init=12.591',
    'frequency_estimator.varpro.min_window_s=2.5',
)


def _estimator_params():
    from heart_motion_pkg.core.frequency_estimator_params import FrequencyEstimatorParams

    return FrequencyEstimatorParams(start='given', w_r_init=2.146, w_c_init=12.591, min_window_s=2.5)


def _offline(controller: str):
    """``run_lockstep`` with the cores and parameters the graph runs (config/*.yaml = the defaults)."""
    from heart_motion_pkg.core.frequency_estimator import FrequencyEstimator
    from heart_motion_pkg.heart_bag import read_heart_bag
    from robot_sim_pkg.core.phantom_model import PhantomParams
    from robot_sim_pkg.core.phantom_plant import PhantomPlant, PlantParams
    from tracking_controller_pkg.core.lockstep_loop import LoopConfig, run_lockstep

    phantom = PhantomParams()
    if controller == 'output_regulator':
        from regulator_pkg.core.output_regulator import OutputRegulator
        from regulator_pkg.core.regulator_params import RegulatorParams

        core = OutputRegulator(RegulatorParams(control_rate=RATE), phantom)
    elif controller == 'mpc_controller':
        from mpc_pkg.core.mpc_params import preset_params
        from mpc_pkg.core.receding_horizon_mpc import RecedingHorizonMpc

        core = RecedingHorizonMpc(phantom, preset_params('tuned', RATE))
    else:
        from tracking_controller_pkg.core.computed_torque_pd import ComputedTorquePd, ComputedTorquePdParams

        core = ComputedTorquePd(ComputedTorquePdParams(control_rate=RATE), phantom)
    rec = read_heart_bag(SHORT)
    return run_lockstep(
        rec.stamps_ns - rec.stamps_ns[0],
        rec.positions,
        core,
        PhantomPlant(phantom, PlantParams(control_rate=RATE, substeps=2)),
        FrequencyEstimator(_estimator_params()),
        LoopConfig(control_rate=RATE, duration_s=DURATION_S),
        phantom,
    )


@pytest.mark.parametrize('controller', TWICE)
def test_two_runs_record_identical_payloads(compare_run, second_runs, controller):
    """Determinism: compare's run and a second run of the same controller, payload by payload
    (decoded and re-serialised by rosbags where the bytes differ: rclpy leaves CDR padding
    uninitialised)."""
    second = second_runs[controller]
    assert second.exit_code == 0, second.message
    first_bag = compare_run.out / controller / 'bag'
    a, b = bag_payloads(first_bag), bag_payloads(second.bag)
    assert sorted(a) == sorted(b)
    typestore = get_typestore(Stores.ROS2_JAZZY)
    with Reader(first_bag) as reader:
        msgtypes = {c.topic: c.msgtype for c in reader.connections}
    for topic in a:
        assert len(a[topic]) == len(b[topic]), topic
        for i, (x, y) in enumerate(zip(a[topic], b[topic], strict=True)):
            if x != y:
                mx = typestore.serialize_cdr(typestore.deserialize_cdr(x, msgtypes[topic]), msgtypes[topic])
                my = typestore.serialize_cdr(typestore.deserialize_cdr(y, msgtypes[topic]), msgtypes[topic])
                assert bytes(mx) == bytes(my), f'{controller}: {topic} message {i} differs between two runs'


@pytest.mark.parametrize('controller', CONTROLLERS)
def test_graph_equals_offline_loop_and_tracking_error_is_fk_minus_reference(scores, controller):
    """The graph equals ``run_lockstep`` to 1e-9 over three applied estimates, and /tracking/error
    is p(theta_k) - reference_k (not merely small: a sign flip or a lag of one step fails)."""
    from robot_sim_pkg.core.kinematics import forward_kinematics_rows

    record = scores[controller].record
    offline = _offline(controller)
    assert record.joint_t.size == offline.stamps_ns.size == STEPS
    np.testing.assert_array_equal(np.round(record.joint_t * 1e9).astype(np.int64), offline.stamps_ns)
    assert (
        np.max(np.abs(forward_kinematics_rows(record.theta) - forward_kinematics_rows(offline.theta))) <= 1e-9
    )
    np.testing.assert_allclose(record.theta, offline.theta, rtol=0, atol=1e-9)
    np.testing.assert_allclose(record.tau, offline.tau, rtol=0, atol=1e-9)

    # Several estimates applied: usable (finite) ones whose boundary + latency is a step of the run.
    latency = 0.01
    last_step_s = (STEPS - 1) / RATE
    applied = [
        t
        for t, w in zip(record.estimate_t, record.estimate_w)
        if np.all(np.isfinite(w)) and t + latency <= last_step_s
    ]
    assert len(applied) >= 3, (record.estimate_t, record.estimate_w)
    offline_applied = [
        e
        for e in offline.estimates
        if math.isfinite(e.w_r) and math.isfinite(e.w_c) and e.stamp_ns * 1e-9 + latency <= last_step_s
    ]
    assert len(offline_applied) == len(applied)

    # /tracking/error = FK(theta_k) - reference_k at every step the controller had a reference.
    k = np.round(record.error_t * RATE).astype(np.int64)
    has_reference = np.all(np.isfinite(offline.reference), axis=1)
    np.testing.assert_array_equal(k, np.flatnonzero(has_reference))
    expected = forward_kinematics_rows(record.theta[k]) - offline.reference[k]
    assert np.max(np.abs(record.error - expected)) <= 1e-9
    assert np.max(np.abs(record.error)) > 1e-4, 'a scripted heart moving mm gives a visible error'


@pytest.mark.parametrize('controller', CONTROLLERS)
def test_bags_hold_every_published_message(compare_run, second_runs, controller):
    """Read back from each bag: per topic exactly what the publishers counted, K per step topic."""
    second = [second_runs[controller].out_dir] if controller in second_runs else []
    for run_dir in (compare_run.out / controller, *second):
        published = publisher_counts(run_dir)
        assert bag_counts(run_dir / 'bag') == published, run_dir
        for topic in STEP_TOPICS:
            assert published[topic] == STEPS, (run_dir, topic)
        assert published['/heart/poi'] == published['/heart/poi_truth'] > 1000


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


def test_reference_decoder_reads_every_recorded_message(compare_run, scores):
    """Every message of the regulator's bag decodes with mcap + mcap-ros2-support (DecoderFactory);
    per topic, as many as the recorder received, the publishers published and the MCAP summary
    says; log times and, for the first, middle and last message of each topic, every field equal
    rosbags' reading."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    run_dir = compare_run.out / 'output_regulator'
    bag = run_dir / 'bag'
    recorded = read_stats(run_dir / 'stats' / 'bag_recorder.json')['received']
    decoded: dict[str, list] = {}
    for file in mcap_files(bag):
        with file.open('rb') as stream:
            reader = make_reader(stream, decoder_factories=[DecoderFactory()])
            for _, channel, message, msg in reader.iter_decoded_messages():
                decoded.setdefault(channel.topic, []).append((message.log_time, msg))
    counts = {topic: len(msgs) for topic, msgs in decoded.items()}
    assert counts == {t: n for t, n in recorded.items() if n}
    assert counts == publisher_counts(run_dir)
    summary = {c.topic: c.message_count for c in read_summary(bag).channels}
    assert counts == {t: n for t, n in summary.items() if n}

    typestore = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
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


def _figures(score) -> list[float]:
    """A table row's figures, in the table's column order (RTF aside)."""
    return [
        score.tracking.rms_mm,
        score.tracking.peak_mm,
        score.tracking.rms_after_mm,
        score.tracking.peak_after_mm,
        score.effort.dynamic_rms,
        *score.effort.peak_per_joint,
        score.estimator.rms_w_r,
        score.estimator.rms_w_c,
    ]


#: Decimals of each figure in the table (format_table).
DECIMALS = [3, 3, 3, 3, 4, 3, 3, 3, 4, 4]


def _table_rows(text: str) -> dict[str, list[float]]:
    """controller -> figures parsed from a plain or markdown table."""
    rows = {}
    for line in text.splitlines():
        cells = [c for c in re.split(r'\s*\|\s*|\s+', line.strip()) if c]
        if cells and cells[0] in CONTROLLERS:
            label, *rest = cells
            peaks = rest[5].split('/')
            rows[label] = [math.nan if v == '-' else float(v) for v in (*rest[:5], *peaks, *rest[6:8])]
    return rows


def _assert_table_matches(rows: dict[str, list[float]], scores, controllers=CONTROLLERS) -> None:
    assert sorted(rows) == sorted(controllers)
    for controller, values in rows.items():
        expected = _figures(scores[controller])
        for value, want, decimals in zip(values, expected, DECIMALS, strict=True):
            if math.isnan(want):  # printed as '-' (e.g. no w_r estimate scored in a short run)
                assert math.isnan(value), (controller, values, expected)
                continue
            assert abs(value - want) <= 0.5 * 10.0**-decimals + 1e-12, (controller, values, expected)


def test_compare_table_and_summary_hold_the_figures_of_the_bags(compare_run, scores):
    out = compare_run.out
    table = (out / 'table.txt').read_text()
    assert table.strip() in compare_run.stdout
    _assert_table_matches(_table_rows(table), scores)
    summary = {s['label']: s for s in json.loads((out / 'summary.json').read_text())}
    for controller, score in scores.items():
        s = summary[controller]
        assert s['rms_after_mm'] == score.tracking.rms_after_mm
        assert s['dynamic_torque_rms_nm'] == score.effort.dynamic_rms
        assert s['peak_torque_nm'] == [float(v) for v in score.effort.peak_per_joint]
        assert s['estimates'] == score.estimator.count


def test_compare_progress_lines_report_each_runs_real_time_rate(compare_run):
    """No progress line claims more than 5x the rate of the whole run (its summary line): the first
    line came as the first step was recorded and read 2.7e8x real time. (No lower bar: a start
    that really is slow reads so, e.g. 0.00x over an MPC run's first 2 s in a loaded CI run.)"""
    text = compare_run.stdout + compare_run.stderr  # progress on stderr
    progress = re.findall(r'^ +(\w+): +[\d.]+ / [\d.]+ s simulated, +([\d.]+)x real time$', text, re.M)
    final = dict(re.findall(r'^(\w+): [\d.]+ s simulated in [\d.]+ s \(([\d.]+)x real time\)', text, re.M))
    assert set(final) == set(CONTROLLERS), text[-3000:]
    assert {c for c, _ in progress} == set(CONTROLLERS), text[-3000:]
    for controller, rate in progress:
        whole = float(final[controller])
        assert float(rate) <= 5.0 * whole, (controller, rate, whole)


def test_compare_check_exits_5_naming_exactly_the_controllers_over_their_bars(compare_run, scores):
    missed = {c for c, s in scores.items() if not s.tracking.rms_after_mm <= ACCURACY_BARS_MM[c]}
    named = set(re.findall(r'cardiac compare: (\w+) missed its bar', compare_run.stderr))
    assert named == missed
    # Both branches are exercised here: 5.1 s runs (estimates from 3.01 s) miss the regulator's
    # benchmark bar and meet the MPC's and the PD's (module docstring).
    assert missed and missed != set(CONTROLLERS), {c: s.tracking.rms_after_mm for c, s in scores.items()}
    assert compare_run.returncode == EXIT_MISSED_BAR


#: The report's figures per controller (report.FIGURE_NUMBERS; the PD is the first extra, 7).
ERROR_FIGURES = {
    'output_regulator': 'fig3_error_output_regulator.png',
    'mpc_controller': 'fig5_error_mpc_controller.png',
    'computed_torque_pd': 'fig7_error_computed_torque_pd.png',
}


def _assert_report(report_dir: Path, scores, controllers=CONTROLLERS) -> None:
    text = (report_dir / 'report.md').read_text()
    images = re.findall(r'!\[Fig\. \d+\]\(([^)]+)\)', text)
    expected = {'fig1_heart.png', 'fig2_spectrum.png', 'fig6_error_vs_effort.png'}
    expected |= {ERROR_FIGURES[c] for c in controllers} | {'fig4_torque_output_regulator.png'}
    assert set(images) == expected
    for name in images:
        assert (report_dir / name).stat().st_size > 10_000, name
    _assert_table_matches(_table_rows(text), scores, controllers)


def test_compare_writes_the_report_and_cardiac_report_rebuilds_it_from_the_bags(
    compare_run, scores, tmp_path
):
    """compare's report holds every run's figures; ``cardiac report RUN_DIR`` rebuilds a report
    from a recorded run alone (one run, to keep the test lean)."""
    _assert_report(compare_run.out, scores)
    proc = subprocess.run(
        [*CARDIAC, 'report', str(compare_run.out / 'output_regulator'), '--out', str(tmp_path / 'report')],
        capture_output=True,
        text=True,
        timeout=300,
        env=cli_env(),
    )
    assert proc.returncode == 0, proc.stderr
    assert f'report: {tmp_path / "report" / "report.md"}' in proc.stdout
    _assert_report(tmp_path / 'report', scores, ('output_regulator',))


def test_computed_torque_pd_effort_on_the_short_bag(scores):
    """Dynamic torque RMS (tau - N(theta), whole run) of the PD: measured 0.0684 N m on this 5.1 s
    run (0.0664 on the benchmark, README 0.066); bar +-20 %, so a 2x regression, or a controller
    that stops acting, fails."""
    effort = scores['computed_torque_pd'].effort
    assert 0.8 * 0.0684 <= effort.dynamic_rms <= 1.2 * 0.0684, effort.dynamic_rms
