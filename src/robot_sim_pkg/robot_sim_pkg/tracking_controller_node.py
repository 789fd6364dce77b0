"""ROS plumbing shared by every tracking controller of the PHANToM (output regulator, MPC, ...).

It lives with the robot (like ros2_control's controller interface) because it needs the robot's
model: the forward kinematics for ``/tracking/error`` and gravity for the safe command.

``TrackingControllerNode`` subscribes to ``/heart/poi``, ``/heart/end_of_data``, ``/joint_states``
and ``/heart/frequencies``, converts and checks the messages, feeds a ``ControllerInputSync`` and,
for each complete control step, calls the controller core and publishes the stamped command on
``/effort_controller/commands`` and ``p(theta_k) - reference`` on ``/tracking/error``.

A subclass implements only ``make_controller()``: declare its own parameters, build its core from
``self.phantom`` (the controller's robot model) and ``self.control_rate``. The core never sees a
message, and a core that raises or returns a non-finite torque is answered by the safe command
(gravity compensation at the measured pose), logged and counted.

The per-step path builds no Python message objects: ``/joint_states`` and ``/heart/poi`` arrive
serialized and are read with ``serialized_messages.parse_joint_state`` and
``tracking_common_pkg.serialized.parse_point_stamped``
(the same floats rclpy would deserialise), and the command and ``/tracking/error`` are published
as bytes equal to rclpy's serialisation of ``command_to_msg`` / ``vector_msg``.
"""

from __future__ import annotations

import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped, Vector3Stamped
import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from tracking_common_pkg import topics
from tracking_common_pkg.cdr_codec import (
    StampedTripleTemplate,
    command_bytes,
    parse_joint_state,
    parse_point_stamped,
)
from tracking_common_pkg.conversions import command_to_msg, estimate_from_msg, time_to_ns
from tracking_common_pkg.core.synchronizer import ControllerInputSync
from tracking_common_pkg.core.timing import EstimateSchedule
from tracking_common_pkg.core.types import ControlOutput, StepInputs, TrackingController
from tracking_common_pkg.parameters import declare
from tracking_common_pkg.stats import NodeStats

from .core.kinematics import forward_kinematics
from .core.phantom_model import gravity_hold_torque


class TrackingControllerNode(Node):
    """Base node: see module docstring. Subclasses implement ``make_controller``."""

    def __init__(self, node_name: str, **kwargs) -> None:
        super().__init__(node_name, **kwargs)
        from .phantom_parameters import declare_phantom_parameters

        self.lockstep = declare(self, 'lockstep', True, 'Lockstep (deterministic) or wall-clock mode.')
        self.control_rate = declare(self, 'control_rate', 1000.0, 'Control rate [Hz].', low=1.0, high=20000.0)
        cycle = declare(self, 'estimator_cycle', 1.0, 'Frequency estimator cycle [s].', low=0.05, high=60.0)
        latency = declare(
            self,
            'estimate_latency',
            0.01,
            'Lockstep: an estimate for boundary t_b is applied from the first step >= t_b + this [s].',
            low=0.0,
            high=60.0,
        )
        self._min_command_subscribers = declare(
            self,
            'min_command_subscribers',
            1,
            'Wait for this many matched subscriptions on /effort_controller/commands before publishing.',
            low=0,
            high=64,
        )
        self._min_error_subscribers = declare(
            self,
            'min_error_subscribers',
            0,
            'Wait for this many matched subscriptions on /tracking/error before publishing.',
            low=0,
            high=64,
        )
        self._stats_file = declare(self, 'stats_file', '', 'Write JSON message counters here at shutdown.')
        self._stall_report_s = declare(
            self,
            'stall_report_period',
            5.0,
            'Lockstep: report what a waiting step needs after this many wall seconds.',
            low=0.1,
            high=3600.0,
        )
        self._counter_report_s = declare(
            self,
            'counter_report_period',
            5.0,
            'Log the controller counters that changed at most this often [wall s].',
            low=0.01,
            high=3600.0,
        )
        try:
            self.schedule = EstimateSchedule(cycle_s=cycle, latency_s=latency)
        except ValueError as exc:
            raise ValueError(f'{node_name}: {exc}') from None
        self.phantom = declare_phantom_parameters(self)
        self.stats = NodeStats(node_name)
        self.sync = ControllerInputSync(self.schedule, strict=self.lockstep)
        self.controller: TrackingController = self.make_controller()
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
        self.create_subscription(
            JointState, topics.JOINT_STATES, self._on_joint_state, topics.STREAM_QOS, raw=True
        )
        self.create_subscription(
            DiagnosticArray, topics.HEART_FREQUENCIES, self._on_frequencies, topics.LATCHED_QOS
        )
        self._gate_open = False
        self._waiting_since: float | None = None
        self.create_timer(0.01, self._on_housekeeping)
        self.get_logger().info(
            f'{"lockstep" if self.lockstep else "wall-clock"} controller at {self.control_rate:g} Hz, '
            f'estimates every {cycle:g} s applied {latency:g} s after each boundary'
        )

    # -- to implement ---------------------------------------------------------------------
    def make_controller(self) -> TrackingController:
        raise NotImplementedError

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
                self._command_pub.get_subscription_count() >= self._min_command_subscribers
                and self._error_pub.get_subscription_count() >= self._min_error_subscribers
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
        self._command_pub.publish(command_bytes((t0, t1, t2), inputs.stamp_ns))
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
        elif now - self._waiting_since > self._stall_report_s:
            self.get_logger().warning(f'lockstep step waiting for {self.sync.waiting_for()}')
            self._waiting_since = now

    def _report_counters(self, force: bool = False) -> None:
        """Log the counters that changed, at most every ``counter_report_period`` wall seconds."""
        now = time.monotonic()
        if not force and now < self._next_counter_report:
            return
        self._next_counter_report = now + self._counter_report_s
        counters = self.all_counters()
        changed = {k: v for k, v in counters.items() if v and self._reported_counters.get(k) != v}
        if changed:
            self.get_logger().info('counters: ' + ', '.join(f'{k}={v}' for k, v in sorted(changed.items())))
            self._reported_counters.update(changed)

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
        self.stats.write(self._stats_file, self.all_counters())
        super().destroy_node()
