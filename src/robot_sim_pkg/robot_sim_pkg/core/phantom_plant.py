"""The simulated PHANToM 1.5: eq. (6) integrated at a fixed control period with saturated torque.

``PhantomPlant`` is the one object every simulation uses: the ``robot_sim`` node, the controller
tests and the offline closed loop (``tracking_controller_pkg.core.lockstep_loop``).  Calling
``step(tau)`` with the same torques from the same initial state gives the same floats whoever
calls it, which is what makes the ROS graph reproducible offline to the last bit.

One step, from t_k to t_{k+1} = t_k + dt with dt = 1 / control_rate exactly (a float):

1. reject a torque that is not three finite numbers (``ValueError``; nothing is integrated);
2. saturate each joint at its peak limit (``PhantomParams.torque_peak``) when
   ``saturate_at_peak`` is set, and count the step if any joint was clipped;
3. integrate eqs. (7)-(8) over [t_k, t_{k+1}] with ``substeps`` RK4 steps of dt / substeps,
   the applied torque held constant (zero-order hold, as a digital controller's command is).

Step 3 is ``integrator.rk4_substeps(phantom_model.forward_dynamics_closed_form, ...)`` written
out in scalars and compiled (``robot_kernels.rk4``, behind ``rk4_phantom``): the same operations
in the same order, so the same bits (test_phantom_plant.py checks equality), at ~1 us a step.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from math import isfinite

import numpy as np

from tracking_common_pkg.core.parameter_fields import parameter
from tracking_common_pkg.core.timing import step_stamp_ns

from .phantom_model import PhantomParams, gravity_hold_torque
from .phantom_params import kernel_constants
from .robot_kernels import rk4, warm_up


@dataclass(frozen=True)
class PlantParams:
    """How the plant is stepped.

    Attributes:
        control_rate: command rate f [Hz]; one ``step`` lasts dt = 1 / f [s].
        substeps: RK4 steps per command period (>= 1); each lasts dt / substeps [s].
        saturate_at_peak: clip each joint torque at ``PhantomParams.torque_peak`` [N m].
    """

    control_rate: float = parameter(
        1000.0, 'Control rate f [Hz]; one step lasts 1/f s.', units='Hz', low=1.0, high=20000.0
    )
    substeps: int = parameter(2, 'RK4 substeps per control period.', low=1, high=1000)
    saturate_at_peak: bool = parameter(True, 'Clip joint torques at phantom.torque_peak [N m].')

    def __post_init__(self) -> None:
        rate = self.control_rate
        if (
            isinstance(rate, bool)
            or not isinstance(rate, (int, float))
            or not (math.isfinite(rate) and rate > 0.0)
        ):
            raise ValueError(f'PlantParams.control_rate must be a positive rate in Hz, got {rate!r}')
        object.__setattr__(self, 'control_rate', float(rate))
        substeps = self.substeps
        if isinstance(substeps, bool) or not isinstance(substeps, int) or not 1 <= substeps <= 1000:
            raise ValueError(f'PlantParams.substeps must be an integer in [1, 1000], got {substeps!r}')
        if not isinstance(self.saturate_at_peak, bool):
            raise ValueError(f'PlantParams.saturate_at_peak must be a bool, got {self.saturate_at_peak!r}')

    @property
    def dt(self) -> float:
        """Command period 1 / control_rate [s]."""
        return 1.0 / self.control_rate


def _vector3(name: str, value) -> np.ndarray:
    array = np.array(value, dtype=float).reshape(-1)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise ValueError(f'PhantomPlant: {name} must be three finite numbers, got {value!r}')
    return array


class PhantomPlant:
    """PHANToM 1.5 joint dynamics stepped at the control rate.

    Attributes:
        phantom: the robot's parameter set (the *plant's*; a controller may use another one).
        params: stepping parameters.
        dt: command period [s], exactly ``1.0 / params.control_rate``.
        counters: ``steps``, ``saturated_steps`` (steps with at least one joint clipped),
            ``saturated_joint_steps`` (clipped joints summed over steps), ``rejected_torques``
            (wrong shape or non-finite; never integrated), ``joint_limit_steps`` (steps ending
            outside [joint_lower, joint_upper]; the model has no hard stops, this only counts).
        last_applied: torque applied over the last step [N m] (zeros before the first step).
    """

    def __init__(
        self, phantom: PhantomParams, params: PlantParams, theta0=(0.0, 0.0, 0.0), dtheta0=(0.0, 0.0, 0.0)
    ) -> None:
        if not isinstance(phantom, PhantomParams):
            raise ValueError(f'PhantomPlant: phantom must be a PhantomParams, got {type(phantom).__name__}')
        if not isinstance(params, PlantParams):
            raise ValueError(f'PhantomPlant: params must be a PlantParams, got {type(params).__name__}')
        self.phantom = phantom
        self.params = params
        self.dt = 1.0 / params.control_rate
        self._substeps = params.substeps
        self._h = self.dt / params.substeps  # RK4 step [s], as rk4_phantom computes it
        self._saturate_at_peak = params.saturate_at_peak
        self._constants = kernel_constants(phantom)  # the compiled kernel's view of the robot
        self._peak = tuple(phantom.torque_peak)
        self._lower = tuple(phantom.joint_lower)
        self._upper = tuple(phantom.joint_upper)
        self._x = tuple(np.concatenate((_vector3('theta0', theta0), _vector3('dtheta0', dtheta0))).tolist())
        warm_up()  # the kernels compiled (or loaded) here, not in a step
        self._k = 0
        self._applied = (0.0, 0.0, 0.0)
        self.counters: dict[str, int] = {
            'steps': 0,
            'saturated_steps': 0,
            'saturated_joint_steps': 0,
            'rejected_torques': 0,
            'joint_limit_steps': 0,
        }

    @property
    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """(theta [rad], dtheta [rad/s]) at t_k, as fresh arrays."""
        x = self._x
        return np.array(x[:3]), np.array(x[3:])

    @property
    def state_tuple(self) -> tuple[float, float, float, float, float, float]:
        """(theta1, theta2, theta3, dtheta1, dtheta2, dtheta3) at t_k as Python floats (the same values)."""
        return self._x

    @property
    def last_applied(self) -> np.ndarray:
        """Torque applied over the last step [N m] (zeros before the first step), a fresh array."""
        return np.array(self._applied)

    @property
    def step_index(self) -> int:
        """k: the number of steps taken."""
        return self._k

    @property
    def time_ns(self) -> int:
        """t_k = round(k * 1e9 / control_rate) [ns] (the lockstep stamp of the current state)."""
        return step_stamp_ns(self._k, self.params.control_rate)

    @property
    def time(self) -> float:
        """t_k = k * dt [s]."""
        return self._k * self.dt

    def saturate(self, tau) -> tuple[np.ndarray, int]:
        """(applied torque (3,), number of clipped joints) for a finite torque (3,) [N m]."""
        applied, clipped = self._saturate([float(v) for v in tau])
        return np.array(applied), clipped

    def _saturate(self, tau: list[float]) -> tuple[list[float], int]:
        if not self.params.saturate_at_peak:
            return tau, 0
        applied = [min(max(v, -p), p) for v, p in zip(tau, self._peak)]
        return applied, sum(1 for v, a in zip(tau, applied) if v != a)

    def step(self, tau) -> np.ndarray:
        """Integrate [t_k, t_{k+1}] under ``tau`` (3,) [N m]; returns the torque actually applied.

        Raises:
            ValueError: ``tau`` is not three finite numbers (counted in ``rejected_torques``;
                the state does not change).
            FloatingPointError: the integration overflowed (the state does not change).
        """
        return np.array(self.step_values(np.asarray(tau, dtype=float).ravel().tolist()))

    def step_values(self, tau: list[float]) -> tuple[float, float, float]:
        """``step`` for a torque given as Python floats [N m]; returns the applied torque as floats
        (the offline loop's path: no arrays)."""
        if len(tau) != 3 or not (isfinite(tau[0]) and isfinite(tau[1]) and isfinite(tau[2])):
            self.counters['rejected_torques'] += 1
            raise ValueError(f'PhantomPlant.step: torque must be three finite numbers in N m, got {tau}')
        counters = self.counters
        if self._saturate_at_peak:
            t1, t2, t3 = tau
            p1, p2, p3 = self._peak
            u1 = min(max(t1, -p1), p1)  # _saturate, unrolled
            u2 = min(max(t2, -p2), p2)
            u3 = min(max(t3, -p3), p3)
            clipped = (t1 != u1) + (t2 != u2) + (t3 != u3)
            if clipped:
                counters['saturated_steps'] += 1
                counters['saturated_joint_steps'] += clipped
        else:
            u1, u2, u3 = tau
        q1, q2, q3, w1, w2, w3 = self._x
        x = rk4(q1, q2, q3, w1, w2, w3, u1, u2, u3, self._h, self._substeps, self._constants)
        q1, q2, q3, w1, w2, w3 = x
        if not (
            isfinite(q1) and isfinite(q2) and isfinite(q3) and isfinite(w1) and isfinite(w2) and isfinite(w3)
        ):
            raise FloatingPointError(
                f'PhantomPlant.step: the state became non-finite at step {self._k} under torque {[u1, u2, u3]}'
            )
        self._x = x
        self._applied = (u1, u2, u3)
        self._k += 1
        counters['steps'] += 1
        lo, hi = self._lower, self._upper
        if not (lo[0] <= q1 <= hi[0] and lo[1] <= q2 <= hi[1] and lo[2] <= q3 <= hi[2]):
            counters['joint_limit_steps'] += 1
        return u1, u2, u3


def rk4_phantom(x, tau, dt: float, substeps: int, phantom: PhantomParams) -> tuple[float, ...]:
    """x(t + dt) for x = [theta, dtheta] (6,) under constant ``tau`` (3,): ``substeps`` RK4 steps.

    Bit-identical to ``rk4_substeps(forward_dynamics_closed_form, t, x, tau, dt, substeps, phantom)``
    (the model is time invariant, so t does not enter); returns a tuple of six floats.
    """
    u1, u2, u3 = (float(v) for v in tau)
    q1, q2, q3, w1, w2, w3 = (float(v) for v in x)
    return rk4(q1, q2, q3, w1, w2, w3, u1, u2, u3, dt / substeps, substeps, kernel_constants(phantom))


def watchdog_hold_torque(
    theta: np.ndarray, dtheta: np.ndarray, phantom: PhantomParams, damping: float
) -> np.ndarray:
    """The stale-command fallback: gravity compensation plus joint damping, within peak limits [N m].

    tau = N(theta) - damping * dtheta, clipped at the peak limits; ``damping`` [N m s/rad] >= 0
    brings a moving arm to rest where gravity compensation then holds it (damping = 0 is the
    project's plain safe command ``gravity_hold_torque``).
    """
    if damping == 0.0:
        return gravity_hold_torque(theta, phantom)
    peak = np.asarray(phantom.torque_peak)
    tau = gravity_hold_torque(theta, phantom) - damping * np.asarray(dtheta, dtype=float)
    return np.clip(tau, -peak, peak)


__all__ = ['PhantomPlant', 'PlantParams', 'rk4_phantom', 'watchdog_hold_torque']
