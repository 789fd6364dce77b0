"""Before the regulator engages (engagement 'data', issue 9): what the robot follows, and the
blend that hands it over to the model.

* ``HoldFollower``: a damped follower of the measured POI, a critically damped second-order
  low-pass of natural frequency d = ``hold_decay_rate`` (limited by the sensor interval): the
  robot stays with the heart and is never asked for more than a smoothed copy of what was
  measured, with continuous velocity (no torque steps). The measured velocity it feeds forward
  (the difference of two samples) is low-passed (``hold_slope_decay_rate``: its noise is the
  sample noise over the interval) and its acceleration limited (``hold_max_acceleration``), so
  sensor noise does not reach the torque (issue 9: 0.81 -> 0.26 N m peaks on the benchmark).
* ``blend_motion``: at engagement the joint reference goes from the follower's to the model's
  along a quintic over ``engagement_blend_duration`` (both keep running), exact derivatives.
"""

from __future__ import annotations

import numpy as np

from robot_sim_pkg.core.kinematics import joint_motion
from robot_sim_pkg.core.phantom_model import PhantomParams
from tracking_common_pkg.core.timing import ns_to_seconds
from tracking_common_pkg.core.types import FloatTriple

#: HoldFollower: its natural frequency is at most this over the sensor interval.
HOLD_MAX_RATE_PER_INTERVAL = 0.5
RIDGE = 0.01
#: ``PredictionScore`` time constant [s] of the follower's and the observer's one-sample misses.
SCORE_TIME_CONSTANT = 0.5

Motion = tuple[FloatTriple, FloatTriple, FloatTriple]


class PredictionScore:
    """Mean square of a predictor's miss at each sample (the prediction made before the sample,
    against it) [m^2], exponentially weighted over ``time_constant`` [s]; ``seconds`` of data seen."""

    def __init__(self, time_constant: float) -> None:
        self.time_constant = time_constant
        self.mean_square = 0.0
        self.seconds = 0.0
        self._last_ns: int | None = None

    def add(self, stamp_ns: int, miss: float) -> None:
        if self._last_ns is not None and stamp_ns > self._last_ns:
            dt = ns_to_seconds(stamp_ns - self._last_ns)
            weight = min(dt / self.time_constant, 1.0)
            self.mean_square += weight * (miss * miss - self.mean_square)
            self.seconds += dt
        self._last_ns = stamp_ns


class HoldFollower:
    """The POI followed through a critically damped second-order low-pass of natural frequency
    ``rate`` [1/s] (Cartesian): w'' = d^2 (y_s - w) - 2 d w', the acceleration of each sample held
    until the next (at most the observer's hold), d limited to HOLD_MAX_RATE_PER_INTERVAL / T so
    that it is stable at any sensor interval T. Position and velocity are continuous, so the
    torque has no steps."""

    def __init__(
        self, rate: float, phantom: PhantomParams, slope_rate: float = 0.0, max_acceleration: float = 0.0
    ) -> None:
        self.rate = rate
        self.phantom = phantom
        self.slope_rate = slope_rate
        self.max_acceleration = max_acceleration
        self._slope: np.ndarray | None = None
        self._w = np.zeros(3)
        self._v = np.zeros(3)
        self._a = np.zeros(3)
        self._y = np.zeros(3)
        self._anchor_ns: int | None = None
        self._hold_ns = 0
        #: how well the follower predicted each sample (``PredictionScore``)
        self.score = PredictionScore(SCORE_TIME_CONSTANT)

    def feed(self, stamp_ns: int, y: np.ndarray, hold_ns: int) -> None:
        """One usable sample (finite, in the workspace) at ``stamp_ns``; its correction is held at
        most ``hold_ns`` (the observer's hold)."""
        y = np.asarray(y, dtype=float)
        if self._anchor_ns is None:
            self._w = y.copy()
        else:
            interval = ns_to_seconds(stamp_ns - self._anchor_ns)
            self._w, self._v, _ = self._motion(stamp_ns)
            self.score.add(stamp_ns, float(np.linalg.norm(y - self._w)))
            rate = min(self.rate, HOLD_MAX_RATE_PER_INTERVAL / interval)
            slope = (y - self._y) / interval  # the measured velocity (feedforward: no lag on ramps)
            if self.slope_rate > 0.0 and self._slope is not None:
                # its noise is the sample noise / interval: low-passed over 1 / slope_rate [s]
                slope = self._slope + min(self.slope_rate * interval, 1.0) * (slope - self._slope)
            self._slope = slope
            self._a = rate * rate * (y - self._w) + 2.0 * rate * (slope - self._v)
            if self.max_acceleration > 0.0:
                self._a = np.clip(self._a, -self.max_acceleration, self.max_acceleration)
        self._y = y
        self._anchor_ns = stamp_ns
        self._hold_ns = hold_ns

    def _motion(self, t_ns: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        assert self._anchor_ns is not None, 'HoldFollower before its first sample'
        dt = ns_to_seconds(max(t_ns - self._anchor_ns, 0))
        held = min(dt, ns_to_seconds(self._hold_ns))
        velocity = self._v + self._a * held
        position = self._w + self._v * held + 0.5 * self._a * held * held + velocity * (dt - held)
        return position, velocity, (self._a if dt < held or dt == 0.0 else np.zeros(3))

    def joint_reference_at(self, t_ns: int) -> tuple[Motion, Motion]:
        """((theta, dtheta, ddtheta), (y, dy/dt, d2y/dt2)) of the followed point at t_ns; raises
        ``KinematicsError`` outside the workspace."""
        position, velocity, acceleration = self._motion(t_ns)
        cartesian = (
            tuple(position.tolist()),
            tuple(velocity.tolist()),
            tuple(acceleration.tolist()),
        )
        return joint_motion(*cartesian, self.phantom), cartesian


def blend_motion(hold: Motion, model: Motion, sigma: tuple[float, float, float]) -> Motion:
    """h + sigma (m - h) with its exact first two time derivatives, for the engagement blend from
    the hold follower's joint motion h to the model's m; ``sigma`` = (s, ds/dt, d2s/dt2)."""
    s, ds, dds = sigma
    (h0, h1, h2), (m0, m1, m2) = hold, model
    out = []
    for k in range(3):
        d0 = m0[k] - h0[k]
        d1 = m1[k] - h1[k]
        d2 = m2[k] - h2[k]
        out.append((h0[k] + s * d0, h1[k] + s * d1 + ds * d0, h2[k] + s * d2 + 2.0 * ds * d1 + dds * d0))
    position, velocity, acceleration = (tuple(row[i] for row in out) for i in range(3))
    return position, velocity, acceleration  # type: ignore[return-value]


__all__ = [
    'HOLD_MAX_RATE_PER_INTERVAL',
    'SCORE_TIME_CONSTANT',
    'HoldFollower',
    'PredictionScore',
    'blend_motion',
]
