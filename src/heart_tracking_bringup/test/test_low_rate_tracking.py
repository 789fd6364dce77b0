"""The output regulator against the MPC at slow sensors (issue 9: "at 25-60 Hz no worse than the
MPC"), through the suite's offline loop (``offline.run_offline``: the graph's parameters, the real
frequency estimator from the data alone, robot_sim's safety supervisor), scored as ``cardiac
suite`` scores: RMS after the 2 s transient against the bag's truth. No rclpy.

Before the first usable estimate (5 s on the 25 Hz bag, 4 s on the 30 Hz one) the regulator
follows the measured POI; at these rates its follower blends to the line through each sample
(``engagement.HoldFollower``) instead of a low-pass that lagged the heart (0.853 mm on the 25 Hz
bag, 1.030 mm and a supervisor event on the 30 Hz one before). Once engaged, below 80 Hz its
reference is the mean of the internal model's and the previous heart cycle's
(``previous_cycle_blend``): the two predictions of the next samples err differently."""

import numpy as np

from heart_tracking_bringup.core.metrics import MetricsParams
from heart_tracking_bringup.offline import run_offline
from heart_tracking_bringup.scoring import score_arrays
from heart_tracking_bringup.suite import load_suite

WITHOUT_PREVIOUS_CYCLE = 'output_regulator.default.previous_cycle_weight=0.0'


def suite_score(bag, controller, *overrides, duration=None):
    """``cardiac suite``'s scores of one case (a recording: against its measured POI)."""
    suite = load_suite('suite').select([bag], [controller])
    experiment = suite.experiment(suite.cases[0], duration, list(overrides))
    run = run_offline(experiment)
    res, stream = run.result, run.stream
    empty = (np.zeros(0), np.zeros((0, 2)))
    truth = (
        (np.zeros(0), np.zeros((0, 3)))
        if stream.truth_positions is None
        else (stream.stamps_ns * 1e-9, stream.truth_positions)
    )
    scores = score_arrays(
        (res.stamps_ns * 1e-9, res.theta, res.dtheta),
        (res.theta, res.tau),
        (stream.stamps_ns * 1e-9, stream.positions),
        truth,
        empty,
        empty,
        MetricsParams(transient_s=experiment.transient_s, robot=run.phantom),
    )
    return scores, res.counters


def test_regulator_no_worse_than_mpc_at_25_hz():
    """video_rate_25hz (20 s): measured 0.472 mm against the MPC's 0.540, at a quarter of its
    dynamic torque (0.022 against 0.081 N m); neither needs the supervisor, and the wide model
    never predicts this heart's samples better (its rate varies from beat to beat). (0.567 against
    0.618 before the estimator's first w_c came at 3 s instead of 5 s, which the MPC gains more
    from; 0.547 against 0.540 then, before the breathing was left to the drift below 50 Hz; 0.521
    before the replayed Kalman start at engagement; 0.503 before the short blend after it; 0.498
    before the previous cycle's share of the reference.)"""
    regulator, reg_counters = suite_score('video_rate_25hz', 'output_regulator')
    mpc, mpc_counters = suite_score('video_rate_25hz', 'mpc_controller')
    assert reg_counters['safety_events'] == mpc_counters['safety_events'] == 0
    assert reg_counters['nyquist_margin_switches'] == 0  # a varying heart rate: the default model
    assert regulator.tracking.rms_after_mm < 0.50
    assert regulator.tracking.rms_after_mm <= mpc.tracking.rms_after_mm
    assert regulator.effort.dynamic_rms <= mpc.effort.dynamic_rms


def test_regulator_no_worse_than_mpc_at_60_hz_on_the_ventilated_pig():
    """pig_ventilated (60 Hz, 20 s): measured 0.302 mm against the MPC's 0.313, at 0.050 against
    0.086 N m; with the internal model's reference alone (``previous_cycle_weight`` 0) 0.323 mm
    at 0.064 N m: the previous cycle's share is what takes it below the MPC."""
    regulator, counters = suite_score('pig_ventilated', 'output_regulator')
    model_alone, alone_counters = suite_score('pig_ventilated', 'output_regulator', WITHOUT_PREVIOUS_CYCLE)
    mpc, mpc_counters = suite_score('pig_ventilated', 'mpc_controller')
    assert counters['safety_events'] == alone_counters['safety_events'] == mpc_counters['safety_events'] == 0
    assert counters['previous_cycle_steps'] > 0 and alone_counters['previous_cycle_steps'] == 0
    assert regulator.tracking.rms_after_mm < 0.32
    assert regulator.tracking.rms_after_mm <= mpc.tracking.rms_after_mm
    assert regulator.effort.dynamic_rms <= mpc.effort.dynamic_rms
    assert model_alone.tracking.rms_after_mm >= 1.05 * regulator.tracking.rms_after_mm  # measured 1.07


def test_regulator_holds_the_30_hz_apnoea_heart():
    """apnoea (30 Hz, breathing stops at 6.67 s, 20 s): measured 0.580 mm and no supervisor event
    (MPC 0.591 mm; 0.655 before the previous cycle's share of the reference); with the follower's
    low-pass instead (hold_extrapolation_gain 0) it lags the heart: 0.639 mm (0.665 and 0.736
    before the replayed Kalman start; until 2026-12-24 that was a supervisor event, whose 3 mm
    envelope at a 30 Hz sample's arrival was below the heart's unseen 33 ms of motion). The wide
    model never takes over here."""
    extrapolating, counters = suite_score(
        'apnoea', 'output_regulator', 'output_regulator.hold_extrapolation_gain=0.5'
    )
    low_pass, low_pass_counters = suite_score(
        'apnoea', 'output_regulator', 'output_regulator.hold_extrapolation_gain=0.0'
    )
    assert counters['safety_events'] == low_pass_counters['safety_events'] == 0
    assert counters['nyquist_margin_switches'] == 0
    mpc, mpc_counters = suite_score('apnoea', 'mpc_controller')
    assert mpc_counters['safety_events'] == 0
    assert extrapolating.tracking.rms_after_mm < 0.62
    assert extrapolating.tracking.rms_after_mm <= mpc.tracking.rms_after_mm
    assert low_pass.tracking.rms_after_mm >= 1.05 * extrapolating.tracking.rms_after_mm  # measured 1.10


def test_the_recorded_phantom_engages_on_the_wide_model_at_25_hz():
    """The recorded phantom at its 25 Hz (30 s, the real estimator): at engagement (3 s) the wide
    model -- its sharp beat's 7th and 8th harmonics, up to 0.97 x Nyquist -- predicted the
    replayed samples better than the default one, so the regulator engages on it (counted once):
    measured 0.520 mm RMS after 2 s against the measured POI (MPC 0.525), 0.559 mm without the
    selection (``margin_selection_ratio`` 0), no supervisor event. (0.582 before, when a steady
    heart rate widened the margin from 10 s on; 0.524 against 0.695 before the previous cycle's
    share of the reference, which makes up for most of what the narrow model misses.)"""
    regulator, counters = suite_score('phantom_heart_p0_25hz', 'output_regulator')
    off, off_counters = suite_score(
        'phantom_heart_p0_25hz', 'output_regulator', 'output_regulator.default.margin_selection_ratio=0.0'
    )
    assert regulator.scored_against == 'measured POI'
    assert counters['nyquist_margin_switches'] == 1 and counters['safety_events'] == 0
    assert off_counters['nyquist_margin_switches'] == 0
    assert regulator.tracking.rms_after_mm < 0.56
    assert regulator.tracking.rms_after_mm < 0.95 * off.tracking.rms_after_mm  # measured 0.93
