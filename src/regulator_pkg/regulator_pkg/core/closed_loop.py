"""A minimal lockstep closed loop (no ROS) for the regulator's tests and benchmark.

It feeds a controller core exactly what ``ControllerInputSync`` hands it in lockstep (heart
samples with stamp <= t_k in stamp order, then estimates due at t_k in boundary order; see
docs/architecture.md, "Time") and steps a plant with the answers. The project's full offline
loop is ``heart_tracking_bringup.core.offline_loop``; this one only exists so the regulator can be
checked on its own.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from robot_sim_pkg.core.kinematics import forward_kinematics
from tracking_common_pkg.core.timing import EstimateSchedule, step_stamp_ns
from tracking_common_pkg.core.types import FrequencyEstimate, HeartSamples, StepInputs


@dataclass(frozen=True)
class LoopResult:
    """Trajectories of one run, per control step k (t_k = stamps_ns[k]).

    Attributes:
        stamps_ns: (K,) int64 [ns].
        theta, dtheta: (K, 3) joint state at t_k [rad, rad/s].
        tip: (K, 3) p(theta_k) [m].
        tau: (K, 3) commanded torque [N m].
        reference: (K, 3) the controller's POI estimate at t_k [m].
        step_time_s: (K,) wall time of each controller step [s].
    """

    stamps_ns: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    tip: np.ndarray
    tau: np.ndarray
    reference: np.ndarray
    step_time_s: np.ndarray

    def tip_at(self, stamps_ns: np.ndarray) -> np.ndarray:
        """p(theta) linearly interpolated at ``stamps_ns`` (within the run) [m]."""
        t = self.stamps_ns.astype(float)
        return np.column_stack([np.interp(stamps_ns.astype(float), t, self.tip[:, i]) for i in range(3)])


EstimateSource = Callable[[int, HeartSamples], FrequencyEstimate]


def run_closed_loop(
    controller,
    plant,
    stamps_ns: np.ndarray,
    positions: np.ndarray,
    duration_s: float,
    control_rate: float,
    schedule: EstimateSchedule,
    estimate_for: EstimateSource | None,
    timer: Callable[[], float] | None = None,
) -> LoopResult:
    """Run K = round(duration * rate) lockstep steps of ``controller`` (``step(StepInputs)``) on
    ``plant`` (``state``, ``step(tau)``).

    ``estimate_for(boundary_ns, samples_up_to_boundary)`` returns the estimate of boundary t_b; it is
    called once per boundary n >= 1 with t_b <= last sample stamp, and applied at the first step
    with t_k >= t_b + latency. ``timer`` (e.g. ``time.perf_counter``) times each controller step.
    """
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    positions = np.asarray(positions, dtype=float).reshape(-1, 3)
    n_steps = int(round(duration_s * control_rate))
    last_ns = int(stamps_ns[-1])
    out_t = np.zeros(n_steps, dtype=np.int64)
    out = {name: np.zeros((n_steps, 3)) for name in ('theta', 'dtheta', 'tip', 'tau', 'reference')}
    times = np.zeros(n_steps)
    next_sample = 0
    next_boundary = 1
    for k in range(n_steps):
        t_ns = step_stamp_ns(k, control_rate)
        theta, dtheta = plant.state
        end = int(np.searchsorted(stamps_ns, t_ns, side='right'))
        heart = HeartSamples(stamps_ns[next_sample:end], positions[next_sample:end])
        next_sample = end
        estimates = []
        due = schedule.due_index(t_ns)
        while next_boundary <= due and schedule.boundary_ns(next_boundary) <= last_ns:
            b_ns = schedule.boundary_ns(next_boundary)
            if estimate_for is not None:
                upto = int(np.searchsorted(stamps_ns, b_ns, side='right'))
                estimates.append(estimate_for(b_ns, HeartSamples(stamps_ns[:upto], positions[:upto])))
            next_boundary += 1
        inputs = StepInputs(
            stamp_ns=t_ns,
            theta=theta,
            dtheta=dtheta,
            heart=heart,
            estimates=tuple(estimates),
            end_of_data_ns=None,
        )
        start = timer() if timer is not None else 0.0
        result = controller.step(inputs)
        if timer is not None:
            times[k] = timer() - start
        out_t[k] = t_ns
        out['theta'][k] = theta
        out['dtheta'][k] = dtheta
        out['tip'][k] = forward_kinematics(theta, plant.phantom)
        out['tau'][k] = result.tau
        out['reference'][k] = result.reference
        plant.step(result.tau)
    return LoopResult(out_t, out['theta'], out['dtheta'], out['tip'], out['tau'], out['reference'], times)


def rms_error_mm(
    result: LoopResult, stamps_ns: np.ndarray, truth: np.ndarray, transient_s: float = 2.0
) -> float:
    """3-D RMS of p(theta) - y_true at the heart sample times after ``transient_s`` [mm]."""
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    keep = (stamps_ns >= int(round(transient_s * 1e9))) & (stamps_ns <= result.stamps_ns[-1])
    err = result.tip_at(stamps_ns[keep]) - truth[keep]
    return float(np.sqrt(np.mean(np.sum(err * err, axis=1)))) * 1e3


__all__ = ['LoopResult', 'rms_error_mm', 'run_closed_loop']
