"""Foreign publishers on an experiment's topics: found at start-up, named, and the run stopped.

A ``ros2 run heart_motion_pkg heart_source`` someone started by hand on the run's ROS_DOMAIN_ID
would answer the run's ``/clock`` and publish into its ``/heart/poi``. The runner therefore keeps
one DDS participant of its own (no publishers, no subscriptions: it changes no start-up gate)
that reads the ROS graph (``get_publishers_info_by_topic``) on the topics the run's nodes feed
each other, and tells the run's own endpoints from foreign ones by process:

* Fast DDS (``rmw_fastrtps_cpp``, this workspace's RMW): an endpoint's GID is its RTPS GUID, whose
  prefix bytes 4-5 are the low 16 bits of the publishing process id (little endian, after the
  vendor id 01.0f and the host id). An endpoint whose process is not one the runner started is
  foreign, whatever its node name (a foreign ``heart_source`` has the same name as ours).
* Any other RMW: by node name and count (a node name that does not publish the topic in our
  graph, or more endpoints of that name than the graph has, is foreign).

Limitation (Fast DDS): a foreign process whose pid has the same low 16 bits as one of ours is not
told apart (the GUID holds no more of the pid).
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
import os
from pathlib import Path
import time

from tracking_common_pkg.ros_env import DDS_PROFILES_ENV, use_dds_profiles

from .experiment import ExperimentError

#: What rmw reports as the node of an endpoint whose participant's ROS graph info is not yet known.
UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'
#: How long a foreign endpoint may stay unnamed before it is reported without its node name [s].
NAME_WAIT_S = 2.0
#: Fast DDS's RTPS vendor id (first two bytes of every GUID prefix it creates).
FASTDDS_VENDOR = b'\x01\x0f'


class ForeignParticipantError(ExperimentError):
    """A publisher on the run's topics that the runner did not start (exit 2)."""


def watched_topics(controller: str) -> dict[str, tuple[str, ...]]:
    """Topic -> the run's nodes that publish it (the inputs of the lockstep graph)."""
    from tracking_common_pkg import topics

    return {
        topics.CLOCK: ('robot_sim',),
        topics.HEART_POI: ('heart_source',),
        topics.HEART_END_OF_DATA: ('heart_source',),
        topics.HEART_FREQUENCIES: ('frequency_estimator',),
        topics.JOINT_STATES: ('robot_sim',),
        topics.EFFORT_COMMANDS: (controller,),
    }


def fastdds_pid16(gid: bytes) -> int | None:
    """Low 16 bits of the process id in a Fast DDS endpoint GID, None for another vendor."""
    gid = bytes(gid)
    if len(gid) < 6 or gid[:2] != FASTDDS_VENDOR:
        return None
    return gid[4] | (gid[5] << 8)


def process_candidates(pid16: int) -> list[int]:
    """Live process ids whose low 16 bits are ``pid16`` (to name the foreign process to the user)."""
    out = []
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit() and int(entry.name) & 0xFFFF == pid16:
            out.append(int(entry.name))
    return sorted(out)


def _command_line(pid: int) -> str:
    try:
        raw = Path(f'/proc/{pid}/cmdline').read_bytes()
    except OSError:
        return ''
    return ' '.join(part.decode(errors='replace') for part in raw.split(b'\0') if part)[:120]


def foreign_publishers(
    endpoints: Mapping[str, list], expected: Mapping[str, tuple[str, ...]], own_pids: Collection[int]
) -> list[str]:
    """The foreign publishers among ``endpoints`` (topic -> TopicEndpointInfo list), one line per node."""
    own16 = {pid & 0xFFFF for pid in own_pids}
    found: dict[tuple[str, str], list[str]] = {}
    for topic, infos in endpoints.items():
        allowed = expected.get(topic, ())
        by_name: dict[str, int] = {}
        for info in infos:
            name = info.node_name
            full = f'{info.node_namespace.rstrip("/")}/{name}'
            pid16 = fastdds_pid16(info.endpoint_gid)
            if pid16 is not None:
                if pid16 in own16:
                    continue
                pids = process_candidates(pid16)
                where = (
                    f'pid {pids[0]}: {_command_line(pids[0])}'
                    if len(pids) == 1
                    else f'process id = {pid16} mod 65536'
                )
                found.setdefault((full, where), []).append(topic)
                continue
            by_name[name] = by_name.get(name, 0) + 1
            if name not in allowed or by_name[name] > 1:
                found.setdefault((full, 'not started by this run'), []).append(topic)
    return [f"node '{full}' publishes {', '.join(t)} ({where})" for (full, where), t in found.items()]


class GraphGuard:
    """A graph-reading participant on ``domain_id``; ``check(own_pids)`` raises ForeignParticipantError."""

    def __init__(self, domain_id: int, controller: str) -> None:
        import rclpy
        from rclpy.signals import SignalHandlerOptions

        self.domain_id = domain_id
        self.expected = watched_topics(controller)
        self._unnamed_since: float | None = None
        self.context = rclpy.Context()
        # rcl reads the discovery range from this process's environment at init: keep the guard
        # on loopback like every node of the run, then restore the caller's environment.
        saved = {
            k: os.environ.get(k)
            for k in ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_STATIC_PEERS', *DDS_PROFILES_ENV)
        }
        os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        os.environ.pop('ROS_STATIC_PEERS', None)
        use_dds_profiles(os.environ)
        try:
            rclpy.init(
                context=self.context, domain_id=domain_id, signal_handler_options=SignalHandlerOptions.NO
            )
        finally:
            for key, value in saved.items():
                if value is None:
                    os.environ.pop(key, None)
                else:
                    os.environ[key] = value
        self.node = rclpy.create_node(
            f'cardiac_graph_guard_{os.getpid()}',
            context=self.context,
            enable_rosout=False,
            start_parameter_services=False,
            use_global_arguments=False,
        )

    def check(self, own_pids: Collection[int]) -> None:
        endpoints = {topic: self.node.get_publishers_info_by_topic(topic) for topic in self.expected}
        found = foreign_publishers(endpoints, self.expected, own_pids)
        if not found:
            self._unnamed_since = None
            return
        # DDS discovers an endpoint before the ROS graph names its node: give the name a moment.
        if any(UNKNOWN_NODE in line for line in found):
            now = time.monotonic()
            self._unnamed_since = self._unnamed_since or now
            if now - self._unnamed_since < NAME_WAIT_S:
                return
        raise ForeignParticipantError(
            f'foreign participant on ROS_DOMAIN_ID {self.domain_id}: '
            + '; '.join(found)
            + '. It was not started by this run and would mix into the experiment: stop it, '
            'or run on another ROS_DOMAIN_ID (unset ROS_DOMAIN_ID to get a free one).'
        )

    def close(self) -> None:
        try:
            self.node.destroy_node()
        finally:
            self.context.try_shutdown()
