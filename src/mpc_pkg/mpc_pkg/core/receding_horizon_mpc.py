"""Receding-horizon MPC of the PHANToM tip with previous-cycle heart prediction (baseline of [6]).

Robot model for prediction (Cartesian, exact linearisation by computed torque).  With the joint
torque

    tau = M(theta) J(theta)^-1 (a - Jdot(theta, dtheta) dtheta) + C(theta, dtheta) dtheta + N(theta)   (eq. 6)

the tip obeys p_ddot = a: three decoupled double integrators, one per Cartesian axis.  M, C, N are
eq. (6) / Table 1-2 (``robot_sim_pkg.core.phantom_model``), p, J, Jdot eq. (9)
(``robot_sim_pkg.core.kinematics``).  Holding a constant over one control period dt
(zero-order hold, as the plant holds tau):

    p_{j+1} = p_j + dt v_j + dt^2 / 2 a_j,      v_{j+1} = v_j + dt a_j.

Receding-horizon cost at step k (per axis, identical matrices for the three axes), horizon N steps,
N_u free moves a_0 .. a_{N_u - 1} (a_i = a_{N_u - 1} for i >= N_u, the GPC control horizon):

    J = q sum_{j=1..N} (y_hat(t_k + j dt) - p_j)^2 + r sum_{i=0..N-1} a_i^2 + s sum_{i=0..N_u-1} ((a_i - a_{i-1}) / dt)^2

with a_{-1} the acceleration applied at the previous step.  q [1/m^2] weighs the predicted tracking
error, r [s^4/m^2] the tip acceleration (the dynamic torque's proxy), s [s^6/m^2] its rate of change
(the jerk: the Delta-u penalty of [6]'s generalised predictive control, written per second so that
the cost keeps its meaning when the control rate changes).  The predicted tip is
p = P_free + G a with P_free the free response p_0 + j dt v_0 and G constant, so the Hessian
H = q G^T G + r E^T E + (s / dt^2) D^T D is constant: it is factored once and the unconstrained solution is
one matrix product, a = K_ref (Y_hat - P_free) + K_prev a_{-1}.

Constraints: the peak torque limits |tau_i| <= tau_max,i on every move of the control horizon,
with the model frozen at the current state (tau_i = B a_i + c, B = M J^-1, c = C dtheta + N - B Jdot
dtheta; C dtheta + N is ``joint_torques`` at zero acceleration, Jdot dtheta = H[dtheta, dtheta] is
``hessian_product``).  When the unconstrained moves respect them (the usual case), they are the solution;
otherwise the same cost is minimised over the torques x = (tau_0 .. tau_{N_u-1}) with box bounds
by ``box_qp.solve_box_qp``, warm-started from the previous constrained solution shifted by one
move.  Only tau_0 is applied (receding horizon), every control step.

Bad input never raises and never yields a non-finite torque: non-finite joint state, a model that
cannot be inverted (kinematic singularity), or an infeasible constraint set (empty/non-finite
bounds) are answered with the safe command (gravity compensation at the measured pose, clipped to
the peak limits), counted, and described in ``messages``.  No heart sample yet: the tip is held
where it is (reference NaN, so no /tracking/error).  No period yet / buffer shorter than one period:
the latest measurement is held as the prediction (counted per step).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from robot_sim_pkg.core.kinematics import (
    arm_terms,
    hessian_product_terms,
    jacobian_product_terms,
    tip_position_terms,
)
from robot_sim_pkg.core.phantom_model import PhantomParams, gravity_hold_torque, joint_torques_and_inertia
from tracking_common_pkg.core.heart_predictor import (
    NO_SAMPLES,
    PREDICTION_STATUSES,
    PREVIOUS_CYCLE,
    PreviousCyclePredictor,
)
from tracking_common_pkg.core.types import ControlOutput, FrequencyEstimate, StepInputs

from .box_qp import INFEASIBLE, MAX_ITERATIONS, solve_box_qp
from .mpc_params import MpcParams

_UNIT = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))

#: |det J| below this fraction of det J(0) = l1^2 l2 counts as a kinematic singularity.
SINGULARITY_TOLERANCE = 1e-6


@dataclass(frozen=True)
class HorizonMatrices:
    """The constant per-axis matrices of the horizon (module docstring).

    Attributes:
        steps: j dt for j = 1..N [s] (N,).
        prediction: G (N, N_u): predicted positions per unit move, [m per m/s^2].
        hessian: H (N_u, N_u).
        gain_reference: K_ref = q H^-1 G^T (N_u, N).
        gain_previous: K_prev = s H^-1 e_0 (N_u,).
    """

    steps: np.ndarray
    prediction: np.ndarray
    hessian: np.ndarray
    gain_reference: np.ndarray
    gain_previous: np.ndarray


def horizon_matrices(params: MpcParams) -> HorizonMatrices:
    """Build and factor the constant horizon matrices of ``params``."""
    n, nu, dt = params.horizon_steps, params.moves, params.dt
    j = np.arange(1, n + 1)[:, None]
    i = np.arange(n)[None, :]
    gamma = np.where(i < j, dt * dt * (j - i - 0.5), 0.0)  # p_j from a_i, i < j
    blocking = np.zeros((n, nu))
    blocking[np.arange(n), np.minimum(np.arange(n), nu - 1)] = 1.0
    g = gamma @ blocking
    diff = np.eye(nu) - np.eye(nu, k=-1)  # (a_0 - a_-1, a_1 - a_0, ...); a_-1 enters the gradient
    q, r, s = params.tracking_weight, params.acceleration_weight, params.increment_weight
    hessian = q * g.T @ g + r * blocking.T @ blocking + s * diff.T @ diff
    e0 = np.zeros(nu)
    e0[0] = 1.0
    gain_reference = np.linalg.solve(hessian, q * g.T)
    gain_previous = np.linalg.solve(hessian, s * e0)
    return HorizonMatrices(j[:, 0] * dt, g, hessian, gain_reference, gain_previous)


COUNTER_NAMES = (
    'steps',
    'estimates_applied',
    'estimates_rejected',
    'estimates_without_breathing',
    'constrained_solves',
    'solver_iterations',
    'solver_max_iterations',
    'infeasible_steps',
    'singular_model_steps',
    'non_finite_state_steps',
    'non_finite_torque_steps',
    'safe_commands',
    *(f'steps_{s}' for s in PREDICTION_STATUSES),
)


class RecedingHorizonMpc:
    """The MPC core (``TrackingController`` protocol): ``step(inputs) -> ControlOutput``, ``counters``.

    Args:
        robot: the controller's PHANToM model (may differ from the plant's).
        params: MPC parameters (``params.control_rate`` must be the loop's control rate).
    """

    def __init__(self, robot: PhantomParams, params: MpcParams) -> None:
        peak = np.asarray(robot.torque_peak, dtype=float)
        limits = peak if params.torque_limits is None else np.asarray(params.torque_limits)
        if np.any(limits > peak):
            raise ValueError(
                f'MpcParams.torque_limits {tuple(limits)} exceed the robot peak limits {tuple(peak)} N m'
            )
        self.robot = robot
        self.params = params
        self._det_scale = robot.l1 * robot.l1 * robot.l2
        self._i4, self._i5 = robot.inertia[4], robot.inertia[5]  # M22, M33
        self.torque_limits = limits
        self.matrices = horizon_matrices(params)
        # Per-step constants (hot path): the prediction offsets [0, steps] and the clip bounds.
        self._query_offsets = np.concatenate(([0.0], self.matrices.steps))
        self._steps_column = self.matrices.steps[:, None]
        self._gain_previous_column = self.matrices.gain_previous[:, None]
        self._neg_limits = -limits
        self.predictor = PreviousCyclePredictor(params.predictor)
        self._counters = dict.fromkeys(COUNTER_NAMES, 0)
        self._previous_acceleration = np.zeros(3)
        self._warm_start: np.ndarray | None = None  # previous constrained torques (N_u, 3)
        self._last_theta: np.ndarray | None = None
        self.status = 'starting'
        self.messages: list[str] = []
        self._conditions: set[str] = set()

    # -- protocol -------------------------------------------------------------------------
    @property
    def counters(self) -> dict[str, int]:
        out = dict(self._counters)
        out.update(self.predictor.counters)
        return out

    def pop_messages(self) -> list[str]:
        """Messages emitted since the last call (each condition once when it starts)."""
        out, self.messages = self.messages, []
        return out

    def step(self, inputs: StepInputs) -> ControlOutput:
        """One control step (module docstring); never raises for bad numbers."""
        self._counters['steps'] += 1
        t_k = inputs.stamp_ns * 1e-9
        if len(inputs.heart):
            self.predictor.add_samples(inputs.heart.stamps_ns, inputs.heart.positions)
        for estimate in inputs.estimates:
            self._apply_estimate(estimate)

        theta = np.asarray(inputs.theta, dtype=float).reshape(3)
        dtheta = np.asarray(inputs.dtheta, dtype=float).reshape(3)
        q, dq = theta.tolist(), dtheta.tolist()
        if not all(map(math.isfinite, q + dq)):
            self._counters['non_finite_state_steps'] += 1
            return self._safe(
                self._last_theta,
                'non_finite_state',
                f'non-finite joint state at t={t_k:.6f} s (theta={theta}, dtheta={dtheta})',
            )
        self._last_theta = theta

        times = t_k + self._query_offsets
        prediction, status = self.predictor.predict(times)
        self._counters[f'steps_{status}'] += 1
        if status != self.status and status != PREVIOUS_CYCLE:
            self.messages.append(
                f'prediction: {status} at t={t_k:.6f} s (period {self.predictor.period_s} s, '
                f'{len(self.predictor)} samples buffered)'
            )
        self.status = status

        # p(q), J(q) and H(q)[dq, dq] from one set of configuration terms (the same numbers as
        # forward_kinematics, jacobian, hessian_product): J built row by row from its columns
        arm = arm_terms(q, self.robot)
        p0 = np.array(tip_position_terms(arm, self.robot))
        rows = list(zip(*(jacobian_product_terms(arm, e) for e in _UNIT)))
        jac = np.array(rows)
        # Singular where |det J| = l1 l2 |r cos(t2 - t3)| vanishes; the scale is det J(0) = l1^2 l2.
        det = _det3_rows(rows)
        if not abs(det) > SINGULARITY_TOLERANCE * self._det_scale:
            self._counters['singular_model_steps'] += 1
            return self._safe(
                theta,
                'singular_model',
                f'Jacobian singular at theta={theta} (t={t_k:.6f} s): the Cartesian model cannot be inverted',
            )
        self._clear_condition('singular_model')
        if status == NO_SAMPLES:
            reference_path = np.tile(p0, (times.size, 1))
            reference = np.full(3, np.nan)
        else:
            reference_path = prediction
            reference = prediction[0]
        jac_inv = _inv3(jac)  # not singular: tested above
        v0 = jac @ dtheta
        bias, m11, m23 = joint_torques_and_inertia(q, dq, (0.0, 0.0, 0.0), self.robot)
        mass = np.array([[m11, 0.0, 0.0], [0.0, self._i4, m23], [0.0, m23, self._i5]])  # inertia_matrix
        b = mass @ jac_inv  # tau = B a + c
        c = np.subtract(  # C dtheta + N - B Jdot dtheta, Jdot dtheta = H[dtheta, dtheta]
            bias, b @ np.array(hessian_product_terms(arm, dq, dq))
        )

        m = self.matrices
        free = p0 + self._steps_column * v0  # = np.outer(m.steps, v0), the same numbers
        moves = m.gain_reference @ (reference_path[1:] - free) + (
            self._gain_previous_column * self._previous_acceleration
        )
        torques = moves @ b.T + c
        limits = self.torque_limits
        if (np.abs(torques) <= limits).all():
            tau = torques[0]
            acceleration = moves[0]
            self._warm_start = None
            self._clear_condition('infeasible')
        else:
            solved = self._constrained(moves, b, c, t_k)
            if solved is None:
                self._counters['infeasible_steps'] += 1
                return self._safe(theta, 'infeasible', self._infeasible_message)
            tau = solved
            acceleration = jac @ np.linalg.solve(mass, tau - c)
        if not all(map(math.isfinite, tau.tolist() + acceleration.tolist())):
            self._counters['non_finite_torque_steps'] += 1
            return self._safe(theta, 'non_finite_torque', f'non-finite torque computed at t={t_k:.6f} s')
        self._clear_condition('non_finite_state')
        self._previous_acceleration = acceleration
        # = np.clip(tau, -limits, limits), without its per-call dispatch cost
        return ControlOutput(tau=np.minimum(np.maximum(tau, self._neg_limits), limits), reference=reference)

    # -- pieces ---------------------------------------------------------------------------
    def _apply_estimate(self, estimate: FrequencyEstimate) -> None:
        # Only w_c matters (the period); w_r may be NaN, held or 'absent' (w_r = 0, no breathing:
        # apnoea, a phantom), and the overall status follows w_r too, so it is not consulted.
        w_c = estimate.w_c
        period = estimate.heart_period_s
        if estimate.w_r_status == 'absent':
            self._counters['estimates_without_breathing'] += 1
        if period is not None and self.predictor.set_period(period):
            self._counters['estimates_applied'] += 1
            self._clear_condition('estimate')
            return
        self._counters['estimates_rejected'] += 1
        p = self.params.predictor
        self._note_condition(
            'estimate',
            True,
            f'frequency estimate at t_b={estimate.stamp:.3f} s rejected (w_c status {estimate.w_c_status}, '
            f'w_c={w_c!r} rad/s; accepted periods {p.min_period_s}-{p.max_period_s} s); '
            f'keeping period {self.predictor.period_s}',
        )

    def _constrained(self, moves: np.ndarray, b: np.ndarray, c: np.ndarray, t_k: float) -> np.ndarray | None:
        """Box-constrained solve in the torques; None (and a message) if infeasible."""
        self._counters['constrained_solves'] += 1
        m = self.matrices
        nu = moves.shape[0]
        try:
            b_inv = np.linalg.inv(b)
        except np.linalg.LinAlgError:
            b_inv = np.full((3, 3), np.nan)
        # Cost in the moves A (N_u, 3): 1/2 sum_axes A_i^T H A_i - F_i^T A_i, F = H A_unc; with
        # A = (T - 1 c^T) B^-T the Hessian in x = rows of T is kron(H, B^-T B^-1) (row-major).
        w = b_inv.T @ b_inv
        h_x = np.kron(m.hessian, w)
        f = m.hessian @ moves
        offset = np.tile(c, nu)
        g_x = -(f @ b_inv).reshape(-1) - h_x @ offset
        limits = np.tile(self.torque_limits, nu)
        if self._warm_start is not None and self._warm_start.shape == (nu, 3):
            x0 = np.vstack((self._warm_start[1:], self._warm_start[-1:])).reshape(-1)
        else:
            x0 = (moves @ b.T + c).reshape(-1)
        result = solve_box_qp(
            h_x, g_x, -limits, limits, x0=x0, max_iterations=self.params.solver_max_iterations
        )
        self._counters['solver_iterations'] += result.iterations
        if result.status == INFEASIBLE:
            self._infeasible_message = (
                f'constraint set infeasible at t={t_k:.6f} s: {result.message}; safe command'
            )
            self._warm_start = None
            return None
        if result.status == MAX_ITERATIONS:
            self._counters['solver_max_iterations'] += 1
        self._clear_condition('infeasible')
        assert result.x is not None  # solve_box_qp gives x for every status but INFEASIBLE
        solution = result.x.reshape(nu, 3)
        self._warm_start = solution
        return solution[0]

    def _safe(self, theta: np.ndarray | None, condition: str, text: str) -> ControlOutput:
        self._counters['safe_commands'] += 1
        self._note_condition(condition, True, text + '; safe command (gravity compensation)')
        self._previous_acceleration = np.zeros(3)
        self._warm_start = None
        self.status = condition
        tau = np.zeros(3) if theta is None else gravity_hold_torque(theta, self.robot)
        if not np.all(np.isfinite(tau)):
            tau = np.zeros(3)
        return ControlOutput(tau=tau, reference=np.full(3, np.nan))

    def _note_condition(self, key: str, active: bool, text: str) -> None:
        if active and key not in self._conditions:
            self._conditions.add(key)
            self.messages.append(text)
        elif not active:
            self._conditions.discard(key)

    def _clear_condition(self, key: str) -> None:
        self._conditions.discard(key)


try:  # np.linalg.inv's own kernel (the same LAPACK solve, the same numbers) without its wrapper's
    # checks and error-state switching, which cost 3-4 times the 3x3 inversion itself
    from numpy.linalg import _umath_linalg

    def _inv3(a: np.ndarray) -> np.ndarray:
        """Inverse of a non-singular 3x3 matrix (the caller has tested it)."""
        return _umath_linalg.inv(a, signature='d->d')
except (ImportError, AttributeError):  # pragma: no cover - another numpy layout
    _inv3 = np.linalg.inv


def _det3_rows(rows) -> float:
    """Determinant of a 3x3 matrix given by its rows of floats, by cofactors (the singularity
    test's figure; np.linalg.det costs more than the rest of the test on a 3x3)."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = rows
    return a00 * (a11 * a22 - a12 * a21) - a01 * (a10 * a22 - a12 * a20) + a02 * (a10 * a21 - a11 * a20)


__all__ = [
    'COUNTER_NAMES',
    'HorizonMatrices',
    'RecedingHorizonMpc',
    'horizon_matrices',
]
