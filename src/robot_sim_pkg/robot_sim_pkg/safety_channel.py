"""robot_sim's safety supervisor on ROS: its heart input, its diagnostics, its reset service.

``SafetyChannel`` owns what the supervisor (``core.safety_supervisor.SafetySupervisor``) needs
from the graph and gives back to it, created by ``RobotSim`` when ``safety.enabled``:

* ``/heart/poi`` (raw, ``cdr_codec.parse_point_stamped``) and ``/heart/end_of_data``: every sample
  goes to the supervisor in arrival (= stamp) order; the lockstep driver integrates step k only
  once ``heart_ready(t_k)`` -- a sample stamped after t_k arrived, or the end of data covers the
  last one -- the same rule as ``ControllerInputSync`` (the heart source publishes the watermark
  on every /clock), so the supervisor sees exactly the samples with stamp <= t_k, as the offline
  loop does.  A malformed message is counted (``safety_malformed_poi``). In wall-clock mode each
  sample carries its arrival time on the node clock (the plant's time base), so a sample stamped
  in the future of its arrival (the sensor's clock ahead) is not valid (``safety_envelope``).
* ``supervise(t_ns, tau, age_s, failed)``: the supervisor's filter for the plant's current state;
  events are logged (warning into a safe state, info out of it) and published.
* ``/diagnostics`` (diagnostic_msgs/DiagnosticArray, stamped with the step time): one
  ``DiagnosticStatus`` name ``safety_supervisor``, hardware_id ``phantom``, level OK in
  ``tracking``, ERROR in ``safe_state`` and ``latched``, message = the state, values ``cause``,
  ``events``, ``tip_poi_distance_m``, ``max_tip_poi_distance_m`` (floats as ``repr``); published
  on every state change and every ``safety.diagnostics_period`` of step time (the first at t_0).
* ``/safety/reset`` (std_srvs/srv/Trigger): resets a ``latched`` supervisor (refused, with the
  reason, while the controller has not been healthy for ``safety.healthy_time``).
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped
import numpy as np
from rclpy.node import Node
from std_msgs.msg import Header
from std_srvs.srv import Trigger

from tracking_common_pkg import topics
from tracking_common_pkg.cdr_codec import parse_point_stamped
from tracking_common_pkg.conversions import time_to_ns
from tracking_common_pkg.core.timing import NS_PER_S
from tracking_common_pkg.stats import NodeStats

from .core.phantom_plant import PhantomPlant
from .core.safety_supervisor import TRACKING, SafetySupervisor

STATUS_NAME = 'safety_supervisor'
HARDWARE_ID = 'phantom'


def diagnostics_msg(stamp_ns: int, supervisor: SafetySupervisor) -> DiagnosticArray:
    """The /diagnostics message for the supervisor's current state (module docstring)."""
    msg = DiagnosticArray()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(stamp_ns), NS_PER_S)
    msg.header.frame_id = topics.BASE_FRAME
    status = DiagnosticStatus()
    status.name, status.hardware_id = STATUS_NAME, HARDWARE_ID
    status.level = DiagnosticStatus.OK if supervisor.state == TRACKING else DiagnosticStatus.ERROR
    status.message = supervisor.state
    status.values = [
        KeyValue(key='cause', value=supervisor.cause),
        KeyValue(key='events', value=str(supervisor.counters['safety_events'])),
        KeyValue(key='tip_poi_distance_m', value=repr(float(supervisor.last_distance))),
        KeyValue(key='max_tip_poi_distance_m', value=repr(float(supervisor.max_distance))),
    ]
    msg.status = [status]
    return msg


class SafetyChannel:
    """See the module docstring. ``on_heart_data`` is called after each heart input (the driver's)."""

    def __init__(
        self,
        node: Node,
        supervisor: SafetySupervisor,
        plant: PhantomPlant,
        stats: NodeStats,
        *,
        wall_clock: bool = False,
    ) -> None:
        self.node = node
        self.wall_clock = wall_clock
        self.supervisor = supervisor
        self.plant = plant
        self.stats = stats
        self.on_heart_data = lambda: None
        self._last_heart_ns: int | None = None
        self._end_ns: int | None = None
        self._next_diagnostics_ns: int | None = None
        self._period_ns = round(supervisor.params.diagnostics_period * NS_PER_S)
        self._now_ns = 0
        stats.published[topics.DIAGNOSTICS] = 0
        stats.received.update({topics.HEART_POI: 0, topics.HEART_END_OF_DATA: 0})
        stats.counters['safety_malformed_poi'] = 0
        self.diagnostics_pub = node.create_publisher(DiagnosticArray, topics.DIAGNOSTICS, topics.STREAM_QOS)
        node.create_subscription(PointStamped, topics.HEART_POI, self._on_poi, topics.STREAM_QOS, raw=True)
        node.create_subscription(Header, topics.HEART_END_OF_DATA, self._on_end_of_data, topics.MARKER_QOS)
        node.create_service(Trigger, topics.SAFETY_RESET, self._on_reset)

    # -- heart input ------------------------------------------------------------------------
    def _on_poi(self, raw: bytes) -> None:
        self.stats.received[topics.HEART_POI] += 1
        try:
            stamp_ns, position = parse_point_stamped(raw)
        except ValueError:
            self.stats.counters['safety_malformed_poi'] += 1
            return
        if self._last_heart_ns is None or stamp_ns > self._last_heart_ns:
            self._last_heart_ns = stamp_ns
        arrival = self.node.get_clock().now().nanoseconds if self.wall_clock else None
        self.supervisor.add_poi(stamp_ns, position, arrival)
        self.on_heart_data()

    def _on_end_of_data(self, msg: Header) -> None:
        self.stats.received[topics.HEART_END_OF_DATA] += 1
        self._end_ns = time_to_ns(msg.stamp)
        self.on_heart_data()

    def heart_ready(self, t_ns: int) -> bool:
        """Every /heart/poi sample with stamp <= t_ns is here (``ControllerInputSync``'s rule)."""
        last = self._last_heart_ns
        if last is None:
            return False
        return last > t_ns or (self._end_ns is not None and last >= self._end_ns)

    # -- the command path -------------------------------------------------------------------
    def supervise(self, t_ns: int, tau, age_s: float, failed: bool) -> np.ndarray:
        theta, dtheta = self.plant.state
        out = self.supervisor.filter(t_ns, theta, dtheta, tau, command_age_s=age_s, controller_failed=failed)
        self._now_ns = t_ns
        logger = self.node.get_logger()
        for event in out.events:
            text = f'safety supervisor at t={event.t_ns * 1e-9:.3f} s: {event.kind}'
            if event.kind == TRACKING:
                logger.info(f'{text}: {event.detail}')
            else:
                logger.warning(
                    f'{text} (cause {event.cause}): {event.detail}; events = '
                    f'{self.supervisor.counters["safety_events"]}'
                )
        due = self._next_diagnostics_ns is None or t_ns >= self._next_diagnostics_ns
        if out.events or due:
            self.publish_diagnostics(t_ns)
            if due:
                self._next_diagnostics_ns = t_ns + self._period_ns
        return out.tau

    @property
    def last_step_ns(self) -> int:
        """Stamp of the last supervised step [ns] (0 before the first)."""
        return self._now_ns

    def publish_diagnostics(self, t_ns: int) -> None:
        self.diagnostics_pub.publish(diagnostics_msg(t_ns, self.supervisor))
        self.stats.published[topics.DIAGNOSTICS] += 1

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        accepted, why = self.supervisor.reset(self._now_ns)
        response.success, response.message = accepted, why
        self.node.get_logger().info(f'{topics.SAFETY_RESET}: {why}')
        if accepted:
            self.publish_diagnostics(self._now_ns)
        return response
