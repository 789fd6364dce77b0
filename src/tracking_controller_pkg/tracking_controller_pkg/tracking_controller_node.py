"""The controller node base: every tracking controller of the PHANToM is a subclass.

Like ros2_control's controller interface it is a package of its own; it needs the robot's model
(``robot_sim_pkg``) for the forward kinematics of ``/tracking/error`` and for the safe command.

``TrackingControllerNode`` subscribes to ``/heart/poi``, ``/heart/end_of_data``, ``/joint_states``
and ``/heart/frequencies``, converts and checks the messages, feeds a ``ControllerInputSync`` and,
for each complete control step, calls the controller core and publishes the stamped command on
``/effort_controller/commands`` and ``p(theta_k) - reference`` on ``/tracking/error``.

A subclass is declarative (README.md of this package, "Add a controller")::

    class MyControllerNode(TrackingControllerNode):
        spec = ControllerSpec('my_controller', MyParams)      # + presets=, preset_fields=, ...

        def build_controller(self, params: MyParams) -> MyController:
            return MyController(params, self.phantom)

The base declares the node-level parameters (``ControllerNodeParams``), the robot model
(``phantom.*``) and the core's parameter dataclass from its ``parameter()`` field metadata (with a
``mode`` selector and ``<mode>.*`` blocks when the spec has presets), builds the core, logs
``describe_controller`` and, if the core has ``pop_messages()``, logs and counts its messages.
The core never sees a message, and a core that raises or returns a non-finite torque is answered
by the safe command (gravity compensation at the measured pose), logged, counted and labelled
``safe@<stamp>`` so robot_sim's safety supervisor takes over (cause ``controller_failure``).

The per-step path builds no Python message objects: ``/joint_states`` and ``/heart/poi`` arrive
serialized and are read with ``tracking_common_pkg.cdr_codec.parse_joint_state`` and
``parse_point_stamped`` (the same floats rclpy would deserialise), and the command and ``/tracking/error`` are published
as bytes equal to rclpy's serialisation of ``command_to_msg`` / ``vector_msg``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields, is_dataclass
import math
import sys
import time
from typing import Any, ClassVar

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, Vector3Stamped
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from robot_sim_pkg.core.kinematics import forward_kinematics
from robot_sim_pkg.core.phantom_model import PhantomParams, gravity_hold_torque
from robot_sim_pkg.phantom_parameters import declare_phantom_parameters
from tracking_common_pkg import topics
from tracking_common_pkg.cdr_codec import (
    StampedTripleTemplate,
    command_bytes,
    parse_joint_state,
    parse_point_stamped,
)
from tracking_common_pkg.conversions import command_to_msg, estimate_from_msg, time_to_ns
from tracking_common_pkg.core.parameter_fields import parameter_fields
from tracking_common_pkg.core.synchronizer import ControllerInputSync
from tracking_common_pkg.core.types import ControlOutput, StepInputs
from tracking_common_pkg.parameters import declare_dataclass, declare_with_presets
from tracking_common_pkg.stats import NodeStats

from .controller_node_params import ControllerNodeParams
from .core.controller_protocol import TrackingController

#: Core messages logged per tick at most (the rest are counted only).
MAX_MESSAGES_PER_TICK = 5


@dataclass(frozen=True)
class ControllerSpec:
    """What a controller node declares about its core.

    Attributes:
        node_name: the node's (and executable's and module's) name.
        params: the core's frozen parameter dataclass; its ``parameter()`` fields become the
            node's parameters, with their defaults, descriptions, units and ranges.
        presets: mode name -> values of ``preset_fields`` (a mapping or a ``params`` instance);
            with presets the node has a ``mode`` parameter and one ``<mode>.*`` block per mode
            (``declare_with_presets``); the first mode is the default. None: no modes.
        preset_fields: the fields that differ per mode; the other parameter fields are shared.
        node_fields: non-parameter fields of ``params`` filled from the node-level parameters of
            the same name (``ControllerNodeParams``, e.g. ``control_rate``), when ``params`` has them.
        robot_defaults: defaults that depend on the robot model (``phantom``), e.g. torque limits.
    """

    node_name: str
    params: type
    presets: Mapping[str, Any] | None = None
    preset_fields: tuple[str, ...] = ()
    node_fields: tuple[str, ...] = ('control_rate',)
    robot_defaults: Callable[[PhantomParams], Mapping[str, Any]] | None = None

    def __post_init__(self) -> None:
        if not is_dataclass(self.params):
            raise TypeError(f'ControllerSpec.params must be a dataclass, got {self.params!r}')
        if bool(self.presets) != bool(self.preset_fields):
            raise ValueError('ControllerSpec: give presets and preset_fields together')
        node_names = {f.name for f, _ in parameter_fields(ControllerNodeParams)}
        unknown = set(self.node_fields) - node_names
        if unknown:
            raise ValueError(
                f'ControllerSpec.node_fields {sorted(unknown)} are not ControllerNodeParams fields'
            )


class TrackingControllerNode(Node):
    """Base node: see module docstring. Subclasses set ``spec`` and implement ``build_controller``."""

    spec: ClassVar[ControllerSpec]

    def __init__(self, **kwargs) -> None:
        spec = self.spec
        super().__init__(spec.node_name, **kwargs)
        self.node_params = declare_dataclass(self, ControllerNodeParams)
        self.lockstep = self.node_params.lockstep
        self.control_rate = self.node_params.control_rate
        try:
            self.schedule = self.node_params.schedule
        except ValueError as exc:
            raise ValueError(f'{spec.node_name}: {exc}') from None
        self.phantom = declare_phantom_parameters(self)
        self.stats = NodeStats(spec.node_name)
        self.sync = ControllerInputSync(self.schedule, strict=self.lockstep)
        self.mode, self.params = self._declare_core_parameters()
        try:
            self.controller: TrackingController = self.build_controller(self.params)
        except ValueError as exc:
            raise ValueError(f'{spec.node_name}: {exc}') from None
        self.get_logger().info(self.describe_controller(self.params, self.mode))
        self._reported_counters: dict[str, int] = {}
        self._next_counter_report = 0.0

        self._command_pub = self.create_publisher(
            type(command_to_msg((0.0, 0.0, 0.0), 0)), topics.EFFORT_COMMANDS, topics.STREAM_QOS
        )
        self._error_pub = self.create_publisher(Vector3Stamped, topics.TRACKING_ERROR, topics.STREAM_QOS)
        self._error_template = StampedTripleTemplate(Vector3Stamped, topics.BASE_FRAME)
        # Raw (serialized) hot-path subscriptions: no Python message objects per step.
        self.create_subscription(PointStamped, topics.HEART_POI, self._on_poi, topics.STREAM_QOS, raw=True)
        self.create_subscription(Header, topics.HEART_END_OF_DATA, self._on_end_of_data, topics.MARKER_QOS)
        # Lockstep answers every state; the wall clock only the newest (topics.LATEST_QOS).
        joint_qos = topics.STREAM_QOS if self.lockstep else topics.LATEST_QOS
        self.create_subscription(JointState, topics.JOINT_STATES, self._on_joint_state, joint_qos, raw=True)
        self.create_subscription(
            DiagnosticArray, topics.HEART_FREQUENCIES, self._on_frequencies, topics.LATCHED_QOS
        )
        self._gate_open = False
        self._waiting_since: float | None = None
        self.create_timer(0.01, self._on_housekeeping)
        if callable(getattr(self.controller, 'pop_messages', None)):
            self.create_timer(0.05, self._log_core_messages)
        p = self.node_params
        self.get_logger().info(
            f'{"lockstep" if self.lockstep else "wall-clock"} controller at {self.control_rate:g} Hz, '
            f'estimates every {p.estimator_cycle:g} s applied {p.estimate_latency:g} s after each boundary'
        )
        self.get_logger().info(
            f'steps on each {topics.JOINT_STATES} from robot_sim, with the samples of {topics.HEART_POI} '
            f'(heart_source) and the estimates on {topics.HEART_FREQUENCIES} (frequency_estimator); '
            f'publishes once {p.min_command_subscribers} subscriber(s) on {topics.EFFORT_COMMANDS} '
            f'(min_command_subscribers) and {p.min_error_subscribers} on {topics.TRACKING_ERROR} '
            '(min_error_subscribers) are matched'
            + ('; lockstep: -p lockstep:=false for the wall clock' if self.lockstep else '')
        )

    # -- to implement ---------------------------------------------------------------------
    def build_controller(self, params: Any) -> TrackingController:
        """The core from its validated parameters (and ``self.phantom``, ``self.control_rate``)."""
        raise NotImplementedError

    def describe_controller(self, params: Any, mode: str | None) -> str:
        """One log line about the built controller (override for a shorter, richer one)."""
        mode_text = f' ({mode} mode)' if mode is not None else ''
        values = ', '.join(f'{f.name}={getattr(params, f.name)!r}' for f, _ in parameter_fields(params))
        return f'{type(self.controller).__name__}{mode_text}: {values}'

    # -- parameters -----------------------------------------------------------------------
    def _declare_core_parameters(self) -> tuple[str | None, Any]:
        spec = self.spec
        names = {f.name for f in fields(spec.params)}
        fixed = {name: getattr(self.node_params, name) for name in spec.node_fields if name in names}
        defaults = dict(spec.robot_defaults(self.phantom)) if spec.robot_defaults else None
        if spec.presets:
            return declare_with_presets(
                self,
                spec.params,
                spec.presets,
                preset_fields=spec.preset_fields,
                default_mode=next(iter(spec.presets)),
                fixed=fixed,
                defaults=defaults,
            )
        return None, declare_dataclass(self, spec.params, defaults=defaults, fixed=fixed)

    # -- message callbacks: convert, check, buffer ----------------------------------------
    def _on_poi(self, raw: bytes) -> None:
        self.stats.received[topics.HEART_POI] += 1
        try:
            stamp_ns, position = parse_point_stamped(raw)
        except Exception:
            self.stats.counters['malformed_poi'] += 1
            self._warn_once('poi_malformed', '/heart/poi message could not be deserialised; counted')
            return
        if not self.sync.add_heart_sample(stamp_ns, position):
            self._warn_once(
                'heart',
                f'rejected /heart/poi sample at {stamp_ns} ns (non-finite or not after the '
                'previous stamp); counted',
            )
        self._drain()

    def _on_end_of_data(self, msg: Header) -> None:
        self.stats.received[topics.HEART_END_OF_DATA] += 1
        self.sync.set_end_of_data(time_to_ns(msg.stamp))
        self._drain()

    def _on_frequencies(self, msg: DiagnosticArray) -> None:
        self.stats.received[topics.HEART_FREQUENCIES] += 1
        try:
            estimate = estimate_from_msg(msg)
        except ValueError as exc:
            self.stats.counters['malformed_estimates'] += 1
            self.get_logger().error(str(exc))
            return
        self.sync.add_estimate(estimate)
        self._drain()

    def _on_joint_state(self, raw: bytes) -> None:
        self.stats.received[topics.JOINT_STATES] += 1
        try:
            stamp_ns, position, velocity = parse_joint_state(raw)
        except Exception:
            self.stats.counters['malformed_joint_states'] += 1
            self._warn_once('joint_malformed', '/joint_states message could not be deserialised; counted')
            return
        if len(position) != 3 or len(velocity) != 3:
            self.stats.counters['malformed_joint_states'] += 1
            self._warn_once(
                'joint_length',
                f'/joint_states needs 3 positions and 3 velocities, got '
                f'{len(position)} and {len(velocity)}; counted',
            )
            return
        if not self.sync.add_joint_state(stamp_ns, position, velocity):
            self._warn_once('joint', '/joint_states rejected (non-finite or stamp not increasing); counted')
            return
        if not self.lockstep:
            self.sync.drop_stale_joint_states()
        self._drain()

    # -- stepping ---------------------------------------------------------------------------
    def _gates_ready(self) -> bool:
        if not self._gate_open:
            self._gate_open = (
                self._command_pub.get_subscription_count() >= self.node_params.min_command_subscribers
                and self._error_pub.get_subscription_count() >= self.node_params.min_error_subscribers
            )
        return self._gate_open

    def _drain(self) -> None:
        if not self._gates_ready():
            return
        while (inputs := self.sync.next_step()) is not None:
            self._compute_and_publish(inputs)
        self._waiting_since = None

    def _safe_torque(self, theta: np.ndarray) -> np.ndarray:
        return gravity_hold_torque(theta, self.phantom)

    def _compute_and_publish(self, inputs: StepInputs) -> None:
        try:
            out: ControlOutput = self.controller.step(inputs)
            tau = np.asarray(out.tau, dtype=float).reshape(3)
            reference = np.asarray(out.reference, dtype=float).reshape(3)
        except Exception as exc:
            self.stats.counters['controller_exceptions'] += 1
            self.get_logger().error(
                f'controller core failed at t={inputs.stamp_ns} ns: {exc!r}; safe command'
            )
            tau, reference = self._safe_torque(inputs.theta), np.full(3, math.nan)
            failed = True
        else:
            failed = False
        isfinite = math.isfinite
        t0, t1, t2 = tau.tolist()
        if not (isfinite(t0) and isfinite(t1) and isfinite(t2)):
            self.stats.counters['non_finite_torques'] += 1
            self._warn_once(
                'tau',
                f'controller returned a non-finite torque at t={inputs.stamp_ns} ns; '
                'safe command (gravity compensation); counted',
            )
            tau = self._safe_torque(inputs.theta)
            t0, t1, t2 = tau.tolist()
            failed = True
        # A failure's fallback is labelled safe@<stamp>: robot_sim's safety supervisor acts on it.
        self._command_pub.publish(command_bytes((t0, t1, t2), inputs.stamp_ns, failed))
        self.stats.published[topics.EFFORT_COMMANDS] += 1
        r0, r1, r2 = reference.tolist()
        if isfinite(r0) and isfinite(r1) and isfinite(r2):
            error = forward_kinematics(inputs.theta, self.phantom) - reference
            self._error_pub.publish(self._error_template.pack(inputs.stamp_ns, error.tolist()))
            self.stats.published[topics.TRACKING_ERROR] += 1

    def _on_housekeeping(self) -> None:
        self._drain()
        self._report_counters()
        if not self.lockstep or self.sync.pending_joint_states == 0:
            self._waiting_since = None
            return
        now = time.monotonic()
        if self._waiting_since is None:
            self._waiting_since = now
        elif now - self._waiting_since > self.node_params.stall_report_period:
            self.get_logger().warning(f'lockstep step waiting for {self.sync.waiting_for()}')
            self._waiting_since = now

    def _report_counters(self, force: bool = False) -> None:
        """Log the counters that changed, at most every ``counter_report_period`` wall seconds."""
        now = time.monotonic()
        if not force and now < self._next_counter_report:
            return
        self._next_counter_report = now + self.node_params.counter_report_period
        counters = self.all_counters()
        changed = {k: v for k, v in counters.items() if v and self._reported_counters.get(k) != v}
        if changed:
            text = 'counters: ' + ', '.join(f'{k}={v}' for k, v in sorted(changed.items()))
            if self.context.ok():
                self.get_logger().info(text)
            else:  # at shutdown after SIGINT: no logging (rosout) once the context is invalid
                print(f'[{self.get_name()}] {text}', file=sys.stderr, flush=True)
            self._reported_counters.update(changed)

    def _log_core_messages(self) -> None:
        """Log the core's messages about rejected or adjusted inputs (a few per tick) and count them."""
        messages = self.controller.pop_messages()
        if not messages:
            return
        self.stats.counters['core_messages'] += len(messages)
        for text in messages[:MAX_MESSAGES_PER_TICK]:
            self.get_logger().warning(text)
        if len(messages) > MAX_MESSAGES_PER_TICK:
            self.get_logger().warning(f'... and {len(messages) - MAX_MESSAGES_PER_TICK} more (see counters)')

    def _warn_once(self, key: str, text: str) -> None:
        self.stats.counters[f'warned_{key}'] += 1
        if self.stats.counters[f'warned_{key}'] == 1:
            self.get_logger().warning(text + ' (further ones only counted)')

    def all_counters(self) -> dict[str, int]:
        counters = dict(getattr(self.controller, 'counters', {}))
        counters.update(self.sync.counters.as_dict())
        return counters

    def destroy_node(self) -> None:
        self._report_counters(force=True)
        self.stats.write(self.node_params.stats_file, self.all_counters())
        super().destroy_node()
