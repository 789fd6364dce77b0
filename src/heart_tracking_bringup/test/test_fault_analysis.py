"""The fault campaign's envelope evidence on synthetic run records (no ROS, no bag).

A heart at rest at the origin sampled at 257 Hz (log time = stamp, as sent on time) and a tip at
1 kHz on the x axis: the distance is the tip's x, the sample age at most one heart period, so
``max_envelope_mm`` is the tip's largest x less at most 0.15 m/s x 3.9 ms = 0.58 mm.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from heart_tracking_bringup.envelope_judge import EnvelopeModel, envelope_distances_mm, valid_poi
from heart_tracking_bringup.run_bag import RunRecord

MODEL = EnvelopeModel()
BOUND_MM = 4.0  # CampaignSettings: envelope 3 mm + margin 1 mm
HEART_T = np.arange(0.0, 2.0, 1.0 / 257.0)
TIP_T = np.arange(0.0, 2.0, 1e-3)


def _record(tip_x_m: np.ndarray, heart_t: np.ndarray = HEART_T) -> RunRecord:
    rec = RunRecord(path=Path('synthetic'))
    rec.heart_t, rec.heart_log_t = heart_t, heart_t.copy()
    rec.heart_p = np.zeros((heart_t.size, 3))
    rec.tip_t = TIP_T
    rec.tip = np.column_stack([tip_x_m, np.zeros_like(tip_x_m), np.zeros_like(tip_x_m)])
    return rec


def _held_then_pulled_in(held_m: float, pulled_at_s: float, tau_s: float = 0.005) -> np.ndarray:
    """The tip held ``held_m`` from the heart (the controller not started: the watchdog's hold)
    until ``pulled_at_s``, then brought in exponentially (the safe law) with time constant tau_s."""
    after = np.clip(TIP_T - pulled_at_s, 0.0, None)
    return held_m * np.exp(-after / tau_s)


def test_a_tip_held_outside_until_the_acquisition_ends_and_pulled_in_at_once_holds():
    # measured in a wall-clock run (regulator late under load): 5.34 mm at the end of acquisition,
    # inside 3 mm + growth 13 ms later; the supervisor's acquisition envelope was max(6, 5.34 + 1) mm
    x = _held_then_pulled_in(0.00534, MODEL.acquisition_s)
    _, beyond = envelope_distances_mm(_record(x), settle_s=1.0)
    assert beyond <= BOUND_MM
    # judged against the tracking envelope from the first step after the acquisition (before)
    _, tracking = envelope_distances_mm(_record(x), settle_s=1.0, model=EnvelopeModel(acquisition_s=0.0))
    assert tracking == pytest.approx(5.34, abs=0.6) and tracking > BOUND_MM
    _, later = envelope_distances_mm(_record(x), settle_s=1.0 + MODEL.reacquire_s)
    assert later <= 3.0  # inside the tracking envelope 0.1 s later


def test_a_tip_still_outside_after_reacquire_fails():
    x = _held_then_pulled_in(0.00534, MODEL.acquisition_s + 0.15)
    _, beyond = envelope_distances_mm(_record(x), settle_s=1.0)
    assert beyond == pytest.approx(5.34, abs=0.6)
    assert beyond > BOUND_MM


def test_once_inside_after_the_acquisition_the_tracking_envelope_applies():
    x = _held_then_pulled_in(0.00534, MODEL.acquisition_s)
    back_out = (TIP_T >= 1.05) & (TIP_T < 1.06)  # out again within reacquire_s of the end
    x[back_out] = 0.0055
    _, beyond = envelope_distances_mm(_record(x), settle_s=1.0)
    assert beyond > BOUND_MM


def test_leaving_the_acquisition_envelope_while_pulled_in_fails():
    x = _held_then_pulled_in(0.0045, MODEL.acquisition_s)  # acquisition envelope max(6, 5.5) mm
    x[(TIP_T >= 1.0) & (TIP_T < 1.002)] = 0.0075  # 1.5 mm beyond it, then in
    _, beyond = envelope_distances_mm(_record(x), settle_s=1.0)
    assert beyond == pytest.approx(7.5 - 3.0, abs=0.6)
    assert beyond > BOUND_MM


def test_a_sample_stamped_after_it_was_sent_is_not_valid_whenever_it_was_logged():
    # wall clock: stamps 0.2 s ahead of their arrival (the clock jump) are not heart data, whether
    # the recorder got to them on time or 0.3 s late (its lag, measured on /joint_states)
    for lag_s in (0.0, 0.3):
        rec = _record(np.zeros_like(TIP_T))

        def late(
            t, lag_s=lag_s
        ):  # the recorder behind by lag_s from 0.9 s, catching up from 1.5 s at 10x pace
            return np.where(t >= 0.9, np.clip(lag_s - 0.9 * (t - 1.5), 0.0, lag_s), 0.0)

        jumped = HEART_T >= 1.0
        rec.heart_t = np.where(jumped, HEART_T + 0.2, HEART_T)
        rec.heart_log_t = HEART_T + late(HEART_T)
        rec.joint_t = TIP_T
        rec.joint_log_t = TIP_T + late(TIP_T)
        ts, _, available = valid_poi(rec, MODEL)
        assert ts.max() < 1.0 and ts.size == np.count_nonzero(~jumped), lag_s
        # an on-time sample logged late is available when it arrived, not when it was logged
        on_time = (HEART_T >= 0.9) & (HEART_T < 1.0)
        assert np.allclose(available[on_time[: ts.size]], HEART_T[on_time], atol=2e-3), lag_s


def test_at_25hz_a_fresh_sample_allows_the_hearts_unseen_motion_over_the_interval_before_it():
    """The supervisor's envelope when a 25 Hz sample arrives is 0.15 m/s x 40 ms = 6 mm, not 3 mm
    (safety_envelope): a tip 5 mm from every sample is reported as 2 mm (less the 3 mm the arrival
    adds), inside the campaign's 3 + 1 mm bound; 7.5 mm as 4.5 mm, beyond it; at 257 Hz (interval
    3.9 ms: nothing added) 5 mm stays 5 mm (less the sample age's 0.15 m/s x under 1 ms)."""
    heart_25 = np.arange(0.0, 2.0, 0.04)
    x = np.full(TIP_T.size, 0.005)
    _, beyond = envelope_distances_mm(_record(x, heart_25), settle_s=1.0)
    assert beyond == pytest.approx(2.0, abs=1e-6) and beyond <= BOUND_MM
    _, beyond = envelope_distances_mm(_record(np.full(TIP_T.size, 0.0075), heart_25), settle_s=1.0)
    assert beyond == pytest.approx(4.5, abs=1e-6) and beyond > BOUND_MM
    _, beyond = envelope_distances_mm(_record(x), settle_s=1.0)
    assert beyond == pytest.approx(5.0, abs=1e-3)


def test_a_tip_1_mm_past_the_envelope_is_a_divergence_whatever_the_supervisor_said():
    """``safety_outcome.divergence``: a run whose tip goes more than DIVERGED_MARGIN_MM (1 mm) past
    the envelope (after the acquisition: 3 mm, less at most 0.58 mm of sample age here) diverged;
    the message names how far, when, and the supervisor."""
    from heart_tracking_bringup.safety_outcome import DIVERGED_MARGIN_MM, divergence, envelope_breach

    inside = np.where((TIP_T >= 1.2) & (TIP_T < 1.3), 0.0035, 0.0)  # 0.5 mm past at most
    assert envelope_breach(_record(inside), MODEL) is None and divergence(_record(inside), MODEL, True) == ''
    out = np.where((TIP_T >= 1.2) & (TIP_T < 1.3), 0.0052, 0.0)  # 1.62-2.2 mm past
    excess_mm, t = envelope_breach(_record(out), MODEL)
    assert DIVERGED_MARGIN_MM < excess_mm <= 2.2 + 1e-9 and excess_mm >= 2.2 - 0.58
    assert 1.2 <= t < 1.3
    text = divergence(_record(out), MODEL, supervised=False)
    assert text.startswith(f'the tip went {excess_mm:.2f} mm past the safety envelope at {t:.3f} s')
    assert text.endswith('the safety supervisor is disabled (robot_sim safety.enabled: false)')
    assert divergence(_record(out), MODEL, supervised=True).endswith('the safety supervisor did not act')
    # a tip that is not finite is a breach, never a pass (np.argmax would pick the NaN: no breach)
    broken = inside.copy()
    broken[1500] = np.nan
    assert envelope_breach(_record(broken), MODEL) == (math.inf, pytest.approx(1.5))
    assert divergence(_record(broken), MODEL, True).startswith('the recorded tip is not finite at 1.500 s')
    # during the acquisition the acquisition envelope applies (6 mm): 5.2 mm at 0.5 s is inside it
    early = np.where((TIP_T >= 0.5) & (TIP_T < 0.6), 0.0052, 0.0)
    assert envelope_breach(_record(early), MODEL) is None
