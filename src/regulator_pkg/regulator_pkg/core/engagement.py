"""Before the regulator engages (engagement 'data', issue 9): what the robot follows, and the
blend that hands it over to the model.

* ``HoldFollower``: a damped follower of the measured POI, a critically damped second-order
  low-pass of natural frequency d = ``hold_decay_rate``, sampled (``follower_gains``: its error
  decays as a double pole exp(-d T) per sensor interval T, stable at any rate): the robot stays
  with the heart and is never asked for more than a smoothed copy of what was measured, with
  continuous velocity (no torque steps). The measured velocity it feeds forward
  (the difference of two samples) is low-passed (``hold_slope_decay_rate``: its noise is the
  sample noise over the interval) and its acceleration limited (``hold_max_acceleration``), so
  sensor noise does not reach the torque (issue 9: 0.81 -> 0.26 N m peaks on the benchmark).
  With a slow sensor (``hold_extrapolation_max_rate``, 80 Hz) each sample instead starts a
  quintic blend, over about one interval, from the follower's motion to the line
  through the sample with ``hold_extrapolation_gain`` x the measured slope (the prediction the
  error is scored on, one interval later, is then that line's).
* ``blend_motion``: at engagement the joint reference goes from the follower's to the model's
  along a quintic over ``engagement_blend_duration`` (both keep running), exact derivatives.
"""

from __future__ import annotations

from collections import deque
import math

import numpy as np

from robot_sim_pkg.core.kinematics import joint_motion
from robot_sim_pkg.core.phantom_model import PhantomParams
from tracking_common_pkg.core.timing import ns_to_seconds
from tracking_common_pkg.core.types import FloatTriple

from .quintic_ramp import quintic_ramp

RIDGE = 0.01
#: The blend's acceleration is (2 sigma'(u) + u sigma''(u)) D1 / tau + sigma''(u) D0 / tau^2 (u = h /
#: tau in [0, 1]); the largest |sigma''| is 10 / sqrt(3), the largest |2 sigma' + u sigma''| 4.6218
#: (numerically, on a 2e5-point grid; 2 max sigma' = 3.75 alone would miss the D1 h term).
QUINTIC_MAX_CURVATURE = 10.0 / math.sqrt(3.0)
QUINTIC_MAX_SLOPE_TERM = 4.6218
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


def follower_gains(rate: float, interval: float) -> tuple[float, float]:
    """Gains (k_p [1/s^2], k_v [1/s]) of the follower's held acceleration a = k_p (y - w) +
    k_v (slope - w') for natural frequency ``rate`` d [1/s] and sensor interval ``interval`` T [s].

    With a held over T the error (w - y, (w' - slope) T) of a ramp y maps, sample to sample, by
    [[1 - k_p T^2 / 2, 1 - k_v T / 2], [-k_p T^2, 1 - k_v T]]; k_p T^2 = (1 - p)^2 and
    k_v T = (1 - p)(3 + p) / 2 put both its eigenvalues at p = exp(-d T), the decay of the
    continuous critically damped follower over one interval: stable and without ringing at any
    d T, and for d T -> 0 the continuous law w'' = d^2 (y - w) + 2 d (slope - w') (k_p = d^2,
    k_v = 2 d to first order). Holding the continuous gains instead is marginally stable at
    d T = 1 (eigenvalues 0.5 and -1) and unstable beyond, which capped d at 0.5 / T before issue
    9's fifth session."""
    pole = math.exp(-rate * interval)
    one_minus = 1.0 - pole
    return one_minus * one_minus / (interval * interval), one_minus * (3.0 + pole) / (2.0 * interval)


#: The POI follower holds a sample's acceleration at most this many sensor intervals (the longest
#: of the last GAP_WINDOW: stamps jittering by +-50 % and a sample a control period late are not a
#: gap), then brakes.
GAP_INTERVALS = 2.0
GAP_WINDOW = 8


class HoldFollower:
    """The POI followed through a critically damped second-order low-pass of natural frequency
    ``rate`` [1/s] (Cartesian), sampled: the acceleration a = k_p (y_s - w) + k_v (slope - w') of
    each sample held until the next (at most the observer's hold and GAP_INTERVALS of the recent
    intervals: in a gap in the data it then brakes to rest at ``max_acceleration``), with
    ``follower_gains`` (its error decays as exp(-rate T) per interval at any sensor interval T).
    Position and velocity are continuous, so the torque has no steps."""

    def __init__(
        self,
        rate: float,
        phantom: PhantomParams,
        slope_rate: float = 0.0,
        max_acceleration: float = 0.0,
        extrapolation_gain: float = 0.0,
        extrapolation_max_rate: float = 0.0,
    ) -> None:
        self.rate = rate
        self.phantom = phantom
        self.slope_rate = slope_rate
        self.max_acceleration = max_acceleration
        self.extrapolation_gain = extrapolation_gain
        #: sensors slower than this [Hz] get the extrapolating blend (0 or a zero gain: never)
        self._extrapolation_interval = (
            1.0 / extrapolation_max_rate
            if extrapolation_max_rate > 0.0 and extrapolation_gain > 0.0
            else math.inf
        )
        # The state as float triples (three numbers: numpy's per-call overhead would dominate).
        self._slope: FloatTriple | None = None
        self._w: FloatTriple = (0.0, 0.0, 0.0)
        self._v: FloatTriple = (0.0, 0.0, 0.0)
        self._acc: FloatTriple = (0.0, 0.0, 0.0)
        self._y: FloatTriple = (0.0, 0.0, 0.0)
        self._anchor_ns: int | None = None
        self._hold_ns = 0
        #: the recent sensor intervals [s]: the held acceleration brakes GAP_INTERVALS x the
        #: longest of them after its sample (a gap), not after a jittery short one
        self._intervals: deque[float] = deque(maxlen=GAP_WINDOW)
        self._gap_after_s = math.inf
        #: extrapolating blend: (D0, D1, tau) of w + v h + sigma(h / tau) (D0 + D1 h), or None
        self._blend: tuple[FloatTriple, FloatTriple, float] | None = None
        #: samples that started an extrapolating blend
        self.extrapolated_samples = 0
        #: how well the follower predicted each sample (``PredictionScore``)
        self.score = PredictionScore(SCORE_TIME_CONSTANT)

    @property
    def _a(self) -> np.ndarray:
        """The held acceleration [m/s^2] as an array."""
        return np.array(self._acc)

    def feed(self, stamp_ns: int, y: np.ndarray, hold_ns: int) -> None:
        """One usable sample (finite, in the workspace) at ``stamp_ns``; its correction is held at
        most ``hold_ns`` (the observer's hold)."""
        y1, y2, y3 = np.asarray(y, dtype=float).tolist()
        if self._anchor_ns is not None:
            interval = ns_to_seconds(stamp_ns - self._anchor_ns)
            self._w, self._v, _ = self._motion(stamp_ns)
            self._intervals.append(interval)
            self._gap_after_s = GAP_INTERVALS * max(self._intervals)
            w1, w2, w3 = self._w
            miss = np.array((y1 - w1, y2 - w2, y3 - w3))
            self.score.add(stamp_ns, math.sqrt(miss.dot(miss)))  # = np.linalg.norm
            p1, p2, p3 = self._y
            # the measured velocity (feedforward: no lag on ramps)
            s1, s2, s3 = (y1 - p1) / interval, (y2 - p2) / interval, (y3 - p3) / interval
            if self.slope_rate > 0.0 and self._slope is not None:
                # its noise is the sample noise / interval: low-passed over 1 / slope_rate [s]
                f = min(self.slope_rate * interval, 1.0)
                o1, o2, o3 = self._slope
                s1, s2, s3 = o1 + f * (s1 - o1), o2 + f * (s2 - o2), o3 + f * (s3 - o3)
            self._slope = (s1, s2, s3)
            if interval > self._extrapolation_interval:
                self._start_blend(interval, (y1, y2, y3), self._slope)
            else:
                self._start_low_pass(interval, (y1, y2, y3), self._slope)
        else:
            self._w = (y1, y2, y3)
        self._y = (y1, y2, y3)
        self._anchor_ns = stamp_ns
        self._hold_ns = hold_ns

    def _start_low_pass(self, interval: float, y: FloatTriple, slope: FloatTriple) -> None:
        """The acceleration held from the sample: a = k_p (y - w) + k_v (slope - w')
        (``follower_gains``), element by element as on arrays, clipped at the limit."""
        k_p, k_v = follower_gains(self.rate, interval)
        (y1, y2, y3), (s1, s2, s3) = y, slope
        (w1, w2, w3), (v1, v2, v3) = self._w, self._v
        a1 = k_p * (y1 - w1) + k_v * (s1 - v1)
        a2 = k_p * (y2 - w2) + k_v * (s2 - v2)
        a3 = k_p * (y3 - w3) + k_v * (s3 - v3)
        limit = self.max_acceleration
        if limit > 0.0:  # = np.clip
            a1, a2, a3 = (
                min(max(a1, -limit), limit),
                min(max(a2, -limit), limit),
                min(max(a3, -limit), limit),
            )
        self._blend = None
        self._acc = (a1, a2, a3)

    def _start_blend(self, interval: float, y: FloatTriple, slope: FloatTriple) -> None:
        """From the follower's motion (w, v) at the sample to the line y + g slope h: the
        difference D0 + D1 h blended in along a quintic over tau >= ``interval``, lengthened so that
        the blend's acceleration 2 sigma' D1 + sigma'' (D0 + D1 h) (a bound) stays within the limit."""
        g = self.extrapolation_gain
        (w1, w2, w3), (v1, v2, v3) = self._w, self._v
        d0 = (y[0] - w1, y[1] - w2, y[2] - w3)
        d1 = (g * slope[0] - v1, g * slope[1] - v2, g * slope[2] - v3)
        tau = interval
        limit = self.max_acceleration
        if limit > 0.0:
            big0 = max(abs(d0[0]), abs(d0[1]), abs(d0[2])) * QUINTIC_MAX_CURVATURE
            big1 = max(abs(d1[0]), abs(d1[1]), abs(d1[2])) * QUINTIC_MAX_SLOPE_TERM
            # smallest tau with big0 / tau^2 + big1 / tau <= limit
            tau = max(tau, (big1 + math.sqrt(big1 * big1 + 4.0 * limit * big0)) / (2.0 * limit))
        self._blend = (d0, d1, tau)
        self._acc = (0.0, 0.0, 0.0)
        self.extrapolated_samples += 1

    def _blend_motion(self, dt: float) -> Motion:
        assert self._blend is not None
        (d01, d02, d03), (d11, d12, d13), tau = self._blend
        (w1, w2, w3), (v1, v2, v3) = self._w, self._v
        s, ds, dds = quintic_ramp(dt / tau)
        ds, dds = ds / tau, dds / (tau * tau)
        e1, e2, e3 = d01 + d11 * dt, d02 + d12 * dt, d03 + d13 * dt
        position = (w1 + v1 * dt + s * e1, w2 + v2 * dt + s * e2, w3 + v3 * dt + s * e3)
        velocity = (v1 + s * d11 + ds * e1, v2 + s * d12 + ds * e2, v3 + s * d13 + ds * e3)
        two_ds = 2.0 * ds
        acceleration = (two_ds * d11 + dds * e1, two_ds * d12 + dds * e2, two_ds * d13 + dds * e3)
        return position, velocity, acceleration

    def _motion(self, t_ns: int) -> Motion:
        assert self._anchor_ns is not None, 'HoldFollower before its first sample'
        dt = ns_to_seconds(max(t_ns - self._anchor_ns, 0))
        if self._blend is not None:
            return self._blend_motion(dt)
        # The acceleration is designed to be held one sensor interval (``follower_gains``): it is
        # held at most GAP_INTERVALS x the longest recent one (the next sample comes up to a
        # control period late, stamps jitter) and the observer's hold; past that (a gap in the data) the
        # follower brakes to rest, at most at its acceleration limit per axis (or within 1 / rate
        # without one). Held on for the observer's 20 ms hold, the acceleration took the follower
        # from 93 to 350 mm/s and 23 mm off the last sample in a 77 ms gap at 257 Hz, coasting on
        # at 350 mm/s (measured, 2026-12-24).
        held = min(dt, ns_to_seconds(self._hold_ns), self._gap_after_s)
        (w1, w2, w3), (v1, v2, v3), acc = self._w, self._v, self._acc
        a1, a2, a3 = acc
        u = (v1 + a1 * held, v2 + a2 * held, v3 + a3 * held)
        start = (
            w1 + v1 * held + 0.5 * a1 * held * held,
            w2 + v2 * held + 0.5 * a2 * held * held,
            w3 + v3 * held + 0.5 * a3 * held * held,
        )
        coast = dt - held
        if coast <= 0.0:  # within the hold (the acceleration fed forward only at the sample itself)
            return start, u, (acc if dt < held or dt == 0.0 else (0.0, 0.0, 0.0))
        position, velocity, acceleration = [], [], []
        for x0, u_i in zip(start, u, strict=True):
            brake = self.max_acceleration if self.max_acceleration > 0.0 else abs(u_i) * self.rate
            stop = abs(u_i) / brake if brake > 0.0 else 0.0
            s = min(coast, stop)
            braking = math.copysign(brake, u_i)  # the deceleration, against the motion
            position.append(x0 + u_i * s - 0.5 * braking * s * s)
            velocity.append(u_i - braking * s if coast < stop else 0.0)
            acceleration.append(-braking if coast < stop else 0.0)
        return tuple(position), tuple(velocity), tuple(acceleration)  # type: ignore[return-value]

    def joint_reference_at(self, t_ns: int) -> tuple[Motion, Motion]:
        """((theta, dtheta, ddtheta), (y, dy/dt, d2y/dt2)) of the followed point at t_ns; raises
        ``KinematicsError`` outside the workspace."""
        cartesian = self._motion(t_ns)
        return joint_motion(*cartesian, self.phantom), cartesian


def blend_motion(hold: Motion, model: Motion, sigma: tuple[float, float, float]) -> Motion:
    """h + sigma (m - h) with its exact first two time derivatives, for the engagement blend from
    the hold follower's joint motion h to the model's m; ``sigma`` = (s, ds/dt, d2s/dt2)."""
    s, ds, dds = sigma
    ((p1, p2, p3), (v1, v2, v3), (a1, a2, a3)), ((q1, q2, q3), (w1, w2, w3), (b1, b2, b3)) = hold, model
    d1, d2, d3 = q1 - p1, q2 - p2, q3 - p3  # m - h, per derivative
    e1, e2, e3 = w1 - v1, w2 - v2, w3 - v3
    f1, f2, f3 = b1 - a1, b2 - a2, b3 - a3
    return (
        (p1 + s * d1, p2 + s * d2, p3 + s * d3),
        (v1 + s * e1 + ds * d1, v2 + s * e2 + ds * d2, v3 + s * e3 + ds * d3),
        (
            a1 + s * f1 + 2.0 * ds * e1 + dds * d1,
            a2 + s * f2 + 2.0 * ds * e2 + dds * d2,
            a3 + s * f3 + 2.0 * ds * e3 + dds * d3,
        ),
    )


__all__ = [
    'SCORE_TIME_CONSTANT',
    'HoldFollower',
    'PredictionScore',
    'blend_motion',
    'follower_gains',
]
