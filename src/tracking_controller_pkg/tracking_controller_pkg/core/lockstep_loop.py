"""The closed loop of the node graph, without ROS: the same cores called in the same order.

heart samples --> frequency estimator --> controller --> PHANToM plant, stepped exactly as the
lockstep graph steps them (docs/architecture.md, "Time"):

* step k has stamp t_k = round(k * 1e9 / control_rate) ns; the controller sees the plant state
  at t_k, the heart samples with stamp <= t_k, and every estimate whose boundary is due at t_k;
* the estimator fits boundary n (t_b = n * cycle) on the samples with stamp <= t_b, boundaries
  in order, one per boundary up to the last sample, as the estimator node does;
* a controller failure or non-finite torque is answered with the safe command
  (``gravity_hold_torque``), as ``TrackingControllerNode`` does;
* with a ``supervisor`` (``robot_sim_pkg.core.safety_supervisor.SafetySupervisor``, what robot_sim
  runs on every command), the command goes through it before the plant, with every heart sample
  it would have received (stamp <= t_k) and the controller's failure flag, as in robot_sim.

Because the ``ControllerInputSync`` hands the controller the same canonical batches the node
gets, the result equals the ROS graph's to the last bit for a deterministic controller (tested
to 1e-9 m in test/test_system_lockstep.py). This is the project's one lockstep loop: the offline
benchmarks, the controllers' closed-loop tests and the node test harness all run it.

The estimator is anything with ``add_samples`` and ``estimate`` (``Estimator``): the frequency
estimator core of heart_motion_pkg, or ``ScriptedEstimates`` / ``ConstantFrequencies`` here.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
import math
from typing import Protocol

import numpy as np

from robot_sim_pkg.core.phantom_model import PhantomParams, gravity_hold_torque
from robot_sim_pkg.core.safety_supervisor import SafetySupervisor
from tracking_common_pkg.core.synchronizer import ControllerInputSync
from tracking_common_pkg.core.timing import NS_PER_S, EstimateSchedule, seconds_to_ns, step_stamp_ns
from tracking_common_pkg.core.types import FrequencyEstimate

from .controller_protocol import TrackingController


class Estimator(Protocol):
    """Once-per-cycle frequency estimates from the heart samples (the frequency_estimator node's
    core): samples are added in stamp order, ``estimate(t_b)`` is asked once per boundary, in order,
    after every sample with stamp <= t_b was added."""

    def add_samples(self, stamps_ns: np.ndarray, positions: np.ndarray) -> None: ...

    def estimate(self, boundary_ns: int) -> FrequencyEstimate: ...


class Plant(Protocol):
    """The robot: the joint state at t_k, and ``step(tau)`` integrating [t_k, t_k+1] (returns
    the torque applied, after saturation)."""

    @property
    def state(self) -> tuple[np.ndarray, np.ndarray]: ...

    def step(self, tau: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class ScriptedEstimates:
    """An ``Estimator`` handing out given estimates, looked up by boundary stamp (an oracle, or what
    a test publishes on /heart/frequencies). A boundary without one is a ``ValueError``."""

    estimates: Sequence[FrequencyEstimate]

    def add_samples(self, stamps_ns: np.ndarray, positions: np.ndarray) -> None:
        pass

    def estimate(self, boundary_ns: int) -> FrequencyEstimate:
        for estimate in self.estimates:
            if estimate.stamp_ns == boundary_ns:
                return estimate
        raise ValueError(f'ScriptedEstimates: no estimate for boundary t_b={boundary_ns} ns')


@dataclass(frozen=True)
class ConstantFrequencies:
    """An ``Estimator`` that reports the same fitted w_r, w_c [rad/s] at every boundary."""

    w_r: float
    w_c: float

    def add_samples(self, stamps_ns: np.ndarray, positions: np.ndarray) -> None:
        pass

    def estimate(self, boundary_ns: int) -> FrequencyEstimate:
        return FrequencyEstimate(boundary_ns, self.w_r, self.w_c, 0.0, 'ok', 'fitted', 'fitted')


@dataclass(frozen=True)
class LoopConfig:
    """How to step the loop.

    Attributes:
        control_rate: Hz (robot_sim's and the controller's ``control_rate``).
        duration_s: simulated seconds; None runs to the last heart sample (as the runner does).
        schedule: estimator cycle and the latency with which controllers apply estimates.
    """

    control_rate: float = 1000.0
    duration_s: float | None = None
    schedule: EstimateSchedule = field(default_factory=EstimateSchedule)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.control_rate) and self.control_rate > 0.0):
            raise ValueError(f'LoopConfig.control_rate must be positive Hz, got {self.control_rate!r}')
        if self.duration_s is not None and not (math.isfinite(self.duration_s) and self.duration_s > 0.0):
            raise ValueError(f'LoopConfig.duration_s must be positive seconds, got {self.duration_s!r}')


@dataclass
class LoopResult:
    """Per step k: what robot_sim publishes at t_k and what the controller answers.

    Attributes:
        stamps_ns: (K,) t_k [ns].
        theta, dtheta: (K, 3) joint state at t_k [rad, rad/s].
        tau: (K, 3) commanded torque for [t_k, t_k+1] [N m].
        applied: (K, 3) torque the plant applied (saturated) [N m].
        reference: (K, 3) the controller's POI estimate at t_k [m] (NaN where it gave none).
        estimates: every estimate the estimator produced, in boundary order.
        counters: the controller's counters at the end, plus ``safe_commands`` (and the
            supervisor's ``safety_*`` counters when there is one).
        supervised: (K, 3) torque after the supervisor [N m] (None without one).
        safety_states: (K,) supervisor state after each step (None without one).
    """

    stamps_ns: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    tau: np.ndarray
    applied: np.ndarray
    reference: np.ndarray
    estimates: list[FrequencyEstimate]
    counters: dict[str, int]
    supervised: np.ndarray | None = None
    safety_states: list[str] | None = None


def step_count(duration_s: float, control_rate: float) -> int:
    """K = round(duration * rate): the number of steps robot_sim runs for ``duration``."""
    return int(round(duration_s * control_rate))


def run_lockstep(
    heart_stamps_ns: np.ndarray,
    heart_positions: np.ndarray,
    controller: TrackingController,
    plant: Plant,
    estimator: Estimator,
    config: LoopConfig,
    phantom: PhantomParams,
    supervisor: SafetySupervisor | None = None,
) -> LoopResult:
    """Run the closed loop.

    Args:
        heart_stamps_ns: (n,) sample stamps as heart_source publishes them [ns] (first at 0).
        heart_positions: (n, 3) POI positions as heart_source publishes them [m] (rest position added).
        controller: a controller core (``TrackingController``).
        plant: a ``PhantomPlant`` (or anything with ``state`` and ``step(tau)``).
        estimator: the frequency estimator core, ``ScriptedEstimates`` or ``ConstantFrequencies``.
        config: rates, duration and estimate schedule.
        phantom: the controller's robot model (for the safe command).
        supervisor: robot_sim's safety supervisor, fed every heart sample; None: commands go to
            the plant unsupervised.
    """
    stamps = np.asarray(heart_stamps_ns, dtype=np.int64)
    positions = np.asarray(heart_positions, dtype=float).reshape(-1, 3)
    if stamps.size == 0:
        raise ValueError('run_lockstep: no heart samples')
    if np.any(np.diff(stamps) <= 0):
        raise ValueError('run_lockstep: heart stamps must increase strictly')
    schedule = config.schedule
    last_ns = int(stamps[-1])
    duration = config.duration_s if config.duration_s is not None else last_ns * 1e-9
    n_steps = step_count(duration, config.control_rate)
    # Samples after the first one past the last step are never handed out (nor looked at: the
    # first one already completes every step's set), so they are not fed.
    last_step_ns = step_stamp_ns(max(n_steps - 1, 0), config.control_rate)
    n_fed = min(int(np.searchsorted(stamps, last_step_ns, side='right')) + 1, stamps.size)
    stamp_list = stamps[:n_fed].tolist()
    position_list = positions[:n_fed].tolist()
    sync = ControllerInputSync(schedule, strict=True)
    sync.add_heart_samples(stamp_list, position_list)
    sync.set_end_of_data(last_ns)
    last_boundary = schedule.last_boundary_at_or_before(last_ns)
    if supervisor is not None:
        for stamp_ns, poi in zip(stamp_list, position_list, strict=True):
            supervisor.add_poi(stamp_ns, poi)

    # Per step, Python floats where the values only travel (the plant's state, the supervised and
    # applied torques), in flat lists: arrays are built once at the end, with the same numbers.
    step_stamps: list[int] = []
    states: list[float] = []
    out_tau: list[float] = []
    out_reference = np.full((n_steps, 3), np.nan)
    out_applied: list[float] = []
    out_supervised: list[float] = []
    out_states: list[str] = []
    estimates: list[FrequencyEstimate] = []
    fed = 0  # samples handed to the estimator so far
    next_boundary = 1
    next_boundary_ns = schedule.boundary_ns(next_boundary)
    latency_ns = seconds_to_ns(schedule.latency_s)
    safe_commands = 0
    rate = config.control_rate
    isfinite = math.isfinite
    state_tuple = getattr(type(plant), 'state_tuple', None)  # a PhantomPlant: its state as floats
    step_values = getattr(plant, 'step_values', None)
    filter_values = supervisor.filter_values if supervisor is not None else None
    add_joint_state, next_step, controller_step = sync.add_joint_state, sync.next_step, controller.step
    for k in range(n_steps):
        t_k = int(round(k * NS_PER_S / rate))  # = step_stamp_ns(k, rate), inlined
        step_stamps.append(t_k)
        if state_tuple is not None:
            x = plant.state_tuple  # type: ignore[attr-defined]
            theta, dtheta = np.array(x[:3]), np.array(x[3:])
        else:
            theta, dtheta = plant.state
            theta = np.array(theta, dtype=float)
            dtheta = np.array(dtheta, dtype=float)
            x = tuple(theta.tolist() + dtheta.tolist())
        states.extend(x)
        add_joint_state(t_k, theta, dtheta, x)  # x: the same numbers as floats
        # Boundaries due at t_k: n <= last_boundary with boundary_ns(n) <= t_k - latency, i.e.
        # n <= min(schedule.due_index(t_k), last_boundary), without the search every step.
        while next_boundary <= last_boundary and next_boundary_ns <= t_k - latency_ns:
            boundary_ns = next_boundary_ns
            upto = int(np.searchsorted(stamps, boundary_ns, side='right'))
            if upto > fed:
                estimator.add_samples(stamps[fed:upto], positions[fed:upto])
                fed = upto
            estimate = estimator.estimate(boundary_ns)
            sync.add_estimate(estimate)
            estimates.append(estimate)
            next_boundary += 1
            next_boundary_ns = schedule.boundary_ns(next_boundary)
        inputs = next_step()
        if inputs is None:  # cannot happen with all inputs present; guard the contract
            raise RuntimeError(f'run_lockstep: step {k} not ready: {sync.waiting_for()}')
        try:
            output = controller_step(inputs)
            tau = np.asarray(output.tau, dtype=float).reshape(3)
            reference = np.asarray(output.reference, dtype=float).reshape(3)
        except Exception:  # same policy as TrackingControllerNode
            tau, reference = np.full(3, np.nan), np.full(3, np.nan)
        tau_values = tau.tolist()
        failed = not (isfinite(tau_values[0]) and isfinite(tau_values[1]) and isfinite(tau_values[2]))
        if failed:
            tau = gravity_hold_torque(theta, phantom)
            tau_values = tau.tolist()
            safe_commands += 1
        if filter_values is not None:
            assert supervisor is not None
            command = filter_values(t_k, x[:3], x[3:], tau_values, controller_failed=failed)
            out_supervised.extend(command)
            out_states.append(supervisor.state)
            command_values = list(command)
        else:
            command_values = tau_values
        if step_values is not None:
            applied = step_values(command_values)
        else:
            applied = tuple(np.asarray(plant.step(np.array(command_values)), dtype=float).reshape(3).tolist())
        out_tau.extend(tau_values)
        out_applied.extend(applied)
        out_reference[k] = reference
    counters = dict(getattr(controller, 'counters', {}))
    counters['safe_commands'] = safe_commands
    if supervisor is not None:
        counters.update(supervisor.counters)
    state_rows = np.array(states).reshape(n_steps, 6)
    return LoopResult(
        np.array(step_stamps, dtype=np.int64),
        state_rows[:, :3].copy(),
        state_rows[:, 3:].copy(),
        np.array(out_tau).reshape(n_steps, 3),
        np.array(out_applied).reshape(n_steps, 3),
        out_reference,
        estimates,
        counters,
        np.array(out_supervised).reshape(n_steps, 3) if supervisor is not None else None,
        out_states if supervisor is not None else None,
    )


__all__ = [
    'ConstantFrequencies',
    'Estimator',
    'LoopConfig',
    'LoopResult',
    'Plant',
    'ScriptedEstimates',
    'run_lockstep',
    'step_count',
]
