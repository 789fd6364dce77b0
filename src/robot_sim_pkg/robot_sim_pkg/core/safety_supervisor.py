"""The safety supervisor: between any controller's command and the PHANToM's actuators.

It lives in robot_sim's command path (docs/architecture.md, "Safety supervisor"), as a hardware
interface's limits would, so no controller -- ours or a user's subclass, diverged, crashed or
buggy -- can bypass it, and it adds no DDS round trip. ROS-free: robot_sim's drivers and the
offline loop (``tracking_controller_pkg.core.lockstep_loop``) call the same object.

Per control step k (``filter``), with the joint state at t_k, the controller's command and the
latest valid ``/heart/poi`` sample with stamp <= t_k (fed by ``add_poi``):

1. **Check** the command. Its one-step prediction (theta, dtheta at t_k+1 under the saturated
   torque, second-order Taylor step with eq. 8's acceleration) must keep: the tip within the
   tracking envelope of the latest valid POI, grown by the heart's largest speed times that
   sample's age (``safety_envelope``: valid = finite, not from the future, not an outlier the heart
   cannot have produced) -- the current tip, and the point where the predicted tip
   would come to rest relative to the POI if the safe state began now (the torque ramp of the rate
   limiter, then braking at ``braking_deceleration``: ``robot_kernels.look_ahead_cause``), so a divergence is caught
   while it can still be stopped inside; the predicted tip inside the workspace box (base frame); the tip speed,
   tip acceleration and every joint velocity under their limits. A command that is non-finite,
   stale (wall clock), or marked as the controller's failure fallback fails too, as does heart
   data that stopped (no valid sample for ``heart_timeout``) once it has started.
2. **Tracking**: a command that passes is returned unchanged (bit for bit).
3. **Safe state** (first failed check = the cause, an event, counted): the safe law, a
   critically damped Cartesian spring (computed torque through the robot model, gravity
   compensated) towards the latest measured POI, with its velocity fed forward, clipped into the
   workspace box -- so the tip comes to rest *on the heart* and stays inside the envelope while the heart
   moves; without fresh heart data it holds the tip where it was. Its acceleration is bounded, its
   torque clipped at the peak limits and rate limited (``max_torque_rate``) from the torque of
   the previous step: never a torque step, into the safe state or out of it.
4. **Resumption**: the controller's commands keep being checked; after ``healthy_time`` of passing
   commands the supervisor returns to ``tracking`` (``resumption: automatic``) or goes to
   ``latched`` (``resumption: latched``: the safe law holds until ``reset()``). At most
   ``max_resumptions`` automatic resumptions: the safe state after them latches, so a controller
   that keeps pushing out is not re-engaged forever (a reset starts the count again). The return
   is rate limited too, until the output meets the command.

States: ``tracking``, ``safe_state`` (with its cause), ``latched``. Causes: ``CAUSES``. An *event*
is a departure from ``tracking`` (counted, ``safety_events`` and ``safety_cause_<cause>``); a
failed check while latched goes back to ``safe_state`` (the healthy time restarts) without a new
event.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
import math
from math import isfinite

import numpy as np

from .kinematics import (
    arm_terms,
    hessian_product_terms,
    jacobian_product_terms,
    jacobian_solve_terms,
)
from .phantom_model import PhantomParams, joint_torques
from .phantom_params import kernel_constants
from .robot_kernels import look_ahead_cause, tip_position, warm_up
from .safety_envelope import SampleGate, allowed_distance, unseen_motion
from .safety_params import ACQUISITION_SLACK, SafetySupervisorParams

TRACKING, SAFE_STATE, LATCHED = 'tracking', 'safe_state', 'latched'
STATES = (TRACKING, SAFE_STATE, LATCHED)
#: Causes of a safe state, in the order they are checked (the first failed one is reported).
CAUSES = (
    'controller_failure',
    'non_finite_command',
    'stale_command',
    'heart_data_stopped',
    'envelope',
    'workspace',
    'tip_speed',
    'tip_acceleration',
    'joint_velocity',
)
_SAMPLES_KEPT = 64  # recent valid POI samples kept for the velocity estimate
#: robot_kernels.look_ahead_cause's codes: 0 every check passed, then CAUSES from 'envelope' on
_LOOK_AHEAD_CAUSES = ('', *CAUSES[CAUSES.index('envelope') :])


@dataclass(frozen=True)
class SafetyEvent:
    """A state change: ``kind`` is the new state or 'reset'; ``cause`` why (for ``safe_state``)."""

    t_ns: int
    kind: str
    cause: str
    detail: str


@dataclass(frozen=True)
class SupervisedCommand:
    """What the plant gets for this step, and the supervisor's view of it.

    Attributes:
        tau: torque [N m] (the command itself while tracking).
        state: ``tracking``, ``safe_state`` or ``latched`` after this step.
        cause: cause of the current safe state ('' while tracking).
        events: state changes during this step.
        distance: |p(theta_k) - latest POI| [m] (NaN before the first POI).
    """

    tau: np.ndarray
    state: str
    cause: str
    events: tuple[SafetyEvent, ...]
    distance: float


@dataclass
class _Poi:
    stamps: deque = field(default_factory=deque)  # pending (not yet used) samples, stamp order
    positions: deque = field(default_factory=deque)
    recent: deque = field(default_factory=lambda: deque(maxlen=_SAMPLES_KEPT))  # (stamp, x, y, z) valid
    first_ns: int | None = None


class SafetySupervisor:
    """See the module docstring. One instance per run; deterministic given its inputs' order."""

    def __init__(self, params: SafetySupervisorParams, phantom: PhantomParams, control_rate: float) -> None:
        self.params = params
        self.phantom = phantom
        self.dt = 1.0 / float(control_rate)
        self.state = TRACKING
        self.cause = ''
        self.max_distance = 0.0
        self.last_distance = math.nan
        self.counters: dict[str, int] = {
            'safety_events': 0,
            'safety_state_steps': 0,
            'safety_resumptions': 0,
            'safety_resets': 0,
            'safety_refused_resets': 0,
            'safety_non_finite_poi': 0,
            'safety_outlier_poi': 0,
            'safety_future_poi': 0,
            **{f'safety_cause_{c}': 0 for c in CAUSES},
        }
        self._poi = _Poi()
        #: the heart's unseen motion when the latest valid sample arrived [m] (``unseen_motion``)
        self._unseen_m = 0.0
        self._gate = SampleGate(params.heart_max_speed, params.outlier_gate, params.heart_clock_tolerance)
        self._resumptions_left = params.max_resumptions
        self._peak = tuple(phantom.torque_peak)
        self._constants = kernel_constants(phantom)  # the compiled look-ahead's view of the robot
        self._links = (phantom.l1, phantom.l2)
        #: look_ahead_cause's limits (its docstring's order)
        self._limits = np.array(
            [
                *params.workspace_min,
                *params.workspace_max,
                params.max_tip_speed,
                params.max_tip_acceleration,
                *params.max_joint_velocity,
                params.max_torque_rate,
                params.braking_deceleration,
            ],
            dtype=float,
        )
        warm_up()  # the kernels compiled (or loaded) here, not in a step
        self._half_dt2 = 0.5 * self.dt * self.dt  # the Taylor step's 0.5 dt^2, as it was written inline
        self._last_tau: tuple[float, ...] | None = None
        self._blending = False
        self._healthy_since: int | None = None
        self._t0_ns: int | None = None
        self._d0: float | None = None  # tip-to-POI distance at the first step with a POI [m]
        self._now_ns = 0
        self._hold: tuple[float, ...] | None = None
        self._events: list[SafetyEvent] = []
        self._distance = math.nan  # this step's tip-to-POI distance [m] (SupervisedCommand.distance)
        #: (newest valid POI sample, ``_poi_velocity``) for that sample (asked every step)
        self._poi_velocity_memo: tuple[tuple, tuple[float, float, float]] | None = None

    # -- inputs ---------------------------------------------------------------------------
    def add_poi(self, stamp_ns: int, position, arrival_ns: int | None = None) -> None:
        """Buffer one /heart/poi sample (in stamp order); used by the first step with t_k >= stamp.
        ``arrival_ns``: when it arrived on the step clock (wall clock; None in lockstep)."""
        poi = self._poi
        if poi.stamps and stamp_ns <= poi.stamps[-1]:
            return
        poi.stamps.append(int(stamp_ns))
        poi.positions.append((*(float(v) for v in position), arrival_ns))

    def reset(self, t_ns: int) -> tuple[bool, str]:
        """Explicit reset of a latched supervisor: (accepted, why)."""
        if self.state == TRACKING:
            return True, 'already tracking'
        if self.state == SAFE_STATE:
            self.counters['safety_refused_resets'] += 1
            return (
                False,
                f'still in safe_state ({self.cause}): the controller has not been healthy for healthy_time',
            )
        self.counters['safety_resets'] += 1
        self._resumptions_left = self.params.max_resumptions
        self._resume(t_ns, 'reset')
        return True, 'reset: tracking again'

    # -- the step -------------------------------------------------------------------------
    def filter(
        self,
        t_ns: int,
        theta,
        dtheta,
        tau_command,
        *,
        command_age_s: float = 0.0,
        controller_failed: bool = False,
    ) -> SupervisedCommand:
        """The torque for [t_k, t_k+1] (see the module docstring); ``tau_command`` may be None."""
        tau = self.filter_values(
            t_ns, theta, dtheta, tau_command, command_age_s=command_age_s, controller_failed=controller_failed
        )
        return SupervisedCommand(
            np.array(tau), self.state, self.cause, tuple(self._events), distance=self._distance
        )

    def filter_values(
        self,
        t_ns: int,
        theta,
        dtheta,
        tau_command,
        *,
        command_age_s: float = 0.0,
        controller_failed: bool = False,
    ) -> tuple[float, ...]:
        """``filter``'s torque as Python floats (the offline loop's path; ``state``, ``cause`` and
        ``last_distance`` say the rest)."""
        self._events = []
        self._now_ns = int(t_ns)
        q = tuple(map(float, theta))
        w = tuple(map(float, dtheta))
        poi, fresh = self._latest_poi(t_ns)
        (q1, q2, q3), (l1, l2) = q, self._links
        tip = tip_position(q1, q2, q3, l1, l2)  # compiled: kinematics' p(q), the same bits
        distance = math.dist(tip, poi) if poi is not None else math.nan
        if self._d0 is None and poi is not None:  # acquisition starts with the heart data
            self._t0_ns, self._d0 = t_ns, distance
        cause = self._check(t_ns, q, w, distance, poi, fresh, tau_command, command_age_s, controller_failed)
        self._advance(t_ns, cause, tip)
        tau: tuple[float, ...]
        if self.state == TRACKING and not self._blending:
            tau = (float(tau_command[0]), float(tau_command[1]), float(tau_command[2]))  # checked: 3 finite
        else:
            if self.state != TRACKING:
                target = self._safe_torque(q, w, arm_terms(q, self.phantom), tip, poi, fresh)
            else:
                target = tau_command
            tau = self._rate_limited(target)
        if self.state != TRACKING:
            self.counters['safety_state_steps'] += 1
        self._last_tau = tau
        if distance == distance:
            self.last_distance = distance
            self.max_distance = max(self.max_distance, distance)
        self._distance = distance
        return tau

    # -- checks ---------------------------------------------------------------------------
    def _latest_poi(self, t_ns: int):
        """(latest valid POI with stamp <= t_ns or None, whether it is fresh)."""
        poi = self._poi
        while poi.stamps and poi.stamps[0] <= t_ns:
            stamp = poi.stamps.popleft()
            x, y, z, arrival = poi.positions.popleft()
            why = self._gate.check(stamp, x, y, z, arrival)
            if not why:
                p = self.params
                before = poi.recent[-1][0] if poi.recent else None
                self._unseen_m = (
                    0.0
                    if before is None
                    else unseen_motion(
                        (stamp - before) * 1e-9, p.heart_max_speed, p.heart_timeout, self._unseen_m
                    )
                )
                poi.recent.append((stamp, x, y, z))
                if poi.first_ns is None:
                    poi.first_ns = stamp
            else:
                self.counters[f'safety_{why}_poi'] += 1
        if not poi.recent:
            return None, False
        stamp, x, y, z = poi.recent[-1]
        return (x, y, z), (t_ns - stamp) * 1e-9 <= self.params.heart_timeout

    def _allowed_distance(self, t_ns: int) -> float:
        p = self.params
        base = p.envelope
        if self._t0_ns is not None and (t_ns - self._t0_ns) * 1e-9 < p.acquisition_time:
            base = max(p.acquisition_envelope, (self._d0 or 0.0) + ACQUISITION_SLACK)
        recent = self._poi.recent
        if not recent:
            return allowed_distance(base, 0.0, p.heart_max_speed, p.heart_timeout)
        latest_ns = recent[-1][0]
        age = (t_ns - latest_ns) * 1e-9
        return allowed_distance(base, age, p.heart_max_speed, p.heart_timeout, unseen_m=self._unseen_m)

    def _check(self, t_ns, q, w, distance, poi, fresh, tau, age, failed) -> str:
        """The first failed check's cause, or '' (the command may go to the plant).

        ``distance`` is |p(q) - poi| as ``filter`` computed it; the checks one step ahead (the
        stopping point, the workspace, the tip's speed and acceleration, the joint velocities) are
        the compiled ``robot_kernels.look_ahead_cause`` (the hot path: every control step).
        """
        p = self.params
        if failed:
            return 'controller_failure'
        if tau is None or len(tau) != 3:
            return 'non_finite_command'
        c1, c2, c3 = float(tau[0]), float(tau[1]), float(tau[2])
        if not (isfinite(c1) and isfinite(c2) and isfinite(c3)):
            return 'non_finite_command'
        if age > p.command_timeout:
            return 'stale_command'
        if poi is not None and not fresh:
            return 'heart_data_stopped'
        # One step ahead under the (saturated) command: second-order Taylor step of eq. (8), the
        # stopping point and the limits, compiled (robot_kernels.look_ahead_cause)
        p1, p2, p3 = self._peak
        u = (min(max(c1, -p1), p1), min(max(c2, -p2), p2), min(max(c3, -p3), p3))
        envelope, allowed, (px, py, pz), (vx, vy, vz) = False, 0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        if poi is not None:
            allowed = self._allowed_distance(t_ns)
            if distance > allowed:
                return 'envelope'
            envelope, (px, py, pz), (vx, vy, vz) = True, poi, self._poi_velocity()
        (q1, q2, q3), (w1, w2, w3), (u1, u2, u3), (l1, l2) = q, w, u, self._links
        code = look_ahead_cause(
            q1, q2, q3, w1, w2, w3, u1, u2, u3, self.dt, self._half_dt2, self._constants, l1, l2,
            envelope, px, py, pz, allowed, vx, vy, vz, self._limits,
        )  # fmt: skip
        return _LOOK_AHEAD_CAUSES[code]

    # -- state machine --------------------------------------------------------------------
    def _event(self, t_ns: int, kind: str, cause: str, detail: str) -> None:
        self._events.append(SafetyEvent(int(t_ns), kind, cause, detail))

    def _advance(self, t_ns: int, cause: str, tip) -> None:
        p = self.params
        if cause:
            self._healthy_since = None
            if self.state == TRACKING:  # an event: the robot leaves tracking
                self.counters['safety_events'] += 1
                self.counters[f'safety_cause_{cause}'] += 1
                self.state, self.cause = SAFE_STATE, cause
                self._hold = tuple(tip)
                self._event(t_ns, SAFE_STATE, cause, f'tip {self.last_distance * 1e3:.3f} mm from the POI')
            elif self.state == LATCHED:  # still under the safe law: the healthy time restarts
                self.state = SAFE_STATE
                self._event(t_ns, SAFE_STATE, self.cause, f'{cause} again while latched (not a new event)')
            return
        if self.state == TRACKING:
            return
        if self._healthy_since is None:
            self._healthy_since = t_ns
        if self.state == SAFE_STATE and (t_ns - self._healthy_since) * 1e-9 >= p.healthy_time - 1e-12:
            if p.resumption == 'automatic' and self._resumptions_left > 0:
                self._resumptions_left -= 1
                self.counters['safety_resumptions'] += 1
                self._resume(t_ns, 'automatic')
            else:
                self.state = LATCHED
                why = 'waiting for a reset'
                if p.resumption == 'automatic':
                    why += f' (the {p.max_resumptions} automatic resumptions are used up)'
                self._event(t_ns, LATCHED, self.cause, f'controller healthy again: {why}')

    def _resume(self, t_ns: int, how: str) -> None:
        cause = self.cause
        self.state, self.cause, self._healthy_since = TRACKING, '', None
        self._blending = True
        self._event(t_ns, TRACKING, cause, f'resumed ({how}) after {cause}')

    # -- safe law -------------------------------------------------------------------------
    def _poi_velocity(self) -> tuple[float, float, float]:
        """Velocity of the POI [m/s]: the latest sample against the newest one >= 30 ms older."""
        recent = self._poi.recent
        if len(recent) < 2:
            return 0.0, 0.0, 0.0
        newest = recent[-1]
        memo = self._poi_velocity_memo  # samples are only appended: the same newest, the same answer
        if memo is not None and memo[0] is newest:
            return memo[1]
        t1, x1, y1, z1 = newest
        velocity = 0.0, 0.0, 0.0
        for t0, x0, y0, z0 in reversed(recent):
            if t1 - t0 >= 30_000_000:
                h = (t1 - t0) * 1e-9
                velocity = (x1 - x0) / h, (y1 - y0) / h, (z1 - z0) / h
                break
        self._poi_velocity_memo = (newest, velocity)
        return velocity

    def _safe_torque(self, q, w, arm, tip, poi, fresh) -> tuple[float, ...]:
        p = self.params
        if poi is not None and fresh:
            vel = self._poi_velocity()
            target = poi
            self._hold = tuple(tip)  # without fresh data: held where the tip was when it stopped
        else:
            target = self._hold if self._hold is not None else tuple(tip)
            vel = (0.0, 0.0, 0.0)
        inset = 0.1 * min(hi - lo for lo, hi in zip(p.workspace_min, p.workspace_max))
        target = tuple(
            min(max(c, lo + inset), hi - inset) for c, lo, hi in zip(target, p.workspace_min, p.workspace_max)
        )
        wn = p.safe_natural_frequency
        kp, kd = wn * wn, 2.0 * p.safe_damping_ratio * wn
        v_tip = jacobian_product_terms(arm, w)
        a = [kp * (t - x) + kd * (vt - v) for t, x, vt, v in zip(target, tip, vel, v_tip)]
        norm = math.hypot(*a)
        if norm > p.safe_max_acceleration:
            a = [c * p.safe_max_acceleration / norm for c in a]
        h = hessian_product_terms(arm, w, w)
        ddq = jacobian_solve_terms(arm, (a[0] - h[0], a[1] - h[1], a[2] - h[2]))
        tau = joint_torques(q, w, ddq, self.phantom)
        if not all(math.isfinite(v) for v in tau):  # at a singularity: damped gravity hold
            tau = joint_torques(q, w, (0.0, 0.0, 0.0), self.phantom)
            tau = tuple(t - kd * 1e-3 * wi for t, wi in zip(tau, w))
        return tuple(min(max(v, -pk), pk) for v, pk in zip(tau, self._peak))

    def _rate_limited(self, target) -> tuple[float, ...]:
        """``target`` approached from the previous output by at most max_torque_rate * dt per joint."""
        target = tuple(float(v) for v in target)
        previous = self._last_tau
        if previous is None:
            return target
        step = self.params.max_torque_rate * self.dt
        out = tuple(prev + min(max(t - prev, -step), step) for t, prev in zip(target, previous))
        if self.state == TRACKING and out == target:
            self._blending = False
        return out


__all__ = [
    'ACQUISITION_SLACK',
    'CAUSES',
    'LATCHED',
    'SAFE_STATE',
    'STATES',
    'TRACKING',
    'SafetyEvent',
    'SafetySupervisor',
    'SafetySupervisorParams',
    'SupervisedCommand',
]
