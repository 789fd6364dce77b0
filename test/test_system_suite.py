"""System test over DDS: ``cardiac suite --graph`` runs the MPC and the output regulator through the
real ROS graph on the 25 Hz video-rate bag and on the recorded phantom (5 s each, one module-scoped
run).

* the MPC tracks the 25 Hz heart (RMS after 2 s against the truth, read from the recorded bag).
  The estimator starts from the scenario's configured rates (``start: given``, 8.378 / 1.257
  rad/s, published as 'initial' from t = 1 s): from the data alone its first w_c comes at 5 s
  on this bag, and before a period the MPC only holds the latest sample (1.04 mm);
* the graph equals the suite's offline loop (``offline.run_offline``, same parameters) to 1e-9 m,
  for the regulator too, whose reference at 25 Hz is the mean of its internal model's and the
  previous cycle's (``previous_cycle_blend``);
* the suite table, ``cardiac report`` and the scores say what they scored against: the truth for
  the synthetic bag, the measured POI for the recording (it has no /heart/poi_truth).
"""

import csv
from pathlib import Path

import numpy as np
import pytest

from heart_tracking_bringup import cardiac
from heart_tracking_bringup.offline import run_offline
from heart_tracking_bringup.report import write_report
from heart_tracking_bringup.run_bag import read_run_bag
from heart_tracking_bringup.scoring import score_run
from heart_tracking_bringup.suite import load_suite
from robot_sim_pkg.core.kinematics import forward_kinematics_rows

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
BAGS = ('video_rate_25hz', 'phantom_heart_p0_25hz')
DURATION_S = 5.0
ESTIMATOR_HINT = (
    'frequency_estimator.varpro.start=given',
    'frequency_estimator.varpro.w_c_init=8.378',
    'frequency_estimator.varpro.w_r_init=1.257',
)


@pytest.fixture(scope='module')
def graph_suite(tmp_path_factory):
    out = tmp_path_factory.mktemp('suite_graph') / 'out'
    code = cardiac.main(
        ['suite', '--graph', '--bags', ','.join(BAGS), '--controllers', 'mpc_controller,output_regulator']
        + ['--duration', str(DURATION_S), '--out', str(out)]
        + [arg for text in ESTIMATOR_HINT for arg in ('--set', text)]
    )
    with (out / 'results.csv').open() as stream:
        every = list(csv.DictReader(stream))
    rows = {r['scenario']: r for r in every if r['controller'] == 'mpc_controller'}
    regulator_rows = {r['scenario']: r for r in every if r['controller'] == 'output_regulator'}
    return code, out, rows, regulator_rows


def graph_equals_offline(out, case):
    """The graph's bag against the offline loop of the same case: same steps, tip within 1e-9 m;
    the offline run."""
    bag = out / case.scenario / case.controller / 'bag'
    record = read_run_bag(bag)
    assert record.joint_t.size == round(DURATION_S * 1000.0)
    offline = run_offline(load_suite('suite').experiment(case, DURATION_S, ESTIMATOR_HINT)).result
    np.testing.assert_array_equal(np.round(record.joint_t * 1e9).astype(np.int64), offline.stamps_ns)
    gap = np.max(np.abs(forward_kinematics_rows(record.theta) - forward_kinematics_rows(offline.theta)))
    assert gap <= 1e-9, f'{case.scenario} / {case.controller}: graph and offline loop differ by {gap:.3g} m'
    return offline


def test_mpc_tracks_25_hz_through_the_graph_and_equals_the_offline_loop(graph_suite):
    code, out, rows, _ = graph_suite
    # Exit 0: no case needed the supervisor (the envelope grows with the latest sample's age, so
    # the recorded phantom's 40 ms old samples at 25 Hz no longer trip it) and none diverged.
    assert code == 0
    assert all(row['safety_events'] == '0' for row in rows.values()), rows
    assert all(row['diverged'] == 'False' for row in rows.values()), rows
    suite = load_suite('suite').select(list(BAGS), ['mpc_controller'])
    for case in suite.cases:
        row = rows[case.scenario]
        assert row['run'] == 'graph'
        graph_equals_offline(out, case)
        # The table's figure is the bag's own score.
        assert float(row['rms_after_mm']) == pytest.approx(
            score_run(out / case.scenario / 'mpc_controller' / 'bag', 2.0).tracking.rms_after_mm, rel=1e-12
        )
    # Measured 0.397 mm over [2 s, 5 s) (offline, equal to the graph).
    assert float(rows['video_rate_25hz']['rms_after_mm']) <= 0.55


def test_the_regulator_blends_the_previous_cycle_through_the_graph_as_offline(graph_suite):
    """The default regulator at 25 Hz over DDS: engaged on the first w_c fitted from the data (3 s;
    the hint's 'initial' estimates from 1 s do not engage it), its reference the mean of the
    internal model's and the previous cycle's from then on (1981 of 5000 steps, counted in the
    offline loop the graph equals), no supervisor event."""
    _, out, _, regulator_rows = graph_suite
    assert all(row['safety_events'] == '0' for row in regulator_rows.values()), regulator_rows
    assert all(row['diverged'] == 'False' for row in regulator_rows.values()), regulator_rows
    for case in load_suite('suite').select(list(BAGS), ['output_regulator']).cases:
        assert regulator_rows[case.scenario]['run'] == 'graph'
        offline = graph_equals_offline(out, case)
        assert offline.counters['previous_cycle_steps'] >= 1900, offline.counters  # measured 1981
    # Measured 0.568 mm over [2 s, 5 s): the POI follower until 3 s (the MPC uses the hint's period
    # from 1 s: 0.397), the blended reference after.
    assert float(regulator_rows['video_rate_25hz']['rms_after_mm']) <= 0.62


def test_table_and_report_say_what_they_scored_against(graph_suite):
    _, out, rows, _ = graph_suite
    assert rows['video_rate_25hz']['scored_against'] == 'truth'
    assert rows['phantom_heart_p0_25hz']['scored_against'] == 'measured POI'
    truth_report = write_report([out / 'video_rate_25hz' / 'mpc_controller']).read_text()
    assert 'scored against the noise-free heart truth (/heart/poi_truth)' in truth_report
    assert 'measured POI' not in truth_report.split('\n|')[0]
    phantom_dir = out / 'phantom_heart_p0_25hz' / 'mpc_controller'
    phantom_report = write_report([phantom_dir]).read_text()
    intro = phantom_report.split('\n|')[0]
    assert 'scored against the measured POI (/heart/poi)' in intro and 'no noise-free truth' in intro
    assert 'heart truth' not in intro
    assert 'Estimator error: not scored' in intro
    assert score_run(Path(phantom_dir) / 'bag', 2.0).scored_against == 'measured POI'


def test_report_over_a_directory_skips_a_run_that_never_stepped_and_lists_it(graph_suite, tmp_path):
    """`cardiac report DIR` over a directory of runs: a run that failed before it stepped (its bag
    holds only the heart topics) is skipped, said and listed; it made the whole report exit 2.
    Named itself, or alone, such a bag is still the error it is."""
    import shutil

    from heart_tracking_bringup.run_bag import RunBagError

    _, out, _, _ = graph_suite
    runs = tmp_path / 'runs'
    shutil.copytree(out / 'video_rate_25hz' / 'mpc_controller', runs / 'mpc_controller')
    shutil.copytree(ROOT / 'bags' / 'short_heart', runs / 'failed' / 'bag')  # no /joint_states
    report = write_report([runs]).read_text()
    assert '`mpc_controller`' in report and '| mpc_controller |' in report
    skipped = report.split('Skipped (not scorable):')[1].split('![')[0]
    assert f'{runs / "failed" / "bag"}: not a run bag: 0 /joint_states message(s)' in skipped
    assert report.count(str(runs / 'failed')) == 1  # in the skipped list only, not among the runs
    with pytest.raises(RunBagError, match='not a run bag'):
        write_report([runs / 'failed'])
    shutil.rmtree(runs / 'mpc_controller')
    with pytest.raises(RunBagError, match=r'no run bag could be scored: .*not a run bag'):
        write_report([runs])
