"""Integer-nanosecond time base and exact message round trips."""

import math

import numpy as np
import pytest

from tracking_common_pkg.conversions import (
    command_from_msg,
    command_to_msg,
    estimate_from_msg,
    estimate_to_msg,
    ns_to_time,
    time_to_ns,
)
from tracking_common_pkg.core import EstimateSchedule, FrequencyEstimate, step_stamp_ns


def test_step_stamps_match_heart_stamps_at_equal_rates():
    # At 257 Hz control the step stamps coincide with the 257 Hz heart stamps exactly.
    assert [step_stamp_ns(k, 257.0) for k in range(5)] == [round(j * 1e9 / 257) for j in range(5)]
    assert step_stamp_ns(12345, 1000.0) == 12_345_000_000


def test_schedule_due_index():
    s = EstimateSchedule(cycle_s=1.0, latency_s=0.01)
    assert s.due_index(1_009_999_999) == 0
    assert s.due_index(1_010_000_000) == 1
    assert s.due_index(30_500_000_000) == 30
    assert s.last_boundary_at_or_before(999_999_999) == 0
    assert s.last_boundary_at_or_before(2_000_000_000) == 2


@pytest.mark.parametrize(('cycle', 'latency'), [(0.0, 0.0), (1.0, 1.0), (1.0, -0.1), (math.nan, 0.0)])
def test_schedule_rejects_impossible_values(cycle, latency):
    with pytest.raises(ValueError, match='estimat'):
        EstimateSchedule(cycle_s=cycle, latency_s=latency)


def test_estimate_round_trip_is_exact():
    est = FrequencyEstimate(
        7_000_000_000,
        2.1460000000000004,
        12.591,
        1.234e-5,
        'held',
        'held',
        'fitted',
        {'window_s': 3.0, 'iterations': 4.0},
    )
    assert estimate_from_msg(estimate_to_msg(est)) == est


def test_absent_breathing_round_trips_and_is_usable_without_breathing():
    est = FrequencyEstimate(7_000_000_000, 0.0, 9.36, 1e-4, 'ok', 'absent', 'fitted', {'window_s': 3.0})
    back = estimate_from_msg(estimate_to_msg(est))
    assert back == est
    assert back.usable and not back.breathing
    assert FrequencyEstimate(0, 1.4, 7.3, 0.0, 'ok', 'fitted', 'fitted').breathing
    unclaimed = FrequencyEstimate(0, math.nan, 7.3, 0.0, 'unavailable', 'unavailable', 'fitted')
    assert not unclaimed.usable and not unclaimed.breathing
    assert back.heart_period_s == pytest.approx(2.0 * math.pi / 9.36, rel=1e-15)  # breathing absent or not
    assert unclaimed.heart_period_s == pytest.approx(2.0 * math.pi / 7.3, rel=1e-15)
    no_w_c = FrequencyEstimate(0, 1.4, math.nan, 0.0, 'held', 'fitted', 'unavailable')
    assert no_w_c.heart_period_s is None
    assert FrequencyEstimate(0, 1.4, 7.3, 0.0, 'held', 'fitted', 'unavailable').heart_period_s is None
    with pytest.raises(ValueError, match=r'absent w_r is published as 0\.0'):
        FrequencyEstimate(0, 1.4, 7.3, 0.0, 'ok', 'absent', 'fitted')
    with pytest.raises(ValueError, match="w_c_status 'absent'"):
        FrequencyEstimate(0, 1.4, 7.3, 0.0, 'ok', 'fitted', 'absent')


def test_malformed_estimate_names_the_problem():
    msg = estimate_to_msg(FrequencyEstimate(0, 1.0, 2.0, 0.0, 'ok', 'fitted', 'fitted'))
    msg.status[0].values = [v for v in msg.status[0].values if v.key != 'w_c']
    with pytest.raises(ValueError, match="'w_c'"):
        estimate_from_msg(msg)
    msg.status[0].name = 'other'
    with pytest.raises(ValueError, match='frequency_estimator'):
        estimate_from_msg(msg)


def test_command_stamp_round_trip_and_unstamped_commands():
    tau, stamp = command_from_msg(command_to_msg([0.1, -0.2, 1e-17], 3_891_051))
    np.testing.assert_array_equal(tau, [0.1, -0.2, 1e-17])
    assert stamp == 3_891_051
    assert command_from_msg(command_to_msg([0.0, 0.0, 0.0], None))[1] is None


def test_time_conversion():
    assert time_to_ns(ns_to_time(12_000_000_007)) == 12_000_000_007
