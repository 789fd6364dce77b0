"""Previous-cycle predictor against analytic periodic signals (no rclpy).

Tolerances: the predictor's cubic Hermite interpolant takes its slopes by central differences
(error h^2 / 6 max|y'''|), so it errs O(h^3) (h the sample spacing); a prediction uses two
interpolated values (the past cycle and the offset's y(t_s - T)). For the signal below at
h = 1/257 s the tests measured 4.9e-9 to 3.7e-8 m (2026-12-24), so the bar is 8e-8 m: linear
interpolation (h^2 / 8 max|y''| per value, 5.4e-6 m for two) measured 2.2e-6 m and fails it.
"""

import math

import numpy as np
import pytest

from tracking_common_pkg.core.heart_predictor import (
    HOLD_NO_PERIOD,
    HOLD_SHORT_BUFFER,
    NO_SAMPLES,
    PREVIOUS_CYCLE,
    HermiteIntervals,
    PredictorParams,
    PreviousCyclePredictor,
    cubic_hermite,
)

FS = 257.0
W_C = 12.591
PERIOD = 2.0 * math.pi / W_C
AMPLITUDE = np.array([5e-3, 3e-3, 2e-3])
INTERP_TOL = 8e-8  # [m] measured 4.9e-9..3.7e-8 (module docstring); linear interpolation: 2.2e-6


def cardiac(t):
    """A periodic POI motion with period 2 pi / W_C (two harmonics, different phase per axis)."""
    t = np.asarray(t, dtype=float)[:, None]
    return AMPLITUDE * np.sin(W_C * t + np.array([0.0, 1.0, 2.0])) + 0.2 * AMPLITUDE * np.sin(2 * W_C * t)


def stamps(duration_s):
    n = int(duration_s * FS) + 1
    return np.round(np.arange(n) * 1e9 / FS).astype(np.int64)


def filled(signal, duration_s=3.0, **params):
    predictor = PreviousCyclePredictor(PredictorParams(**params))
    s = stamps(duration_s)
    predictor.add_samples(s, signal(s * 1e-9))
    predictor.set_period(PERIOD)
    return predictor, s[-1] * 1e-9


def test_periodic_signal_is_predicted_to_interpolation_accuracy():
    predictor, t_s = filled(cardiac)
    t_query = t_s + np.linspace(0.0, 0.1, 27)
    predicted, status = predictor.predict(t_query)
    assert status == PREVIOUS_CYCLE
    np.testing.assert_allclose(predicted, cardiac(t_query), atol=INTERP_TOL, rtol=0.0)


def test_offset_correction_makes_a_linear_respiratory_drift_exact():
    # y = c(t) + v t: y(t - T) + [y(t_s) - y(t_s - T)] = c(t) + v t exactly (module docstring).
    drift = np.array([2e-3, -1e-3, 4e-3])  # m/s

    def signal(t):
        return cardiac(t) + np.asarray(t)[:, None] * drift

    corrected, t_s = filled(signal)
    uncorrected, _ = filled(signal, offset_correction=False)
    t_query = t_s + np.linspace(0.0, 0.1, 27)
    np.testing.assert_allclose(corrected.predict(t_query)[0], signal(t_query), atol=INTERP_TOL, rtol=0.0)
    # Without the correction the prediction lags by exactly one period of drift, v T.
    np.testing.assert_allclose(
        uncorrected.predict(t_query)[0], signal(t_query) - PERIOD * drift, atol=INTERP_TOL, rtol=0.0
    )


def test_look_ahead_beyond_one_period_uses_whole_periods_back():
    predictor, t_s = filled(cardiac)
    t_query = t_s + np.array([0.9, 1.3]) * PERIOD  # n = 1 and n = 2
    np.testing.assert_allclose(predictor.predict(t_query)[0], cardiac(t_query), atol=INTERP_TOL, rtol=0.0)


def test_centred_smoothing_has_no_phase_lag():
    # A 5-sample centred mean scales a harmonic at f by sin(5 pi f/fs) / (5 sin(pi f/fs)) and adds
    # no delay; the latest-sample offset is unsmoothed, so compare y(t - T) directly.
    predictor, t_s = filled(cardiac, history_smoothing_s=5 / FS)  # 5 samples at 257 Hz
    assert predictor.smoothing_width() == 5
    t_query = t_s - 0.5 * PERIOD + np.linspace(0.0, 0.05, 14)
    past = predictor._interp(t_query - PERIOD, smooth=True)

    def gain(w):
        x = math.pi * (w / (2 * math.pi)) / FS
        return math.sin(5 * x) / (5 * math.sin(x))

    t = t_query[:, None] - PERIOD
    expected = gain(W_C) * AMPLITUDE * np.sin(W_C * t + np.array([0.0, 1.0, 2.0])) + gain(
        2 * W_C
    ) * 0.2 * AMPLITUDE * np.sin(2 * W_C * t)
    np.testing.assert_allclose(past, expected, atol=INTERP_TOL, rtol=0.0)


def test_no_samples_no_period_short_buffer_are_holds():
    predictor = PreviousCyclePredictor(PredictorParams())
    values, status = predictor.predict(np.array([0.0, 0.01]))
    assert status == NO_SAMPLES and np.all(np.isnan(values))

    s = stamps(0.3)  # shorter than one period (0.499 s)
    y = cardiac(s * 1e-9)
    predictor.add_samples(s, y)
    values, status = predictor.predict(np.array([0.31, 0.35]))
    assert status == HOLD_NO_PERIOD
    np.testing.assert_array_equal(values, np.tile(y[-1], (2, 1)))

    assert predictor.set_period(PERIOD)
    values, status = predictor.predict(np.array([0.31, 0.35]))
    assert status == HOLD_SHORT_BUFFER
    np.testing.assert_array_equal(values, np.tile(y[-1], (2, 1)))


def test_bad_samples_and_periods_are_refused_and_counted():
    predictor = PreviousCyclePredictor(PredictorParams())
    refused = predictor.add_samples(
        np.array([0, 10, 5, 20]), np.array([[0.0, 0, 0], [np.nan, 0, 0], [1e-3, 0, 0], [2e-3, 0, 0]])
    )
    assert refused == 1
    assert len(predictor) == 3
    refused = predictor.add_samples(np.array([20, 30]), np.array([[0.0, 0, 0], [np.inf, 0, 0]]))
    assert refused == 2
    assert predictor.counters == {
        'heart_samples_non_finite': 2,
        'heart_samples_non_monotonic': 1,
        'heart_samples_outliers': 0,
        'periods_rejected': 0,
    }
    assert not predictor.set_period(float('nan'))
    assert not predictor.set_period(5.0)  # above max_period_s = 2 s
    assert predictor.period_s is None
    assert predictor.counters['periods_rejected'] == 2


def test_one_far_sample_is_an_outlier_and_a_second_in_a_row_a_move():
    """max_sample_jump 10 mm: one sample 15 mm from the latest is skipped (counted), so the
    prediction stays the periodic one to interpolation accuracy; a jump that lasts is buffered from
    its second sample on (the offset correction then anchors the prediction there); 0 turns it off."""
    predictor, t_end = filled(cardiac)
    dt_ns = int(round(1e9 / FS))
    last_ns = int(round(t_end * 1e9))
    glitch = cardiac(np.array([t_end + 1.0 / FS]))[0] + np.array([0.015, 0.0, 0.0])
    assert predictor.add_samples(np.array([last_ns + dt_ns]), glitch[None]) == 1
    assert predictor.counters['heart_samples_outliers'] == 1
    t_next = np.array([t_end + 2.0 / FS])
    assert predictor.add_samples(np.array([last_ns + 2 * dt_ns]), cardiac(t_next)) == 0
    t_query = t_next + np.linspace(0.0, 0.05, 5)
    np.testing.assert_allclose(predictor.predict(t_query)[0], cardiac(t_query), atol=INTERP_TOL, rtol=0.0)
    moved = cardiac(t_end + np.array([3.0, 4.0]) / FS) + np.array([0.015, 0.0, 0.0])
    moved_ns = last_ns + np.array([3, 4]) * dt_ns
    assert predictor.add_samples(moved_ns, moved) == 1  # the first skipped, the second kept
    assert predictor.counters['heart_samples_outliers'] == 2
    np.testing.assert_allclose(predictor.latest[1], moved[1])
    off, _ = filled(cardiac, max_sample_jump=0.0)
    assert off.add_samples(np.array([last_ns + dt_ns]), glitch[None]) == 0
    assert off.counters['heart_samples_outliers'] == 0


def test_buffer_is_trimmed_over_long_runs():
    predictor = PreviousCyclePredictor(PredictorParams(buffer_s=3.0))
    s = stamps(120.0)
    y = cardiac(s * 1e-9)
    for chunk in range(0, s.size, 7):
        predictor.add_samples(s[chunk : chunk + 7], y[chunk : chunk + 7])
    assert len(predictor) <= int(3.0 * FS) + 2
    assert predictor._t.shape[0] <= 4096
    predictor.set_period(PERIOD)
    t_query = s[-1] * 1e-9 + np.linspace(0.0, 0.05, 5)
    np.testing.assert_allclose(predictor.predict(t_query)[0], cardiac(t_query), atol=INTERP_TOL, rtol=0.0)


@pytest.mark.parametrize(
    'field, value',
    [
        ('buffer_s', -1.0),
        ('offset_samples', 0),
        ('history_smoothing_s', -0.01),
        ('history_smoothing_s', 2.0),
        ('min_period_s', 3.0),
        ('buffer_s', 1.5),
        ('max_sample_jump', -0.001),
    ],
)
def test_invalid_parameters_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        PredictorParams(**{field: value})


def test_compiled_hermite_intervals_equal_the_numpy_interpolant_bit_for_bit():
    """HermiteIntervals (the compiled hermite_kernel the MPC's predictor evaluates every step)
    gives cubic_hermite's numpy result exactly, inside the samples, at them and beyond both ends
    (held), on uneven sample times."""
    rng = np.random.default_rng(41)
    for _ in range(50):
        n = int(rng.integers(3, 60))
        t = np.cumsum(rng.uniform(1e-3, 8e-3, n))
        y = rng.normal(scale=5e-3, size=(n, 3))
        queries = np.concatenate((rng.uniform(t[0] - 0.02, t[-1] + 0.02, 40), t[:5], [t[0], t[-1]]))
        assert np.array_equal(HermiteIntervals(t, y)(queries), cubic_hermite(t, y, queries))
