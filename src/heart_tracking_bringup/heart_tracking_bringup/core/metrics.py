"""Scores of one recorded run: tracking error, torque effort, estimator error (numpy/scipy only).

Tracking error is scored at the heart sample times (the paper's Figs. 3 and 5 plot the error at
the 257 Hz data rate) against a *reference*: the noise-free truth (``/heart/poi_truth``) when the
heart data have one (synthetic bags), else the measured POI itself (``/heart/poi``: a recording has
no noise-free truth, so its figures include the sensor noise). ``scoring_reference`` makes that
choice and names it (``SCORED_AGAINST_TRUTH`` | ``SCORED_AGAINST_MEASURED``); every table and
report says which it was. The robot tip at a sample time t is p(theta(t)) with theta(t) the
cubic Hermite interpolant of the recorded joint states (positions and velocities at the control
steps, so the interpolant is C1 and exact for cubic motion), mapped through the forward
kinematics of eq. (9); the error is e(t) = p(theta(t)) - y_ref(t) and its 3-D norm |e(t)| is
reported in millimetres, RMS and peak, over the whole run and after a transient (2 s default).

Torque effort is the dynamic torque tau - N(theta) (the part not spent holding the links against
gravity, eq. 6) of the commanded torques at the control steps: RMS norm and RMS per joint, and
the peak |tau| per joint against the continuous limits of the motors (0.38 / 0.32 / 0.32 N m).

Estimator error compares each once-per-cycle estimate stamped t_b with the true instantaneous
frequencies at t_b (``/heart/frequencies_truth``), in rad/s, each frequency on its own (a NaN
w_r does not hide a good w_c). No breathing is w_r = 0 on both sides (bags/README.md): an
estimate reporting "absent" (w_r = 0) is counted (``absent_w_r``) and scored against the truth,
so it is right during apnoea and wrong by the true w_r when the heart does breathe.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from scipy.interpolate import CubicHermiteSpline

from robot_sim_pkg.core.kinematics import forward_kinematics_rows
from robot_sim_pkg.core.phantom_model import DEFAULT_PARAMS, PhantomParams, gravity_vector_rows

M_TO_MM = 1e3

#: What a tracking error was scored against (``scoring_reference``).
SCORED_AGAINST_TRUTH = 'truth'
SCORED_AGAINST_MEASURED = 'measured POI'
SCORED_AGAINST_TEXT = {
    SCORED_AGAINST_TRUTH: 'scored against the noise-free heart truth (/heart/poi_truth) at its samples',
    SCORED_AGAINST_MEASURED: (
        'scored against the measured POI (/heart/poi) at its samples: the recording has no '
        'noise-free truth, so the figures include the sensor noise'
    ),
}


@dataclass(frozen=True)
class MetricsParams:
    """How a run is scored.

    Attributes:
        transient_s: time from the start of the run after which the "after transient" figures
            are taken [s] (2 s: the regulator's observer and the first estimates settle).
        robot: PHANToM parameters for forward kinematics and gravity N(theta).
    """

    transient_s: float = 2.0
    robot: PhantomParams = DEFAULT_PARAMS

    def __post_init__(self) -> None:
        if not (math.isfinite(self.transient_s) and self.transient_s >= 0.0):
            raise ValueError(f'MetricsParams.transient_s must be >= 0 s, got {self.transient_s!r}')
        if not isinstance(self.robot, PhantomParams):
            raise ValueError(f'MetricsParams.robot must be a PhantomParams, got {type(self.robot).__name__}')


def hermite_interpolate(
    t_knots: np.ndarray, x: np.ndarray, dx: np.ndarray, t_query: np.ndarray
) -> np.ndarray:
    """Piecewise cubic Hermite interpolant of samples ``x`` (n, d) with derivatives ``dx`` (n, d)
    (``scipy.interpolate.CubicHermiteSpline``).

    ``t_knots`` (n,) strictly increasing [s]; ``t_query`` (m,) inside [t_knots[0], t_knots[-1]].
    """
    t_knots = np.asarray(t_knots, dtype=float)
    x = np.asarray(x, dtype=float).reshape(t_knots.size, -1)
    dx = np.asarray(dx, dtype=float).reshape(t_knots.size, -1)
    t_query = np.asarray(t_query, dtype=float)
    if t_knots.size < 2:
        raise ValueError(f'hermite_interpolate needs at least 2 knots, got {t_knots.size}')
    if np.any(np.diff(t_knots) <= 0.0):
        raise ValueError('hermite_interpolate: knot times must be strictly increasing')
    if t_query.size and (t_query.min() < t_knots[0] or t_query.max() > t_knots[-1]):
        raise ValueError(
            f'hermite_interpolate: query times [{t_query.min()}, {t_query.max()}] s outside the knots '
            f'[{t_knots[0]}, {t_knots[-1]}] s'
        )
    return CubicHermiteSpline(t_knots, x, dx, axis=0, extrapolate=False)(t_query)


def scoring_reference(
    truth_t: np.ndarray, truth_p: np.ndarray, measured_t: np.ndarray, measured_p: np.ndarray
) -> tuple[np.ndarray, np.ndarray, str]:
    """(times [s], positions [m], label): the truth if there is any, else the measured POI.

    ``label`` is ``SCORED_AGAINST_TRUTH`` or ``SCORED_AGAINST_MEASURED``; ``SCORED_AGAINST_TEXT``
    has the sentence a report prints for it.
    """
    truth_t = np.asarray(truth_t, dtype=float).reshape(-1)
    if truth_t.size:
        return truth_t, np.asarray(truth_p, dtype=float).reshape(-1, 3), SCORED_AGAINST_TRUTH
    measured_t = np.asarray(measured_t, dtype=float).reshape(-1)
    return measured_t, np.asarray(measured_p, dtype=float).reshape(-1, 3), SCORED_AGAINST_MEASURED


@dataclass(frozen=True)
class TrackingScore:
    """3-D tracking error at the truth sample times.

    Attributes:
        times: scored truth sample times [s] (n,).
        error: p(theta(t)) - y_truth(t) [m] (n, 3).
        rms_mm, peak_mm: RMS and peak of |e| over the whole run [mm].
        rms_after_mm, peak_after_mm: the same for t >= transient_s [mm] (NaN if no sample).
    """

    times: np.ndarray
    error: np.ndarray
    rms_mm: float
    peak_mm: float
    rms_after_mm: float
    peak_after_mm: float


def _rms(values: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(values)))) if values.size else math.nan


def _peak(values: np.ndarray) -> float:
    return float(np.max(np.abs(values))) if values.size else math.nan


def tracking_score(
    t_joint: np.ndarray,
    theta: np.ndarray,
    dtheta: np.ndarray,
    t_truth: np.ndarray,
    y_truth: np.ndarray,
    params: MetricsParams = MetricsParams(),
) -> TrackingScore:
    """Score the tip against the reference (the truth, or the measured POI of a recording: see
    ``scoring_reference``) at its sample times covered by the joint states.

    ``t_joint`` (n,) [s] with ``theta``, ``dtheta`` (n, 3) [rad, rad/s]; ``t_truth`` (m,) [s] with
    ``y_truth`` (m, 3) [m]. Truth samples outside [t_joint[0], t_joint[-1]] are not scored. The transient is
    measured from the first truth sample (t = 0 in lockstep, a wall-clock stamp in wall-clock runs).
    """
    t_joint = np.asarray(t_joint, dtype=float)
    t_truth = np.asarray(t_truth, dtype=float)
    y_truth = np.asarray(y_truth, dtype=float).reshape(-1, 3)
    if t_joint.size < 2:
        raise ValueError(f'tracking_score: need at least 2 joint states, got {t_joint.size}')
    inside = (t_truth >= t_joint[0]) & (t_truth <= t_joint[-1])
    times = t_truth[inside]
    theta_at = hermite_interpolate(t_joint, theta, dtheta, times)
    error = forward_kinematics_rows(theta_at, params.robot) - y_truth[inside]
    norm_mm = np.linalg.norm(error, axis=1) * M_TO_MM
    after = norm_mm[times >= t_truth[0] + params.transient_s] if t_truth.size else norm_mm[:0]
    return TrackingScore(
        times=times,
        error=error,
        rms_mm=_rms(norm_mm),
        peak_mm=_peak(norm_mm),
        rms_after_mm=_rms(after),
        peak_after_mm=_peak(after),
    )


@dataclass(frozen=True)
class EffortScore:
    """Torque effort of the commanded torques.

    Attributes:
        dynamic_rms: RMS of |tau - N(theta)| over the steps [N m].
        dynamic_rms_per_joint: RMS of tau_i - N_i(theta) per joint [N m] (3,).
        peak_per_joint: max |tau_i| per joint [N m] (3,).
        rms_per_joint: RMS of tau_i per joint [N m] (3,) (to compare with the continuous limits).
        continuous_limit: continuous torque limit per joint [N m] (3,).
        over_continuous_fraction: share of steps where some |tau_i| exceeds its continuous limit.
    """

    dynamic_rms: float
    dynamic_rms_per_joint: np.ndarray
    peak_per_joint: np.ndarray
    rms_per_joint: np.ndarray
    continuous_limit: np.ndarray
    over_continuous_fraction: float


def effort_score(theta: np.ndarray, tau: np.ndarray, robot: PhantomParams = DEFAULT_PARAMS) -> EffortScore:
    """``theta`` (n, 3) [rad] at the control steps and the torques ``tau`` (n, 3) [N m] commanded there."""
    theta = np.asarray(theta, dtype=float).reshape(-1, 3)
    tau = np.asarray(tau, dtype=float).reshape(-1, 3)
    if theta.shape != tau.shape:
        raise ValueError(f'effort_score: {theta.shape[0]} joint states but {tau.shape[0]} torques')
    if tau.shape[0] == 0:
        raise ValueError('effort_score: no torques to score')
    gravity = gravity_vector_rows(theta, robot)
    dynamic = tau - gravity
    limit = np.array(robot.torque_continuous)
    return EffortScore(
        dynamic_rms=float(np.sqrt(np.mean(np.sum(dynamic**2, axis=1)))),
        dynamic_rms_per_joint=np.sqrt(np.mean(dynamic**2, axis=0)),
        peak_per_joint=np.max(np.abs(tau), axis=0),
        rms_per_joint=np.sqrt(np.mean(tau**2, axis=0)),
        continuous_limit=limit,
        over_continuous_fraction=float(np.mean(np.any(np.abs(tau) > limit, axis=1))),
    )


@dataclass(frozen=True)
class EstimatorScore:
    """Frequency estimates against the true instantaneous frequencies at their boundaries.

    Attributes:
        stamps: boundary times t_b of the scored estimates [s] (n,).
        error: estimate - truth, columns (w_r, w_c) [rad/s] (n, 2).
        rms_w_r, rms_w_c: RMS errors over the estimates where that frequency is finite [rad/s]
            (NaN if none).
        max_w_c: peak |w_c error| [rad/s].
        count: estimates with both frequencies finite; unavailable: estimates with a non-finite
            frequency (that frequency is not scored).
        absent_w_r: estimates reporting no breathing (w_r = 0; scored against the truth).
        scored_w_r, scored_w_c: estimates scored per frequency.
    """

    stamps: np.ndarray
    error: np.ndarray
    rms_w_r: float
    rms_w_c: float
    max_w_c: float
    count: int
    unavailable: int
    absent_w_r: int = 0
    scored_w_r: int = 0
    scored_w_c: int = 0


def estimator_score(
    t_estimate: np.ndarray, w_estimate: np.ndarray, t_truth: np.ndarray, w_truth: np.ndarray
) -> EstimatorScore:
    """``w_estimate`` (n, 2) at ``t_estimate`` (n,) [s] vs ``w_truth`` (m, 2) at ``t_truth`` (m,).

    The truth at t_b is the truth sample nearest to t_b (the truth is given per heart sample).
    """
    t_estimate = np.asarray(t_estimate, dtype=float)
    w_estimate = np.asarray(w_estimate, dtype=float).reshape(-1, 2)
    t_truth = np.asarray(t_truth, dtype=float)
    w_truth = np.asarray(w_truth, dtype=float).reshape(-1, 2)
    if t_truth.size == 0 or t_estimate.size == 0:
        empty = np.zeros((0, 2))
        return EstimatorScore(
            np.zeros(0),
            empty,
            math.nan,
            math.nan,
            math.nan,
            0,
            int(t_estimate.size),
            absent_w_r=int(np.sum(w_estimate[:, 0] == 0.0)),
        )
    j = (
        np.clip(np.searchsorted(t_truth, t_estimate), 1, t_truth.size - 1)
        if t_truth.size > 1
        else np.zeros(t_estimate.size, dtype=int)
    )
    if t_truth.size > 1:
        j = np.where(np.abs(t_truth[j - 1] - t_estimate) <= np.abs(t_truth[j] - t_estimate), j - 1, j)
    finite = np.isfinite(w_estimate)
    both = np.all(finite, axis=1)
    error = w_estimate[both] - w_truth[j[both]]
    err_r = w_estimate[finite[:, 0], 0] - w_truth[j[finite[:, 0]], 0]
    err_c = w_estimate[finite[:, 1], 1] - w_truth[j[finite[:, 1]], 1]
    return EstimatorScore(
        stamps=t_estimate[both],
        error=error,
        rms_w_r=_rms(err_r),
        rms_w_c=_rms(err_c),
        max_w_c=_peak(err_c),
        count=int(both.sum()),
        unavailable=int((~both).sum()),
        absent_w_r=int(np.sum(w_estimate[:, 0] == 0.0)),
        scored_w_r=int(err_r.size),
        scored_w_c=int(err_c.size),
    )


def amplitude_spectrum(t: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One-sided amplitude spectrum of uniformly sampled ``y`` (n, d) at times ``t`` (n,) [s].

    Returns (omega [rad/s] (n//2+1,), amplitude (n//2+1, d)) with a Hann window, amplitude
    corrected so a sinusoid of amplitude A shows a peak of about A (the paper's Fig. 2).
    """
    t = np.asarray(t, dtype=float)
    y = np.asarray(y, dtype=float).reshape(t.size, -1)
    if t.size < 4:
        raise ValueError(f'amplitude_spectrum needs at least 4 samples, got {t.size}')
    dt = float(np.median(np.diff(t)))
    window = np.hanning(t.size)[:, None]
    spectrum = np.fft.rfft((y - y.mean(axis=0)) * window, axis=0)
    amplitude = 2.0 * np.abs(spectrum) / window.sum()
    omega = 2.0 * math.pi * np.fft.rfftfreq(t.size, dt)
    return omega, amplitude
