"""The sample-age-aware envelope (core.safety_envelope) and what it changes in the supervisor:

* the envelope grows by heart_max_speed x the age of the latest valid sample, up to heart_timeout,
  from at least heart_max_speed x the interval before that sample (6 mm at 25 Hz);
* a sample is valid when finite, not from the future of its arrival, and consistent with the
  heart's speed bound (an outlier is counted, never followed);
* a heart sampled at 25 Hz and followed exactly is not a safety event (it was, with the envelope
  around a 40 ms old sample), nor is a causal tracker that learns of the heart from its samples
  (it was, with the envelope at 3 mm when a sample arrives), while a push is still caught within
  a few steps;
* a dropout: the tip stays within the grown envelope until heart_timeout, then the safe state
  holds it at rest;
* automatic resumption re-engages a controller that keeps pushing out at most max_resumptions
  times, then latches.

Closed loops use the real plant (PhantomPlant, RK4 at 1 kHz) and a benchmark-like heart
(peak speed 0.080 m/s, under the 0.15 m/s bound).
"""

from __future__ import annotations

from dataclasses import replace
import math

import numpy as np
import pytest

from robot_sim_pkg.core.kinematics import forward_kinematics, hessian_product, jacobian
from robot_sim_pkg.core.phantom_model import PhantomParams, gravity_hold_torque, inverse_dynamics
from robot_sim_pkg.core.phantom_plant import PhantomPlant, PlantParams
from robot_sim_pkg.core.safety_envelope import HEART_MAX_SPEED, SampleGate, allowed_distance, unseen_motion
from robot_sim_pkg.core.safety_supervisor import (
    LATCHED,
    SAFE_STATE,
    TRACKING,
    SafetySupervisor,
    SafetySupervisorParams,
)

PHANTOM = PhantomParams()
RATE = 1000.0
DT = 1.0 / RATE
PARAMS = SafetySupervisorParams(acquisition_time=0.0)
STEP_BOUND = PARAMS.max_torque_rate * DT


def heart(t: float) -> np.ndarray:
    """POI [m]: benchmark-like motion around the origin (cardiac 1.2 Hz + harmonics, breathing)."""
    wc, wr = 2 * math.pi * 1.2, 2 * math.pi * 0.25
    s = math.sin(wc * t) + 0.3 * math.sin(2 * wc * t + 0.5) + 0.1 * math.sin(3 * wc * t + 1.0)
    b = math.sin(wr * t)
    return np.array([2.5e-3 * s + 1.0e-3 * b, 5.5e-3 * s + 2.0e-3 * b, 3.5e-3 * s + 1.5e-3 * b])


def _heart_motion(t: float, h: float = 1e-4):
    y0, yp, ym = heart(t), heart(t + h), heart(t - h)
    return y0, (yp - ym) / (2 * h), (yp - 2 * y0 + ym) / (h * h)


def good(k, theta, dtheta):
    """Tracks the true heart (Cartesian computed torque, 60 rad/s): it does not need the samples."""
    y, yd, ydd = _heart_motion(k * DT)
    jac = jacobian(theta, PHANTOM)
    a = ydd + 3600.0 * (y - forward_kinematics(theta, PHANTOM)) + 120.0 * (yd - jac @ dtheta)
    ddtheta = np.linalg.solve(jac, a - hessian_product(theta, dtheta, dtheta, PHANTOM))
    return inverse_dynamics(theta, dtheta, ddtheta, PHANTOM)


def pusher(k0: int, push=(0.0, 1.0, 0.0)):
    """``good`` until step k0, then gravity plus a constant push [N m] for ever."""

    def command(k, theta, dtheta):
        if k >= k0:
            return gravity_hold_torque(theta, PHANTOM) + np.array(push)
        return good(k, theta, dtheta)

    return command


def closed_loop(
    command,
    seconds,
    *,
    sample_rate=257.0,
    params=PARAMS,
    samples_until=math.inf,
    sample=heart,
    gap=(0.0, 0.0),
):
    """Plant + supervisor, the tip starting on the heart; heart samples ``sample(t)`` at
    ``sample_rate`` until ``samples_until`` [s], none stamped within ``gap`` [s]. Returns (states,
    torques, the supervisor's distance to the latest valid POI [m], the envelope in force [m],
    supervisor, tips)."""
    theta0 = np.linalg.solve(jacobian(np.zeros(3), PHANTOM), heart(0.0))
    plant = PhantomPlant(PHANTOM, PlantParams(control_rate=RATE), theta0)
    sup = SafetySupervisor(params, PHANTOM, RATE)
    n = round(seconds * RATE)
    period_ns = round(1e9 / sample_rate)
    next_ns, last_valid_ns, unseen = 0, None, 0.0
    states, torques = [], np.empty((n, 3))
    measured, allowed, tips = np.empty(n), np.empty(n), np.empty((n, 3))
    for k in range(n):
        t_ns = round(k * 1e9 / RATE)
        while next_ns <= t_ns and next_ns * 1e-9 < samples_until:
            if gap[0] <= next_ns * 1e-9 < gap[1]:
                next_ns += period_ns
                continue
            sup.add_poi(next_ns, sample(next_ns * 1e-9))
            interval_s = (next_ns - last_valid_ns) * 1e-9 if last_valid_ns is not None else 0.0
            unseen = unseen_motion(interval_s, params.heart_max_speed, params.heart_timeout, unseen)
            last_valid_ns = next_ns
            next_ns += period_ns
        theta, dtheta = plant.state
        out = sup.filter(t_ns, theta, dtheta, command(k, theta, dtheta))
        plant.step(out.tau)
        states.append(out.state)
        torques[k], measured[k], tips[k] = out.tau, out.distance, forward_kinematics(theta, PHANTOM)
        age = (t_ns - last_valid_ns) * 1e-9
        allowed[k] = allowed_distance(
            params.envelope, age, params.heart_max_speed, params.heart_timeout, unseen_m=unseen
        )
    return states, torques, measured, allowed, sup, tips


def test_the_envelope_grows_with_the_sample_age_up_to_heart_timeout():
    assert allowed_distance(0.003, 0.0, 0.15, 0.2) == 0.003
    assert math.isclose(allowed_distance(0.003, 0.04, 0.15, 0.2), 0.009)  # a 25 Hz sample at its oldest
    assert math.isclose(allowed_distance(0.003, 5.0, 0.15, 0.2), 0.033)  # capped at heart_timeout
    assert allowed_distance(0.003, -1.0, 0.15, 0.2) == 0.003
    assert PARAMS.heart_max_speed == HEART_MAX_SPEED == 0.15


def test_a_sample_arrives_with_at_least_the_hearts_unseen_motion_since_the_one_before():
    # 25 Hz: the heart may have moved 0.15 m/s x 40 ms = 6 mm since the sample before
    assert math.isclose(allowed_distance(0.003, 0.0, 0.15, 0.2, interval_s=0.04), 0.006)
    assert math.isclose(allowed_distance(0.003, 0.04, 0.15, 0.2, interval_s=0.04), 0.012)
    # from 50 Hz up the tracking envelope is the larger: nothing changes
    assert allowed_distance(0.003, 0.0, 0.15, 0.2, interval_s=0.02) == 0.003
    assert allowed_distance(0.003, 0.0, 0.15, 0.2, interval_s=0.0039) == 0.003
    # 20 Hz, the slowest sensor the controllers are built for: 7.5 mm; a longer gap counts as 20 Hz
    assert math.isclose(allowed_distance(0.003, 0.0, 0.15, 0.2, interval_s=0.05), 0.0075)
    assert math.isclose(allowed_distance(0.003, 0.0, 0.15, 0.2, interval_s=0.15), 0.0075)
    # a gap beyond heart_timeout is a dropout (the heart data had stopped), not a sample interval
    assert allowed_distance(0.003, 0.0, 0.15, 0.2, interval_s=0.3) == 0.003
    assert allowed_distance(0.003, 0.0, 0.15, 0.2, interval_s=-1.0) == 0.003


def test_the_gate_rejects_what_the_heart_cannot_have_produced():
    gate = SampleGate(0.15, 0.002, 0.02)
    assert gate.check(0, 0.0, 0.0, 0.0) == ''
    assert gate.check(1_000_000, math.nan, 0.0, 0.0) == 'non_finite'
    # 10 mm in 3.9 ms (2.6 m/s): an outlier; 2.5 mm in 3.9 ms: within noise + speed (2.58 mm)
    assert gate.check(3_891_051, 0.010, 0.0, 0.0) == 'outlier'
    assert gate.check(3_891_051, 0.0025, 0.0, 0.0) == ''
    # after a 60 ms gap, 10 mm away is reachable again (0.15 x 0.0561 + 0.002 = 10.4 mm)
    assert gate.check(60_000_000, 0.0125, 0.0, 0.0) == ''
    # wall clock: stamped 30 ms after its arrival (tolerance 20 ms) is not valid; 10 ms is
    assert gate.check(70_000_000, 0.0125, 0.0, 0.0, arrival_ns=40_000_000) == 'future'
    assert gate.check(70_000_000, 0.0125, 0.0, 0.0, arrival_ns=60_000_000) == ''


def test_an_outlier_is_counted_and_not_followed():
    """One sample 10 mm off at 1 s: before the gate this was an envelope event (the safe law then
    pulled the tip to the outlier, 10-16 mm from the heart, in the fault campaign)."""
    off = np.array([0.01, 0.01, 0.01]) / math.sqrt(3.0)
    outlier_ns = round(257 * 1.0) * round(1e9 / 257.0)

    def sample(t):
        return heart(t) + (off if round(t * 1e9) == outlier_ns else 0.0)

    states, _, measured, _, sup, _ = closed_loop(good, 1.5, sample=sample)
    assert set(states) == {TRACKING} and sup.counters['safety_events'] == 0
    assert sup.counters['safety_outlier_poi'] == 1
    assert measured.max() <= 1e-3  # against valid samples only (measured 0.51 mm: noise-free heart)


@pytest.mark.parametrize('heart_max_speed', [HEART_MAX_SPEED, 0.0])
def test_a_heart_sampled_at_25hz_and_followed_exactly_is_no_event(heart_max_speed):
    """The tip on the true heart is up to 3.2 mm from a 40 ms old 25 Hz sample: within the grown
    envelope (measured 3.71 mm, 2.69 mm inside); with heart_max_speed = 0 (the envelope around the
    sample as it was) it is an event."""
    params = replace(PARAMS, heart_max_speed=heart_max_speed)
    states, _, measured, allowed, sup, _ = closed_loop(good, 3.0, sample_rate=25.0, params=params)
    if heart_max_speed:
        assert set(states) == {TRACKING} and sup.counters['safety_events'] == 0
        assert np.all(measured <= allowed)
        assert measured.max() > PARAMS.envelope  # the case the age term is for
    else:
        assert sup.counters['safety_events'] >= 1 and sup.counters['safety_cause_envelope'] >= 1


def sample_follower(rate_hz: float):
    """The simplest causal tracker: computed torque (60 rad/s) to the latest sample it has received
    (a zero-order hold: all a controller knows of the heart is its samples)."""
    period = 1.0 / rate_hz

    def command(k, theta, dtheta):
        y = heart(math.floor(k * DT / period + 1e-9) * period)
        jac = jacobian(theta, PHANTOM)
        a = 3600.0 * (y - forward_kinematics(theta, PHANTOM)) - 120.0 * (jac @ dtheta)
        ddtheta = np.linalg.solve(jac, a - hessian_product(theta, dtheta, dtheta, PHANTOM))
        return inverse_dynamics(theta, dtheta, ddtheta, PHANTOM)

    return command


def test_a_causal_tracker_at_25hz_is_no_event_though_a_fresh_sample_is_beyond_3_mm():
    """It learns of the heart only from the 25 Hz samples, so a fresh one finds it up to 5.05 mm
    away (measured: the heart moved on unseen during the 40 ms before): inside the 6 mm the
    envelope has when a sample arrives (0.95 mm to spare); with the envelope at 3 mm then
    (heart_max_speed x interval not counted, as before) it was 2.05 mm beyond it."""
    states, _, measured, allowed, sup, _ = closed_loop(sample_follower(25.0), 3.0, sample_rate=25.0)
    assert set(states) == {TRACKING} and sup.counters['safety_events'] == 0
    assert np.all(measured <= allowed)
    fresh = measured[::40]  # the steps at which a 25 Hz sample arrives (every 40 ms from t = 0)
    assert fresh[1:].max() > PARAMS.envelope
    old_rule = allowed - np.maximum(0.0, HEART_MAX_SPEED * 0.04 - PARAMS.envelope)
    assert np.any(measured[40:] > old_rule[40:])


def test_a_push_is_still_caught_within_a_few_steps_at_25hz():
    """At 25 Hz the envelope is up to 12 mm around the latest sample (6 mm when it arrives, grown by
    its age): a 1 N m push after 1 s is caught within 12 steps (measured 6; 4 with the envelope at
    3 mm when a sample arrives) and the tip stays inside the envelope in force (measured 4.65 mm
    from the latest sample; the envelope reaches 11.85 mm)."""
    states, torques, measured, allowed, sup, _ = closed_loop(pusher(1000), 2.0, sample_rate=25.0)
    first = states.index(SAFE_STATE)
    assert 1000 <= first <= 1012, first
    assert sup.counters['safety_events'] == 1 and sup.counters['safety_cause_envelope'] == 1
    assert np.all(measured <= allowed + 1e-9), (measured - allowed).max()
    assert np.abs(np.diff(torques[first - 1 :], axis=0)).max() <= STEP_BOUND + 1e-12


def test_the_unseen_motion_of_a_gap_is_forgiven_as_fast_as_it_grew():
    """unseen_motion: heart_max_speed x the interval (at most 50 ms) when a sample arrives; after a
    gap what it brought shrinks by heart_max_speed x each later interval; a dropout longer than
    heart_timeout brings nothing (the data had stopped)."""
    v, timeout, period = 0.15, 0.2, 1.0 / 257.0
    assert math.isclose(unseen_motion(period, v, timeout), v * period)  # no gap: 0.58 mm
    after_gap = unseen_motion(0.077, v, timeout, v * period)
    assert math.isclose(after_gap, 0.0075)  # 7.5 mm: 50 ms of the heart's motion at most
    unseen, carried = after_gap, []
    for _ in range(13):
        unseen = unseen_motion(period, v, timeout, unseen)
        carried.append(unseen)
    np.testing.assert_allclose(carried[:11], 0.0075 - v * period * np.arange(1, 12), rtol=1e-12)
    assert carried[7] < 0.003 < carried[6]  # inside the 3 mm envelope 8 samples (31 ms) later
    assert math.isclose(carried[-1], v * period)  # one interval's own again
    assert unseen_motion(0.3, v, timeout, 0.0075) == 0.0
    assert allowed_distance(0.003, 0.0, v, timeout, unseen_m=0.006) == 0.006


def _latest_sample_follower(gap, rate=257.0, wn=300.0):
    """A causal tracker: Cartesian computed torque (critically damped, ``wn`` rad/s) towards the
    latest heart sample it has, no feedforward: it holds the last sample through ``gap`` [s] and
    catches up once the next one comes (as the controllers did, measured 3.4-4.8 mm behind)."""
    period_ns = round(1e9 / rate)

    def command(k, theta, dtheta):
        t_ns = round(k * 1e9 / RATE)
        stamp = (t_ns // period_ns) * period_ns
        while gap[0] <= stamp * 1e-9 < gap[1]:
            stamp -= period_ns
        y = heart(stamp * 1e-9)
        jac = jacobian(theta, PHANTOM)
        a = wn * wn * (y - forward_kinematics(theta, PHANTOM)) - 2.0 * wn * (jac @ dtheta)
        ddtheta = np.linalg.solve(jac, a - hessian_product(theta, dtheta, dtheta, PHANTOM))
        return inverse_dynamics(theta, dtheta, ddtheta, PHANTOM)

    return command


def test_a_tracker_catching_up_after_a_short_gap_is_no_event_and_a_push_then_is_caught():
    """A 100 ms gap at 257 Hz (shorter than heart_timeout) in which the heart moves 4.7 mm: a tracker
    that held the last sample catches up with the heart once the data returns, inside the envelope
    as the unseen motion it brought shrinks (an envelope event one sample after the gap before
    2026-12-24); a push right after the gap is still caught within a few steps."""
    gap = (1.35, 1.45)
    follower = _latest_sample_follower(gap)
    states, _, measured, allowed, sup, _ = closed_loop(follower, 2.0, gap=gap)
    assert set(states) == {TRACKING} and sup.counters['safety_events'] == 0
    assert np.all(measured <= allowed + 1e-9), (measured - allowed).max()
    after = round(1.45 * RATE)
    assert measured[after : after + 10].max() > PARAMS.envelope  # it was behind: the allowance was needed

    def push(k, theta, dtheta):
        if k >= after + 5:
            return gravity_hold_torque(theta, PHANTOM) + np.array([0.0, 1.0, 0.0])
        return follower(k, theta, dtheta)

    states, _, measured, allowed, sup, _ = closed_loop(push, 2.0, gap=gap)
    first = states.index(SAFE_STATE)
    assert after + 5 <= first <= after + 5 + 12, first
    assert np.all(measured <= allowed + 1e-9) and sup.counters['safety_cause_envelope'] == 1


def test_a_dropout_keeps_the_tip_in_the_grown_envelope_then_holds_it_at_rest():
    """Samples stop at 1 s (257 Hz before): the controller keeps tracking (the tip moves with the
    real heart, away from the last sample, inside the grown envelope); at 1.2 s heart_data_stopped
    and the safe state brings the tip to rest where it was, without a torque step."""
    states, torques, measured, allowed, sup, tips = closed_loop(good, 2.0, samples_until=1.0)
    # the last sample is stamped 256 x 3891051 ns = 0.99611 s: heart_timeout passed at step 1197
    first = states.index(SAFE_STATE)
    assert first == 1197 and states[first:] == [SAFE_STATE] * (2000 - first)
    assert sup.counters['safety_cause_heart_data_stopped'] == 1 and sup.counters['safety_events'] == 1
    assert np.all(measured <= allowed + 1e-9)
    assert measured[:first].max() > PARAMS.envelope  # the heart moved 4 mm from the last sample
    assert np.abs(np.diff(torques[first - 1 :], axis=0)).max() <= STEP_BOUND + 1e-12
    # at rest where the hold began: the last 0.5 s moved 5.9e-15 m, ended 8e-18 m from it (measured)
    rest = tips[1500:]
    assert np.ptp(rest, axis=0).max() <= 1e-9
    assert np.linalg.norm(rest[-1] - tips[first]) <= 1e-9


def test_automatic_resumption_does_not_re_engage_a_pusher_for_ever():
    """A controller that pushes from 0.5 s on passes the one-step check once the safe law holds
    the tip, so automatic resumption gives it control back; after max_resumptions (3) the next
    safe state latches. Every re-engagement is caught inside the envelope; a reset re-arms it."""
    params = replace(PARAMS, resumption='automatic', healthy_time=0.1)
    states, torques, measured, allowed, sup, _ = closed_loop(pusher(500), 2.5, params=params)
    assert sup.counters['safety_events'] == 4 and sup.counters['safety_resumptions'] == 3
    assert states[-1] == LATCHED and states[-300:] == [LATCHED] * 300
    assert np.all(measured[500:] <= allowed[500:] + 1e-9)  # measured: 2.51 mm at most
    first = states.index(SAFE_STATE)  # 503: then a torque step never again (re-engagements blend)
    assert np.abs(np.diff(torques[first - 1 :], axis=0)).max() <= STEP_BOUND + 1e-12
    accepted, _ = sup.reset(2_500_000_000)
    assert accepted and sup._resumptions_left == params.max_resumptions
