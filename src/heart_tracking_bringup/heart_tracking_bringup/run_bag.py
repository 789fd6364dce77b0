"""Read a recorded run bag (rosbag2, MCAP or SQLite) into numpy arrays, with rosbags only (no rclpy).

Every time below is the message's own stamp in seconds (sim time in lockstep, t = 0 at the first
heart sample). Topics missing from the bag give empty arrays.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from tracking_common_pkg import topics

_TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


class RunBagError(ValueError):
    """A run bag that cannot be read or has a topic of the wrong type."""


def stamp_s(stamp) -> float:
    return int(stamp.sec) + int(stamp.nanosec) * 1e-9


def stamp_ns(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def command_stamp_ns(msg) -> int | None:
    """The lockstep stamp of a Float64MultiArray command (``layout.dim[0].label = 'effort@<ns>'``)."""
    if msg.layout.dim and '@' in msg.layout.dim[0].label:
        try:
            return int(msg.layout.dim[0].label.split('@', 1)[1])
        except ValueError:
            return None
    return None


@dataclass
class RunRecord:
    """The arrays of one run bag (see module docstring for times). Shapes: (n,) times, (n, 3) vectors."""

    path: Path
    heart_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    heart_p: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    heart_log_t: np.ndarray = field(default_factory=lambda: np.zeros(0))  # bag log times [s]
    joint_log_t: np.ndarray = field(default_factory=lambda: np.zeros(0))  # /joint_states log times [s]
    truth_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    truth_p: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    freq_truth_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    freq_truth: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    estimate_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    estimate_w: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    estimate_status: list[str] = field(default_factory=list)
    joint_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    theta: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    dtheta: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    effort: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    tip_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tip: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    command_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    tau: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    error_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    error: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    clock_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    safety_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    safety_state: list[str] = field(default_factory=list)
    safety_cause: list[str] = field(default_factory=list)
    safety_events: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    end_of_data_t: float = math.nan
    counts: dict[str, int] = field(default_factory=dict)

    def step_torques(self) -> tuple[np.ndarray, np.ndarray]:
        """(theta, tau) paired by stamp: the joint state at t_k and the command stamped t_k."""
        if self.command_t.size == 0 or self.joint_t.size == 0:
            return np.zeros((0, 3)), np.zeros((0, 3))
        joint_ns = np.round(self.joint_t * 1e9).astype(np.int64)
        command_ns = np.round(self.command_t * 1e9).astype(np.int64)
        _, ji, ci = np.intersect1d(joint_ns, command_ns, assume_unique=False, return_indices=True)
        return self.theta[ji], self.tau[ci]


def _check_types(reader: Reader, path: Path) -> None:
    for conn in reader.connections:
        want = topics.TOPIC_TYPES.get(conn.topic)
        if want is not None and conn.msgtype != want:
            raise RunBagError(f'{path}: topic {conn.topic} has type {conn.msgtype}, expected {want}')


def read_run_bag(path: str | Path, only: tuple[str, ...] | None = None) -> RunRecord:
    """Read every topic of the graph (or those in ``only``) from the bag directory ``path``;
    raises ``RunBagError``."""
    path = Path(path)
    if not (path / 'metadata.yaml').is_file():
        raise RunBagError(f'{path}: not a rosbag2 directory (no metadata.yaml)')
    rows: dict[str, list] = {name: [] for name in topics.TOPIC_TYPES}
    heart_log_ns: list[int] = []  # lockstep: the stamps; wall clock: when the recorder received them
    joint_log_ns: list[int] = []
    try:
        with Reader(path) as reader:
            _check_types(reader, path)
            record = RunRecord(path=path)
            names = topics.TOPIC_TYPES if only is None else set(only) & set(topics.TOPIC_TYPES)
            wanted = [c for c in reader.connections if c.topic in names]
            for conn, log_ns, raw in reader.messages(connections=wanted):
                rows[conn.topic].append(_TYPESTORE.deserialize_cdr(raw, conn.msgtype))
                if conn.topic == topics.HEART_POI:
                    heart_log_ns.append(log_ns)
                elif conn.topic == topics.JOINT_STATES:
                    joint_log_ns.append(log_ns)
    except RunBagError:
        raise
    except Exception as exc:  # rosbags raises several types for damaged bags
        raise RunBagError(f'{path}: cannot read bag ({type(exc).__name__}: {exc})') from exc
    record.counts = {name: len(msgs) for name, msgs in rows.items() if msgs}
    _fill(record, rows)
    record.heart_log_t = np.array(heart_log_ns, dtype=float) * 1e-9
    record.joint_log_t = np.array(joint_log_ns, dtype=float) * 1e-9
    return record


def _points(msgs) -> tuple[np.ndarray, np.ndarray]:
    t = np.array([stamp_s(m.header.stamp) for m in msgs], dtype=float)
    p = np.array([[m.point.x, m.point.y, m.point.z] for m in msgs], dtype=float).reshape(-1, 3)
    return t, p


def _vectors(msgs) -> tuple[np.ndarray, np.ndarray]:
    t = np.array([stamp_s(m.header.stamp) for m in msgs], dtype=float)
    v = np.array([[m.vector.x, m.vector.y, m.vector.z] for m in msgs], dtype=float).reshape(-1, 3)
    return t, v


def _estimate_values(msg) -> tuple[float, float, str]:
    for status in msg.status:
        if status.name == 'frequency_estimator':
            values = {kv.key: kv.value for kv in status.values}
            try:
                return float(values['w_r']), float(values['w_c']), status.message
            except (KeyError, ValueError):
                return math.nan, math.nan, status.message
    return math.nan, math.nan, 'unavailable'


def _safety_values(msg) -> tuple[str, str, int] | None:
    """(state, cause, events) of robot_sim's ``safety_supervisor`` status, or None."""
    for status in msg.status:
        if status.name == 'safety_supervisor':
            values = {kv.key: kv.value for kv in status.values}
            try:
                events = int(values.get('events', '0'))
            except ValueError:
                events = 0
            return status.message, values.get('cause', ''), events
    return None


def _fill_safety(record: RunRecord, msgs: list) -> None:
    parsed = [(stamp_s(m.header.stamp), _safety_values(m)) for m in msgs]
    parsed = [(t, v) for t, v in parsed if v is not None]
    record.safety_t = np.array([t for t, _ in parsed], dtype=float)
    record.safety_state = [v[0] for _, v in parsed]
    record.safety_cause = [v[1] for _, v in parsed]
    record.safety_events = np.array([v[2] for _, v in parsed], dtype=np.int64)


def _fill(record: RunRecord, rows: dict[str, list]) -> None:
    _fill_safety(record, rows[topics.DIAGNOSTICS])
    record.heart_t, record.heart_p = _points(rows[topics.HEART_POI])
    record.truth_t, record.truth_p = _points(rows[topics.HEART_POI_TRUTH])
    record.tip_t, record.tip = _points(rows[topics.ROBOT_TIP])
    t, v = _vectors(rows[topics.HEART_FREQUENCIES_TRUTH])
    record.freq_truth_t, record.freq_truth = t, v[:, :2]
    record.error_t, record.error = _vectors(rows[topics.TRACKING_ERROR])
    estimates = rows[topics.HEART_FREQUENCIES]
    record.estimate_t = np.array([stamp_s(m.header.stamp) for m in estimates], dtype=float)
    parsed = [_estimate_values(m) for m in estimates]
    record.estimate_w = np.array([[p[0], p[1]] for p in parsed], dtype=float).reshape(-1, 2)
    record.estimate_status = [p[2] for p in parsed]
    joints = rows[topics.JOINT_STATES]
    record.joint_t = np.array([stamp_s(m.header.stamp) for m in joints], dtype=float)

    def _joint_field(name: str) -> np.ndarray:
        out = np.full((len(joints), 3), math.nan)
        for i, m in enumerate(joints):
            values = np.asarray(getattr(m, name), dtype=float)
            if values.size == 3:
                out[i] = values
        return out

    record.theta, record.dtheta, record.effort = (_joint_field(n) for n in ('position', 'velocity', 'effort'))
    commands = rows[topics.EFFORT_COMMANDS]
    stamps = [command_stamp_ns(m) for m in commands]
    keep = [i for i, s in enumerate(stamps) if s is not None and len(commands[i].data) == 3]
    record.command_t = np.array([stamps[i] * 1e-9 for i in keep], dtype=float)
    record.tau = np.array([np.asarray(commands[i].data, dtype=float) for i in keep]).reshape(-1, 3)
    record.clock_t = np.array([stamp_s(m.clock) for m in rows[topics.CLOCK]], dtype=float)
    if rows[topics.HEART_END_OF_DATA]:
        record.end_of_data_t = stamp_s(rows[topics.HEART_END_OF_DATA][-1].stamp)


def bag_payloads(path: str | Path) -> dict[str, list[bytes]]:
    """Raw CDR payloads per topic in recorded order (for determinism checks)."""
    out: dict[str, list[bytes]] = {}
    with Reader(Path(path)) as reader:
        for conn, _, raw in reader.messages():
            out.setdefault(conn.topic, []).append(bytes(raw))
    return out
