"""At slow sensors the regulator's POI estimate is the mean of two predictions: its internal
model's and the heart's previous cycle (issue 9; docs/architecture.md, "Two predictions at slow
sensors").

At 25-60 Hz a sample comes every 17-40 ms, and the tracking error of every causal controller is
its prediction of the heart over that interval (``benchmarks/bench_reference_split.py``). Two
predictors are at hand that err in different ways:

* the internal model (the Kalman filter of the harmonic exosystem, ``harmonic_observer``): a
  smooth fit of the last seconds, which lags a beat that differs from the fitted mean beat;
* the previous cycle (``tracking_common_pkg.core.heart_predictor``, the MPC baseline's predictor):
  the motion one heart period T = 2 pi / w_c ago anchored at the latest sample, which repeats the
  last beat's shape exactly, and with it that beat's own irregularity and the sample's noise.

Their one-interval errors are only partly correlated, so their weighted mean predicts better
than either (a forecast combination): with weight ``previous_cycle_weight`` b on the previous
cycle, the joint reference of eq. (38)-(40) (position, velocity, acceleration) and the POI
estimate are

    r = (1 - b) r_model + b r_previous_cycle,

with the previous cycle's motion mapped through the same inverse kinematics, its derivatives by
central differences over ``DIFFERENCE_STEP_S`` (exact for the cubic Hermite interpolant within a
sample interval). The weight enters with the engagement blend's sigma (b sigma, so the reference
stays smooth at engagement) and only while the sensor is slower than ``previous_cycle_max_rate``:
from 100 Hz up the model predicts several samples ahead far better than the previous cycle does
(human_rest at 100 Hz: 0.19 mm against 0.25 one interval ahead), and the blend is off. The
previous cycle is used only when it is whole (``PREVIOUS_CYCLE``: a period from the estimator
and a buffer one period long); otherwise the model's reference stands alone, as it does with the
'linearised' internal model (joint-space oscillators, no Cartesian motion to blend).
"""

from __future__ import annotations

import math

import numpy as np

from robot_sim_pkg.core.kinematics import KinematicsError, joint_motion
from robot_sim_pkg.core.phantom_model import PhantomParams
from tracking_common_pkg.core.heart_predictor import PREVIOUS_CYCLE, PredictorParams, PreviousCyclePredictor
from tracking_common_pkg.core.types import FrequencyEstimate, HeartSamples

from .engagement import Motion, blend_motion

#: Half-width of the central differences for the previous cycle's velocity and acceleration [s].
DIFFERENCE_STEP_S = 1e-3


class PreviousCycleBlend:
    """The previous-cycle predictor beside the observer and its share of the reference.

    ``feed`` every heart batch and ``apply_estimate`` every estimate (its w_c sets the period);
    ``blend(t_ns, joint, cartesian, sigma, interval)`` returns the blended (joint, cartesian)
    motion, or None where the blend does not apply.
    """

    def __init__(self, weight: float, max_rate: float, smoothing_s: float, phantom: PhantomParams) -> None:
        if not (math.isfinite(weight) and 0.0 < weight <= 1.0):
            raise ValueError(f'PreviousCycleBlend: weight must be in (0, 1], got {weight!r}')
        self.weight = weight
        self.max_rate = max_rate
        self.phantom = phantom
        self.predictor = PreviousCyclePredictor(PredictorParams(history_smoothing_s=smoothing_s))
        h = DIFFERENCE_STEP_S
        self._offsets = np.array([-h, 0.0, h])

    def feed(self, heart: HeartSamples) -> None:
        self.predictor.add_samples(heart.stamps_ns, heart.positions)

    def apply_estimate(self, estimate: FrequencyEstimate) -> None:
        period = estimate.heart_period_s
        if period is not None:
            self.predictor.set_period(period)  # refused (counted) outside its range

    def active(self, interval: float | None) -> bool:
        """The blend applies: a sensor slower than ``max_rate`` and a whole previous cycle."""
        return (
            interval is not None
            and interval * self.max_rate > 1.0
            and self.predictor.status() == PREVIOUS_CYCLE
        )

    def motion_at(self, t_ns: int) -> Motion:
        """The previous cycle's (y, dy/dt, d2y/dt2) at t_ns [m, m/s, m/s^2]."""
        h = DIFFERENCE_STEP_S
        rows, _ = self.predictor.predict(t_ns * 1e-9 + self._offsets)
        before, at, after = rows
        velocity = (after - before) / (2.0 * h)
        acceleration = (after - 2.0 * at + before) / (h * h)
        return tuple(at.tolist()), tuple(velocity.tolist()), tuple(acceleration.tolist())

    def blend(
        self,
        t_ns: int,
        joint: Motion,
        cartesian: Motion,
        sigma: tuple[float, float, float],
        interval: float | None,
    ) -> tuple[Motion, Motion] | None:
        """(joint, cartesian) motion with the previous cycle's share b sigma (module docstring);
        None where the blend does not apply or the previous cycle leaves the workspace."""
        if not self.active(interval):
            return None
        cycle = self.motion_at(t_ns)
        try:
            cycle_joint = joint_motion(*cycle, self.phantom)
        except KinematicsError:
            return None
        b = self.weight
        s, ds, dds = sigma
        # blend_motion(h, m, s') = h + s' (m - h): from the previous cycle h to the reference m
        keep = (1.0 - b * s, -b * ds, -b * dds)
        return blend_motion(cycle_joint, joint, keep), blend_motion(cycle, cartesian, keep)


__all__ = ['DIFFERENCE_STEP_S', 'PreviousCycleBlend']
