"""The MPC at video-rate sensors (25 Hz, a sample every 40 ms), without rclpy.

* the previous-cycle predictor interpolates 40 ms samples with a cubic: on a three-harmonic
  heart at 8.378 rad/s its one-period-back prediction errs far less than linear interpolation;
* the past-cycle smoothing spans a time, not a sample count (9 samples at 257 Hz, none at 25 Hz);
* an estimate whose w_r is 'absent' (no breathing, w_r = 0) or NaN still sets the period;
* closed loop (the project's lockstep loop, 1 kHz control, PHANToM plant) on the bundled
  bags/video_rate_25hz (scored against its truth) and the recorded bags/phantom_heart_p0_25hz
  (scored against the measured POI: it has no truth), with the period given (the truth's w_c at
  each boundary / the phantom's 9.42 rad/s, bags/README.md) so the bar measures the MPC alone.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from heart_motion_pkg.heart_bag import read_heart_bag
from mpc_pkg.core.mpc_params import preset_params
from mpc_pkg.core.receding_horizon_mpc import RecedingHorizonMpc
from robot_sim_pkg.core.kinematics import forward_kinematics_rows
from robot_sim_pkg.core.phantom_model import PhantomParams
from robot_sim_pkg.core.phantom_plant import PhantomPlant, PlantParams
from tracking_common_pkg.core.heart_predictor import PredictorParams, PreviousCyclePredictor
from tracking_common_pkg.core.types import FrequencyEstimate, HeartSamples, StepInputs
from tracking_controller_pkg.core.lockstep_loop import LoopConfig, run_lockstep

BAGS = Path(__file__).resolve().parents[3] / 'bags'
ROBOT = PhantomParams()
W_C = 8.378  # video_rate_25hz's mean heart rate [rad/s]


def heart(t):
    t = np.asarray(t, dtype=float)[:, None]
    return (
        2e-3 * np.sin(W_C * t + np.array([0.0, 1.0, 2.0]))
        + 8e-4 * np.sin(2 * W_C * t + 0.4)
        + 3e-4 * np.sin(3 * W_C * t + 1.1)
    )


def test_cubic_interpolation_of_40_ms_samples_beats_linear():
    fs, period = 25.0, 2 * math.pi / W_C
    stamps = np.round(np.arange(int(4.0 * fs) + 1) * 1e9 / fs).astype(np.int64)
    predictor = PreviousCyclePredictor(PredictorParams())
    predictor.add_samples(stamps, heart(stamps * 1e-9))
    assert predictor.set_period(period)
    t_s = stamps[-1] * 1e-9
    t_query = t_s + np.linspace(0.0, 0.05, 51)
    predicted, _ = predictor.predict(t_query)
    cubic = np.sqrt(np.mean(np.sum((predicted - heart(t_query)) ** 2, axis=1)))
    # The same prediction with linear interpolation of the same samples.
    t, y = stamps * 1e-9, heart(stamps * 1e-9)

    def linear(tq):
        return np.column_stack([np.interp(tq, t, y[:, i]) for i in range(3)])

    offset = y[-1] - linear(np.array([t_s - period]))[0]
    lin = linear(t_query - period) + offset
    linear_rms = np.sqrt(np.mean(np.sum((lin - heart(t_query)) ** 2, axis=1)))
    # Measured: cubic 2.6 um, linear 11.6 um RMS (of a 2.2 mm-amplitude motion).
    assert cubic < 3.5e-6, f'cubic {cubic * 1e6:.2f} um'
    assert cubic < 0.3 * linear_rms, f'cubic {cubic * 1e6:.2f} um vs linear {linear_rms * 1e6:.2f} um'


def test_smoothing_spans_a_time_not_a_sample_count():
    tuned = preset_params('tuned', 1000.0).predictor
    for fs, width in ((257.0, 9), (500.0, 17), (100.0, 3), (60.0, 3), (30.0, 1), (25.0, 1)):
        predictor = PreviousCyclePredictor(tuned)
        stamps = np.round(np.arange(int(3.0 * fs) + 1) * 1e9 / fs).astype(np.int64)
        predictor.add_samples(stamps, heart(stamps * 1e-9))
        assert predictor.smoothing_width() == width, fs


@pytest.mark.parametrize('kind', ['absent', 'nan_w_r'])
def test_estimate_without_breathing_sets_the_period(kind):
    core = RecedingHorizonMpc(ROBOT, preset_params('tuned', 1000.0))
    if kind == 'absent':
        # as the estimator reports no breathing (w_r_status 'absent', w_r = 0.0)
        estimate = FrequencyEstimate(1_000_000_000, 0.0, W_C, 0.0, 'ok', 'absent', 'fitted')
    else:  # w_r not identified (window too short), w_c fitted: overall 'initial'
        estimate = FrequencyEstimate(1_000_000_000, math.nan, W_C, 1e-5, 'initial', 'unavailable', 'fitted')
    inputs = StepInputs(1_010_000_000, np.zeros(3), np.zeros(3), HeartSamples.empty(), (estimate,))
    core.step(inputs)
    assert core.predictor.period_s == pytest.approx(2 * math.pi / W_C, rel=1e-15)
    counters = core.counters
    assert counters['estimates_applied'] == 1 and counters['estimates_rejected'] == 0
    assert counters['estimates_without_breathing'] == (1 if kind == 'absent' else 0)


class GivenPeriod:
    """Estimator stand-in: w_c at each boundary from the bag's truth, or a constant."""

    def __init__(self, stamps_ns, w_c):
        self.t = stamps_ns * 1e-9
        self.w_c = np.broadcast_to(np.asarray(w_c, dtype=float), self.t.shape)

    def add_samples(self, stamps_ns, positions):
        pass

    def estimate(self, boundary_ns):
        w_c = float(np.interp(boundary_ns * 1e-9, self.t, self.w_c))
        return FrequencyEstimate(boundary_ns, math.nan, w_c, 0.0, 'initial', 'unavailable', 'fitted')


def closed_loop_rms_mm(bag: str, duration_s: float) -> float:
    rec = read_heart_bag(BAGS / bag)
    stamps = rec.stamps_ns - rec.stamps_ns[0]
    w_c = rec.truth_frequencies[:, 1] if rec.truth_frequencies is not None else 9.42
    rate = 1000.0
    result = run_lockstep(
        stamps,
        rec.positions,
        RecedingHorizonMpc(ROBOT, preset_params('tuned', rate)),
        PhantomPlant(ROBOT, PlantParams(control_rate=rate, substeps=2)),
        GivenPeriod(stamps, w_c),
        LoopConfig(control_rate=rate, duration_s=duration_s),
        ROBOT,
    )
    assert result.counters['safe_commands'] == 0
    reference = rec.truth_positions if rec.truth_positions is not None else rec.positions
    # Tip at the heart samples after 2 s: the joint state of the step at each sample stamp
    # (stamps are whole milliseconds at 25 Hz, so every sample has its step).
    t = stamps * 1e-9
    keep = (t >= 2.0) & (t < duration_s)
    k = np.round(t[keep] * rate).astype(int)
    assert np.array_equal(result.stamps_ns[k], stamps[keep])
    error = forward_kinematics_rows(result.theta[k], ROBOT) - reference[keep]
    return float(np.sqrt(np.mean(np.sum(error**2, axis=1)))) * 1e3


@pytest.mark.parametrize(
    'bag, bar_mm',
    [
        ('video_rate_25hz', 0.50),  # measured 0.388 mm against the truth
        ('phantom_heart_p0_25hz', 0.65),  # measured 0.514 mm against the recorded positions
    ],
)
def test_mpc_tracks_25_hz_hearts(bag, bar_mm):
    rms = closed_loop_rms_mm(bag, 6.0)
    assert rms <= bar_mm, f'{bag}: {rms:.3f} mm RMS after 2 s'
