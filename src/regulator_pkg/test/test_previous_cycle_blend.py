"""The previous heart cycle's share of the regulator's reference at slow sensors
(``previous_cycle_blend``, issue 9), against analytic periodic motion and in the regulator core's
lockstep loop; no rclpy.

Tolerances: the previous cycle of a periodic heart sampled at 25 Hz (h = 40 ms) is its cubic
Hermite interpolant one period back, exact in continuous time up to O(h^3) (measured 1.7 um for
the heart below, whose harmonics reach 3 x 8 rad/s); its velocity and acceleration by central
differences over 1 ms are the interpolant's, within O(h^2) and O(h) of the heart's (measured
0.15 mm/s of 18 mm/s and 0.020 m/s^2 of 0.22 m/s^2: a Hermite cubic's second derivative is
piecewise linear).
"""

import math

import numpy as np
import pytest

from regulator_pkg.core.output_regulator import OutputRegulator
from regulator_pkg.core.previous_cycle_blend import PreviousCycleBlend
from regulator_pkg.core.regulator_modes import preset_params
from regulator_pkg.core.regulator_params import RegulatorParams
from robot_sim_pkg.core.kinematics import joint_motion
from robot_sim_pkg.core.phantom_model import PhantomParams
from robot_sim_pkg.core.phantom_plant import PhantomPlant, PlantParams
from tracking_common_pkg.core.types import FrequencyEstimate, HeartSamples
from tracking_controller_pkg.core.lockstep_loop import LoopConfig, ScriptedEstimates, run_lockstep

ROBOT = PhantomParams()
W_C = 8.0  # [rad/s]
AMPLITUDES = np.array([[1.0e-3, 0.6e-3, 0.4e-3], [0.4e-3, 0.3e-3, 0.2e-3], [0.15e-3, 0.1e-3, 0.1e-3]])
OFFSET = np.array([0.5e-3, -0.5e-3, 0.2e-3])


def periodic(t):
    """A three-harmonic heart at W_C and its first two time derivatives at times t (n,) [s]."""
    t = np.asarray(t, dtype=float)[:, None]
    y, yd, ydd = np.tile(OFFSET, (t.shape[0], 1)), np.zeros((t.shape[0], 3)), np.zeros((t.shape[0], 3))
    for k, amplitude in enumerate(AMPLITUDES, start=1):
        w = k * W_C
        phase = w * t + 0.7 * k
        y = y + amplitude * np.sin(phase)
        yd = yd + amplitude * w * np.cos(phase)
        ydd = ydd - amplitude * w * w * np.sin(phase)
    return y, yd, ydd


def samples(rate_hz, duration_s):
    stamps = np.round(np.arange(int(duration_s * rate_hz) + 1) * 1e9 / rate_hz).astype(np.int64)
    return stamps, periodic(stamps * 1e-9)[0]


def fitted(t_s, w_c=W_C):
    return FrequencyEstimate(int(t_s * 1e9), 0.0, w_c, 0.0, 'ok', 'absent', 'fitted')


def blend_at_25_hz(weight=0.5, duration_s=2.0):
    stamps, y = samples(25.0, duration_s)
    blend = PreviousCycleBlend(weight, 80.0, 0.035, ROBOT)
    blend.feed(HeartSamples(stamps, y))
    blend.apply_estimate(fitted(1.0))
    return blend, stamps


def test_the_previous_cycle_motion_is_the_heart_one_period_back():
    blend, stamps = blend_at_25_hz()
    t_s = stamps[-1] * 1e-9
    worst = np.zeros(3)
    for dt in np.linspace(0.001, 0.04, 9):  # over the next sensor interval, as the law asks
        y, yd, ydd = (np.array(v) for v in blend.motion_at(int(round((t_s + dt) * 1e9))))
        true = [v[0] for v in periodic([t_s + dt])]
        worst = np.maximum(worst, [np.max(np.abs(a - b)) for a, b in zip((y, yd, ydd), true, strict=True)])
    assert worst[0] < 4e-6  # m, measured 1.7e-6
    assert worst[1] < 3e-4  # m/s, measured 1.5e-4 (of 18e-3)
    assert worst[2] < 0.04  # m/s^2, measured 0.020 (of 0.22)


def test_the_reference_is_the_weighted_mean_with_exact_derivatives_through_the_blend():
    """r = (1 - b sigma) r_model + b sigma r_cycle, with d/dt of it exact for the ramp sigma."""
    blend, stamps = blend_at_25_hz(weight=0.5)
    t_ns = int(stamps[-1]) + 20_000_000
    cycle = blend.motion_at(t_ns)
    model_cart = tuple(tuple(np.array(v) + 1e-4 for v in cycle))  # a model 0.1 mm / ... away
    model_joint = joint_motion(*model_cart, ROBOT)
    cycle_joint = joint_motion(*cycle, ROBOT)
    sigma = (0.4, 2.0, -3.0)
    joint, cart = blend.blend(t_ns, model_joint, model_cart, sigma, 0.04)
    b, (s, ds, dds) = 0.5, sigma
    for got, m, c in ((joint, model_joint, cycle_joint), (cart, model_cart, cycle)):
        m0, m1, m2 = (np.array(v) for v in m)
        c0, c1, c2 = (np.array(v) for v in c)
        d0, d1, d2 = c0 - m0, c1 - m1, c2 - m2  # r = m + b s (c - m)
        np.testing.assert_allclose(got[0], m0 + b * s * d0, rtol=0, atol=1e-15)
        np.testing.assert_allclose(got[1], m1 + b * (s * d1 + ds * d0), rtol=0, atol=1e-13)
        np.testing.assert_allclose(got[2], m2 + b * (s * d2 + 2 * ds * d1 + dds * d0), rtol=0, atol=1e-11)
    joint, cart = blend.blend(t_ns, model_joint, model_cart, (1.0, 0.0, 0.0), 0.04)
    np.testing.assert_allclose(cart[0], 0.5 * (np.array(model_cart[0]) + np.array(cycle[0])), atol=1e-15)


def test_the_blend_waits_for_a_whole_cycle_and_stays_off_at_fast_sensors():
    stamps, y = samples(25.0, 2.0)
    blend = PreviousCycleBlend(0.5, 80.0, 0.035, ROBOT)
    motion = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    blend.feed(HeartSamples(stamps[:10], y[:10]))  # 0.36 s of samples
    assert blend.blend(400_000_000, motion, motion, (1.0, 0.0, 0.0), 0.04) is None  # no period
    blend.apply_estimate(fitted(1.0))
    assert not blend.active(0.04)  # a period of 0.785 s, 0.36 s buffered
    blend.feed(HeartSamples(stamps[10:], y[10:]))
    assert blend.active(0.04) and blend.active(1.0 / 79.0)
    assert not blend.active(1.0 / 80.0) and not blend.active(0.01) and not blend.active(None)
    unavailable = FrequencyEstimate(2_000_000_000, 0.0, math.nan, 0.0, 'held', 'absent', 'unavailable')
    blend.apply_estimate(unavailable)  # keeps the period it has
    assert blend.predictor.period_s == pytest.approx(2.0 * math.pi / W_C)


def closed_loop(rate_hz, mode='default', duration_s=4.0, **overrides):
    stamps, y = samples(rate_hz, duration_s)
    controller = OutputRegulator(preset_params(mode, **overrides), ROBOT)
    plant = PhantomPlant(ROBOT, PlantParams(control_rate=1000.0, substeps=2))
    estimates = [fitted(n) for n in range(1, int(duration_s) + 1)]
    result = run_lockstep(
        stamps, y, controller, plant, ScriptedEstimates(estimates), LoopConfig(1000.0, duration_s), ROBOT
    )
    controller.result = result  # for the tests that read the reference
    return controller


def reference_error_mm(controller, t0=2.0, t1=4.0):
    """RMS |reference_k - y(t_k)| over [t0, t1) [mm]: the POI estimate against the periodic truth."""
    result = controller.result
    t = result.stamps_ns * 1e-9
    keep = (t >= t0) & (t < t1)
    return float(np.sqrt(np.mean(np.sum((result.reference[keep] - periodic(t[keep])[0]) ** 2, axis=1)))) * 1e3


def test_the_regulator_blends_below_previous_cycle_max_rate_only():
    """Engaged at 1.015 s (the first estimate, its Kalman start replayed), the previous cycle
    whole since 0.8 s: at 25 Hz every step from engagement on blends; at 100 Hz none, nor in paper
    mode, nor with weight 0."""
    slow = closed_loop(25.0)
    assert slow.counters['previous_cycle_steps'] == 4000 - 1015
    assert closed_loop(100.0).counters['previous_cycle_steps'] == 0
    alone = closed_loop(25.0, previous_cycle_weight=0.0)
    assert alone.previous_cycle is None
    # the blend is in the reference: its error against the truth over [2, 4) s, measured 3.53 um
    # with the blend and 6.55 um without (the counter alone would pass with the blend discarded)
    assert reference_error_mm(slow) < 0.7 * reference_error_mm(alone)
    assert OutputRegulator(preset_params('paper'), ROBOT).previous_cycle is None
    assert preset_params('default').previous_cycle_weight == 0.5


@pytest.mark.parametrize('name,value', [('previous_cycle_weight', 1.5), ('previous_cycle_max_rate', -1.0)])
def test_impossible_blend_parameters_are_refused_by_name(name, value):
    with pytest.raises(ValueError, match=name):
        RegulatorParams(**{name: value})
