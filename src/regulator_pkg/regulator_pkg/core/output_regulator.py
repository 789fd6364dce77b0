"""Output regulator of section III on the PHANToM: the harmonic observer (eq. 43,
``harmonic_observer``) composed with the control law (eq. 42, ``control_law``).

Per control step t_k (``OutputRegulator.step``):

1. Each heart sample y_s newly visible (stamp t_s <= t_k) drives the observer.
2. Frequency estimates newly due rebuild the observer's S and G (states carried over). On a
   slow sensor the other model's observer runs beside it and takes over when it predicts the
   samples better (``margin_selection``).
3. The internal model is propagated in closed form from the last sample to t_k + command_lead
   and mapped to the joint reference R_1 z, R_2 z, Phi(z) (eqs. 38-40); R_1 z and R_2 z at t_k
   follow by Taylor, and the POI estimate (``ControlOutput.reference``) likewise: the point the
   robot follows (before engagement the POI follower's, during the engagement blend the blend's). Below
   ``previous_cycle_max_rate`` the reference is averaged with the heart's previous cycle
   (``previous_cycle_blend``; not in paper mode).
4. The control law gives tau (feedforward gamma, feedback K_1, K_2, soft start), clipped at the
   peak limits.

Engaged, with the reference the internal model's alone (no follower blend, no previous cycle,
soft start over, the correction still held: most steps), 3-4 are one compiled call
(``control_kernels.engaged_command``), the same kernels in the same order as the general path, so
the same numbers; any failure there takes the general path, which reports it.

Bad inputs never raise out of ``step`` and never produce a non-finite torque: they are counted in
``counters`` and described in ``pop_messages()``; the answer is the safe command (gravity
compensation plus damping at the measured, or last finite, configuration).
"""

from __future__ import annotations

import math

import numpy as np

from robot_sim_pkg.core.kinematics import MOTION_MARGIN, KinematicsError, forward_kinematics
from robot_sim_pkg.core.phantom_model import DEFAULT_PARAMS, PhantomParams
from robot_sim_pkg.core.phantom_params import kernel_constants
from tracking_common_pkg.core.types import ControlOutput, FrequencyEstimate, StepInputs

from .control_kernels import engaged_command
from .control_law import ControlLaw, shift_back
from .engagement import HoldFollower, blend_motion
from .engagement_replay import ObserverReplay
from .harmonic_observer import HarmonicObserver, Motion
from .margin_selection import MarginSelection
from .previous_cycle_blend import PreviousCycleBlend
from .quintic_ramp import quintic_ramp
from .regulator_params import AUTO_OBSERVER_INTERVAL, HINT_CONFIRMATION_S, RegulatorParams

#: At most this many messages are kept until ``pop_messages``.
MAX_MESSAGES = 100

COUNTER_NAMES = (
    'steps',
    'heart_samples_used',
    'estimates_applied',
    'non_finite_joint_states',
    'non_finite_heart_samples',
    'stale_heart_samples',
    'ik_failures',
    'unusable_estimates',
    'implausible_estimates',
    'merged_oscillators',
    'internal_model_failures',
    'non_finite_torques',
    'safe_commands',
    'waiting_for_heart_steps',
    'saturated_steps',
    'engagements',
    'steps_not_engaged',
    'cardiac_only_estimates',
    'nyquist_exclusions',
    'respiratory_exclusions',
    'engagement_replays_discarded',
    'nyquist_margin_switches',
    'sample_interval_changes',
    'observer_design_fallbacks',
    'observer_design_failures',
    'observer_resets',
    'outlier_samples',
    'disengagements',
    'hint_confirmations',
    'adaptive_bandwidth_episodes',
    'previous_cycle_steps',
)


class OutputRegulator:
    """The controller core (``TrackingController`` protocol): ``step(inputs) -> ControlOutput``,
    ``counters``, ``pop_messages()``."""

    def __init__(
        self, params: RegulatorParams | None = None, phantom: PhantomParams = DEFAULT_PARAMS
    ) -> None:
        params = RegulatorParams() if params is None else params
        self.params = params
        self.phantom = phantom
        self.counters: dict[str, int] = dict.fromkeys(COUNTER_NAMES, 0)
        self._messages: list[str] = []
        self.observer = HarmonicObserver(params, phantom, self._count)
        self.law = ControlLaw(params, phantom, self._count)
        self._last_theta = [0.0, 0.0, 0.0]  # the last finite measured configuration [rad]
        #: engagement 'data': False until an estimate supports w_c or the model is confirmed by
        #: the data (``engagement.ModelSupport``); until then the robot follows ``hold``
        self.engaged = params.engagement in ('initial', 'observer')
        self.hold = (
            None
            if self.engaged
            else HoldFollower(
                params.hold_decay_rate,
                phantom,
                slope_rate=params.hold_slope_decay_rate,
                max_acceleration=params.hold_max_acceleration,
                extrapolation_gain=params.hold_extrapolation_gain,
                extrapolation_max_rate=params.hold_extrapolation_max_rate,
            )
        )
        self._engaged_ns: int | None = None
        self._blend_s = params.engagement_blend_duration
        #: engagement 'data': the observer's copies for the replayed Kalman start at engagement
        self.replay = (
            ObserverReplay(params.engagement_replay_samples, (self, params, phantom))
            if self.hold is not None and params.engagement_replay_samples > 0
            else None
        )
        #: slow sensors: the previous heart cycle's share of the reference (``previous_cycle_blend``)
        self.previous_cycle = (
            PreviousCycleBlend(
                params.previous_cycle_weight,
                params.previous_cycle_max_rate,
                params.previous_cycle_smoothing_s,
                phantom,
            )
            if params.previous_cycle_weight > 0.0
            else None
        )
        #: the other Nyquist margin's observer, engaged (``margin_selection``)
        self.margins = (
            MarginSelection(
                params.margin_selection_ratio, params.margin_selection_dwell, (self, params, phantom)
            )
            if params.margin_selection_ratio > 0.0 and params.observer_design == 'kalman'
            else None
        )

    # -- public ---------------------------------------------------------------------------
    @property
    def w_r(self) -> float:
        return self.observer.w_r

    @property
    def w_c(self) -> float:
        return self.observer.w_c

    @property
    def omegas(self) -> np.ndarray:
        """Oscillator frequencies in use [rad/s] (merged ones listed but inactive)."""
        return self.observer.omegas

    @property
    def active(self) -> np.ndarray:
        return self.observer.active

    def pop_messages(self) -> list[str]:
        """Messages about rejected or adjusted inputs since the last call (for the node's log)."""
        out, self._messages = self._messages, []
        return out

    def step(self, inputs: StepInputs) -> ControlOutput:
        self.counters['steps'] += 1
        t_ns = int(inputs.stamp_ns)
        theta = np.asarray(inputs.theta, dtype=float).reshape(3)
        dtheta = np.asarray(inputs.dtheta, dtype=float).reshape(3)
        q, dq = theta.tolist(), dtheta.tolist()
        isfinite = math.isfinite
        joints_ok = (
            isfinite(q[0])
            and isfinite(q[1])
            and isfinite(q[2])
            and isfinite(dq[0])
            and isfinite(dq[1])
            and isfinite(dq[2])
        )
        if joints_ok:
            self._last_theta = q
        else:
            self._count('non_finite_joint_states', f't={t_ns} ns: non-finite joint state {theta}, {dtheta}')
        observer, law = self.observer, self.law
        new_samples = len(inputs.heart) > 0
        replay = self.replay
        previous_cycle = self.previous_cycle
        if previous_cycle is not None:
            if new_samples:
                previous_cycle.feed(inputs.heart)
            for estimate in inputs.estimates:
                previous_cycle.apply_estimate(estimate)
        if new_samples:
            if replay is not None and not self.engaged:
                replay.before_feed(observer, t_ns, inputs.heart)
            resets = observer.resets
            observer.feed(inputs.heart, None if self.hold is None else self.hold.feed)
            if self.margins is not None:
                self.margins.feed(inputs.heart, t_ns)
            if observer.resets != resets and self.hold is not None and self.engaged:
                self.engaged = False  # follow the POI again until the next usable estimate
                self._engaged_ns = None
                if self.margins is not None:
                    self.margins.drop()
                self._count('disengagements', f't={t_ns} ns: observer restarted, following the POI')
        if self._hint_confirmed():
            observer.hint_confirmed = True
            self._engage(
                t_ns,
                f'the configured w_r={observer.w_r:.4f}, w_c={observer.w_c:.4f} rad/s predict the samples '
                f'{math.sqrt(observer.score.mean_square) * 1e3:.3f} mm RMS, the POI follower '
                f'{math.sqrt(self.hold.score.mean_square) * 1e3:.3f} mm',  # type: ignore[union-attr]
            )
        replay_started = False
        for estimate in inputs.estimates:
            if replay is not None and not self.engaged and replay.start(estimate):
                replay_started = True  # fed from the next step on (engagement_replay)
                continue
            self._apply_estimate(estimate, t_ns)
        if replay is not None and (replaying := replay.estimate) is not None and not replay_started:
            finished = replay.advance(self._count)
            if finished is not None:
                replayed, replayed_samples = finished
                if replayed is None:  # the replay lost the heart: the live observer, as without it
                    self._apply_estimate(replaying, t_ns)
                else:
                    if self.margins is not None:
                        self.margins.start_replayed(replay, replaying, replayed, t_ns)
                    self.observer = replayed
                    self._engage(
                        t_ns,
                        f'estimate t_b={replaying.stamp_ns} ns supports w_c={replaying.w_c:.4f} rad/s; '
                        f'Kalman start replayed over the last {replayed_samples} samples',
                        replayed_samples,
                    )
                observer = self.observer
        margins = self.margins
        if margins is not None and self.engaged and observer.w_c_from_data and (new_samples or margins.busy):
            self.observer = observer = margins.chosen(observer, t_ns, self._count)
        if (
            not self.engaged
            and self.params.engagement == 'auto'
            and self.params.has_drift
            and (interval := observer.sample_interval) is not None
            and interval > AUTO_OBSERVER_INTERVAL
            and observer.designed_for_interval
        ):
            observer.drift_only()
            self._engage(t_ns, f'sensor interval {interval * 1e3:.1f} ms: the drift observer follows the POI')
        if not observer.started:
            self.counters['waiting_for_heart_steps'] += 1
            if joints_ok:
                return self._safe(theta, dtheta, None, count=False)
            return self._safe(np.array(self._last_theta), None, None, count=False)
        if not self.engaged or not observer.harmonics_on:
            self.counters['steps_not_engaged'] += 1
        if not joints_ok:
            return self._safe(np.array(self._last_theta), None, observer.reference_at(t_ns))
        if not law.started:
            law.start(t_ns, q)
        t_ff = t_ns + law.lead_ns
        sigma = self._blend_at(t_ff)
        following = self.hold is not None and sigma[0] < 1.0
        if (
            not following
            and law.soft_start_over(t_ns)
            and (previous_cycle is None or not previous_cycle.active(observer.sample_interval))
            and (held := observer.held_output_state(t_ff)) is not None
        ):
            # The reference is the internal model's alone: steps 3-4 in one compiled call, the
            # same numbers as the path below (control_kernels); a failure takes that path.
            phantom, (omegas, stacked, pos, corr_pos, dt) = self.phantom, held
            (tau1, tau2, tau3), (r1, r2, r3), ok = engaged_command(
                omegas, stacked, pos, corr_pos, dt, law.lead_s, q[0], q[1], q[2], dq[0], dq[1], dq[2],
                kernel_constants(phantom), law.gains, phantom.l1, phantom.l2, MOTION_MARGIN,
            )  # fmt: skip
            if ok and isfinite(tau1 + tau2 + tau3 + r1 + r2 + r3):
                return ControlOutput(
                    tau=np.array(law.clip_values([tau1, tau2, tau3])), reference=np.array((r1, r2, r3))
                )
        model_ff: Motion | None
        cartesian_ff: Motion | None
        try:
            model_ff, cartesian_ff = observer.joint_reference_at(t_ff)
        except (KinematicsError, np.linalg.LinAlgError) as exc:
            if not following:
                self._count(
                    'internal_model_failures', f't={t_ns} ns: internal model outside the workspace ({exc})'
                )
                return self._safe(theta, dtheta, None)
            model_ff = cartesian_ff = None  # not engaged: the robot follows the hold follower
        joint_ff = model_ff
        if following:
            assert self.hold is not None
            try:
                joint_ff, hold_cartesian = self.hold.joint_reference_at(t_ff)
            except KinematicsError:
                return self._safe(theta, dtheta, None)
            if model_ff is None or not self.engaged:
                cartesian_ff = hold_cartesian  # the POI estimate is the point the robot follows
            else:  # the engagement blend, hold follower -> model, the POI estimate alike
                joint_ff = blend_motion(joint_ff, model_ff, sigma)
                if cartesian_ff is not None:
                    cartesian_ff = blend_motion(hold_cartesian, cartesian_ff, sigma)
        assert joint_ff is not None
        if previous_cycle is not None and self.engaged and cartesian_ff is not None:
            blended = previous_cycle.blend(t_ff, joint_ff, cartesian_ff, sigma, observer.sample_interval)
            if blended is not None:
                joint_ff, cartesian_ff = blended
                self.counters['previous_cycle_steps'] += 1
        joint_now = shift_back(*joint_ff, law.lead_s)
        if cartesian_ff is None:  # linearised: the POI estimate is p(R_1 z)
            reference = forward_kinematics(joint_now[0], self.phantom)
        else:
            reference = np.array(shift_back(*cartesian_ff, law.lead_s)[0])
        tau = law.torque_values(t_ns, q, dq, joint_now, joint_ff)
        tau1, tau2, tau3 = tau
        r1, r2, r3 = reference.tolist()
        isfinite = math.isfinite
        if not (
            isfinite(tau1)
            and isfinite(tau2)
            and isfinite(tau3)
            and isfinite(r1)
            and isfinite(r2)
            and isfinite(r3)
        ):
            self._count(
                'non_finite_torques', f't={t_ns} ns: control law gave non-finite torque {np.array(tau)}'
            )
            return self._safe(theta, dtheta, None)
        return ControlOutput(tau=np.array(law.clip_values(tau)), reference=reference)

    # -- pieces ---------------------------------------------------------------------------
    def _apply_estimate(self, estimate: FrequencyEstimate, t_ns: int) -> None:
        """An estimate for the observer itself (not replayed): applied at t_ns; it engages the
        regulator, or joins the harmonics to the drift (engagement 'observer')."""
        observer = self.observer
        joined = observer.harmonics_on
        restart = not self.engaged or not joined
        if observer.apply_estimate(estimate, t_ns, restart=restart) and not (self.engaged and joined):
            why = f'estimate t_b={estimate.stamp_ns} ns supports w_c={estimate.w_c:.4f} rad/s'
            if self.engaged:  # engagement 'observer': the harmonics join the drift
                self._count('engagements', f't={t_ns} ns: harmonics joined ({why})')
            else:
                self._engage(t_ns, why)
        if self.margins is not None:
            self.margins.apply_estimate(estimate, t_ns)

    def _engage(self, t_ns: int, why: str, replayed_samples: int = 0) -> None:
        """Engaged from t_ns; the blend from the follower lasts ``engagement_blend_duration`` (at
        least ``engagement_blend_min_samples`` sensor intervals), or only those intervals when the
        Kalman start was replayed over at least ``engagement_blend_duration`` of samples: the
        start-up transient the blend hides is then over."""
        if self.replay is not None:
            self.replay.clear()
        self.engaged = True
        self._engaged_ns = t_ns
        p, interval = self.params, self.observer.sample_interval
        self._blend_s = p.engagement_blend_duration
        if interval is not None and p.engagement_blend_duration > 0.0:
            intervals = p.engagement_blend_min_samples * interval
            replayed = replayed_samples * interval >= p.engagement_blend_duration
            self._blend_s = intervals if replayed else max(self._blend_s, intervals)
        self._count(
            'engagements', f't={t_ns} ns: engaged ({why}); blend from the follower {self._blend_s:.3f} s'
        )

    def _hint_confirmed(self) -> bool:
        """Engagement 'data', not engaged, still on the configured frequencies: True when the
        observer has predicted the samples better than the follower (``hint_confirmation_ratio``)."""
        p, observer, hold = self.params, self.observer, self.hold
        if self.engaged or hold is None or p.hint_confirmation_ratio <= 0.0 or p.engagement != 'data':
            return False
        if observer.w_c_from_data or not observer.harmonics_on or observer.resets:
            return False
        if min(observer.score.seconds, hold.score.seconds) < HINT_CONFIRMATION_S:
            return False
        interval = observer.sample_interval
        if interval is None or interval > AUTO_OBSERVER_INTERVAL:
            return False
        ratio = p.hint_confirmation_ratio
        return observer.score.mean_square < ratio * ratio * hold.score.mean_square

    def _blend_at(self, t_ns: int) -> tuple[float, float, float]:
        """The engagement blend's quintic sigma (and derivatives [1/s, 1/s^2]) at t_ns: 0 before
        engagement, 1 from the blend's duration after it (engagement_blend_duration, at least
        engagement_blend_min_samples sensor intervals)."""
        if self._engaged_ns is None:
            return (1.0, 0.0, 0.0) if self.engaged else (0.0, 0.0, 0.0)
        duration = self._blend_s
        if duration <= 0.0:
            return 1.0, 0.0, 0.0
        s, ds, dds = quintic_ramp((t_ns - self._engaged_ns) * 1e-9 / duration)
        return s, ds / duration, dds / (duration * duration)

    def _safe(
        self, theta: np.ndarray, dtheta: np.ndarray | None, reference: np.ndarray | None, count: bool = True
    ) -> ControlOutput:
        """Gravity compensation plus damping at ``theta``: holds the robot where it is."""
        if count:
            self.counters['safe_commands'] += 1
        tau = self.law.hold(theta, dtheta)
        if reference is None or not np.all(np.isfinite(reference)):
            reference = forward_kinematics(theta, self.phantom)
            if not np.all(np.isfinite(reference)):
                reference = np.zeros(3)
        return ControlOutput(tau=tau, reference=reference)

    def _count(self, name: str, message: str | None = None) -> None:
        self.counters[name] += 1
        if message is not None and len(self._messages) < MAX_MESSAGES:
            self._messages.append(message)


__all__ = [
    'COUNTER_NAMES',
    'OutputRegulator',
]
