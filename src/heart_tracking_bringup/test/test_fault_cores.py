"""Cores of the fault campaign (no ROS): heart-data transformations, estimate faults, relay schedule.

References are analytic: a dropout removes exactly the samples of its window, an outlier moves
one sample by exactly its magnitude, a 25 Hz resampling of a sine reproduces it to the linear
interpolation error bound, and a rate step multiplies the phase rate of a sine by the factor.
"""

import math

import numpy as np
import pytest

from heart_tracking_bringup.core import data_faults
from heart_tracking_bringup.core.estimate_faults import EstimateFaultParams, faulty_estimate
from heart_tracking_bringup.core.relay_faults import RelayFaultParams, RelaySchedule
from tracking_common_pkg.core.types import FrequencyEstimate

RATE = 257.0
STAMPS = 1_000 + np.round(np.arange(int(4 * RATE)) * 1e9 / RATE).astype(np.int64)  # 4 s, first not 0
W = 12.591


def _sine(stamps_ns, w=W):
    t = (stamps_ns - STAMPS[0]) * 1e-9
    return np.column_stack([np.sin(w * t), np.cos(w * t), 0.0 * t])


def test_dropout_removes_exactly_its_window():
    keep = data_faults.dropout_keep(STAMPS, 1.5, 0.5)
    t = (STAMPS - STAMPS[0]) * 1e-9
    assert not np.any(keep & (t >= 1.5) & (t < 2.0))
    assert np.all(keep[(t < 1.5) | (t >= 2.0)])
    assert np.count_nonzero(~keep) == pytest.approx(0.5 * RATE, abs=1)


def test_truncate_keeps_up_to_the_end():
    keep = data_faults.truncate_keep(STAMPS, 1.5)
    t = (STAMPS - STAMPS[0]) * 1e-9
    assert t[keep].max() <= 1.5 < t[~keep].min()


def test_outlier_moves_one_sample_by_its_magnitude():
    p = _sine(STAMPS)
    offset = np.array([1.0, 1.0, 1.0]) / math.sqrt(3.0) * 0.010
    out, index = data_faults.add_outlier(STAMPS, p, 1.5, offset)
    diff = np.linalg.norm(out - p, axis=1)
    assert diff[index] == pytest.approx(0.010, rel=1e-12)
    assert np.count_nonzero(diff) == 1
    assert abs((STAMPS[index] - STAMPS[0]) * 1e-9 - 1.5) <= 0.5 / RATE


def test_resample_to_25_hz_within_linear_interpolation_bound():
    new = data_faults.resample_stamps(STAMPS, 25.0)
    assert np.all(np.diff(new) == 40_000_000)
    out = data_faults.interpolate_rows(STAMPS, _sine(STAMPS), new)
    # |error| <= h^2 / 8 max|f''| for linear interpolation, h = 1 / 257 s, f'' = w^2
    bound = (1.0 / RATE) ** 2 / 8.0 * W**2
    assert np.max(np.abs(out - _sine(new))) <= bound
    assert np.max(np.abs(out - _sine(new))) > bound / 100  # it did interpolate, not copy


def test_rate_step_multiplies_the_rate_after_the_step():
    source = data_faults.rate_step_source_ns(STAMPS, 2.0, 1.3)
    stamps = STAMPS[: len(source)]
    out = data_faults.interpolate_rows(STAMPS, _sine(STAMPS), source)
    t = (stamps - STAMPS[0]) * 1e-9
    phase = np.unwrap(np.arctan2(out[:, 0], out[:, 1]))
    rate = np.diff(phase) / np.diff(t)
    before, after = t[1:] < 1.99, t[1:] > 2.01
    assert np.median(rate[before]) == pytest.approx(W, rel=1e-3)
    assert np.median(rate[after]) == pytest.approx(1.3 * W, rel=1e-3)
    assert len(source) == pytest.approx(2.0 * RATE + 2.0 * RATE / 1.3, abs=2)
    assert np.max(np.abs(np.diff(out[:, 0]))) < 1.3 * W / RATE * 1.01  # continuous


def _estimate(stamp_s, w_r=2.0, w_c=12.0, status='ok'):
    return FrequencyEstimate(round(stamp_s * 1e9), w_r, w_c, 1e-4, status, 'fitted', 'fitted')


@pytest.mark.parametrize(
    ('kind', 'w_r', 'w_c'),
    [('nan_values', math.nan, math.nan), ('negative', -2.0, -12.0), ('scale', 20.0, 120.0)],
)
def test_faulty_estimates_claim_ok(kind, w_r, w_c):
    params = EstimateFaultParams(kind=kind, start_s=2.0)
    assert faulty_estimate(_estimate(1.0), params) == _estimate(1.0)  # before start: unchanged
    out = faulty_estimate(_estimate(2.0), params)
    assert out.status == 'ok' and out.stamp_ns == 2_000_000_000
    np.testing.assert_array_equal([out.w_r, out.w_c], [w_r, w_c])


def test_unusable_estimate_faults_from_the_fallback_and_silent_publishes_nothing():
    params = EstimateFaultParams(kind='scale', scale=10.0, fallback_w_r=2.1, fallback_w_c=12.6)
    out = faulty_estimate(_estimate(1.0, math.nan, math.nan, 'unavailable'), params)
    assert (out.w_r, out.w_c, out.status) == pytest.approx((21.0, 126.0, 'ok'))
    assert faulty_estimate(_estimate(1.0), EstimateFaultParams(kind='silent')) is None


def test_relay_delay_within_bounds_and_in_order():
    sched = RelaySchedule(RelayFaultParams(kind='delay', start_s=0.1, delay_min_s=0.005, delay_max_s=0.05))
    releases, delays = [], []
    for k in range(1000):
        stamp = 5_000_000_000 + k * 1_000_000
        receive = k * 0.001
        faulty = sched.faulty(stamp)
        assert faulty == (k >= 100)
        r = sched.release_s(receive, faulty)
        releases.append(r)
        if faulty:
            delays.append(r - receive)
    assert np.all(np.diff(releases) >= 0.0)
    assert min(delays) >= 0.005 and max(delays) <= 0.05 + 1e-12
    assert max(delays) > 0.045  # the delays spread over the range (not a constant)


def test_relay_burst_releases_at_period_multiples():
    sched = RelaySchedule(RelayFaultParams(kind='burst', burst_period_s=0.1, length_s=0.5))
    out = [sched.release_s(k * 0.001, sched.faulty(k * 1_000_000)) for k in range(700)]
    burst = np.array(out[:500])
    assert np.allclose(burst / 0.1, np.round(burst / 0.1))
    assert len(np.unique(np.round(burst, 9))) == 6  # 0 (k = 0), then 0.1 ... 0.5
    assert out[600] == pytest.approx(0.6)  # after the window: at once


def test_relay_params_reject_inverted_delays():
    with pytest.raises(ValueError, match='delay_max_s'):
        RelayFaultParams(delay_min_s=0.05, delay_max_s=0.01)
