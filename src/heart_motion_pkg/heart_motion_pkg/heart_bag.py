"""Heart bags: rosbag2 directories (metadata.yaml + one .mcap), MCAP storage, Jazzy types, CDR.

Topics (docs/architecture.md): ``/heart/poi`` (geometry_msgs/PointStamped, metres), optionally
``/heart/poi_truth`` (PointStamped, noise-free) and ``/heart/frequencies_truth``
(Vector3Stamped, x = w_r, y = w_c [rad/s]) with one message per POI sample at the same stamps.
The log time of every message is its header stamp. Provenance travels in the bag's
``custom_data`` (keys ``heart.*``).

Uses ``rosbags`` (no rclpy), so the bags can be written and read without a ROS installation.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Reader, Writer
from rosbags.rosbag2.enums import StoragePlugin
from rosbags.typesys import Stores, get_typestore
import yaml

from tracking_common_pkg.core.timing import NS_PER_S

POI_TOPIC = '/heart/poi'
POI_TRUTH_TOPIC = '/heart/poi_truth'
FREQUENCIES_TRUTH_TOPIC = '/heart/frequencies_truth'
POINT_TYPE = 'geometry_msgs/msg/PointStamped'
VECTOR_TYPE = 'geometry_msgs/msg/Vector3Stamped'
BASE_FRAME = 'base_link'
_META_PREFIX = 'heart.'

_TYPESTORE = None


def typestore():
    """The ROS 2 Jazzy typestore (built once)."""
    global _TYPESTORE
    if _TYPESTORE is None:
        _TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
    return _TYPESTORE


class HeartBagError(ValueError):
    """A heart bag that cannot be read or written; the message names the path and topic."""


@dataclass
class HeartRecording:
    """A POI recording (positions relative to the rest position, base frame).

    Attributes:
        stamps_ns: (n,) int64 strictly increasing acquisition stamps [ns].
        positions: (n, 3) measured positions [m].
        truth_positions: (n, 3) noise-free positions [m], or None if unknown.
        truth_frequencies: (n, 2) true instantaneous [w_r, w_c] [rad/s], or None.
        metadata: provenance strings (``source``, ``provenance``, ``scenario``, ...), stored in the
            bag's custom_data under ``heart.<key>``.
        frame_id: header frame of the samples.
        dropped_non_finite: samples the reader dropped because a coordinate was NaN or infinite.
    """

    stamps_ns: np.ndarray
    positions: np.ndarray
    truth_positions: np.ndarray | None = None
    truth_frequencies: np.ndarray | None = None
    metadata: dict[str, str] = field(default_factory=dict)
    frame_id: str = BASE_FRAME
    dropped_non_finite: int = 0
    #: the stamps of those samples [ns] (where the gaps are)
    dropped_stamps_ns: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    def __post_init__(self) -> None:
        self.stamps_ns = np.asarray(self.stamps_ns, dtype=np.int64).reshape(-1)
        n = self.stamps_ns.shape[0]
        self.positions = np.asarray(self.positions, dtype=float).reshape(n, 3)
        if self.truth_positions is not None:
            self.truth_positions = np.asarray(self.truth_positions, dtype=float).reshape(n, 3)
        if self.truth_frequencies is not None:
            self.truth_frequencies = np.asarray(self.truth_frequencies, dtype=float).reshape(n, 2)

    def __len__(self) -> int:
        return int(self.stamps_ns.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.stamps_ns[-1] - self.stamps_ns[0]) / NS_PER_S if len(self) > 1 else 0.0

    @property
    def sample_rate_hz(self) -> float:
        """Mean sample rate [Hz] ((n - 1) / duration)."""
        return (len(self) - 1) / self.duration_s if self.duration_s > 0 else math.nan


def _check_recording(path: Path, rec: HeartRecording) -> None:
    if len(rec) == 0:
        raise HeartBagError(f'{path}: refusing to write an empty recording')
    bad = np.flatnonzero(np.diff(rec.stamps_ns) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise HeartBagError(
            f'{path}: {POI_TOPIC} stamps not strictly increasing at sample {i} '
            f'({rec.stamps_ns[i - 1]} ns then {rec.stamps_ns[i]} ns)'
        )
    if rec.stamps_ns[0] < 0:
        raise HeartBagError(f'{path}: {POI_TOPIC} stamps must be >= 0 ns, first is {rec.stamps_ns[0]}')
    for name, arr in (
        ('positions', rec.positions),
        ('truth_positions', rec.truth_positions),
        ('truth_frequencies', rec.truth_frequencies),
    ):
        if arr is not None and not np.all(np.isfinite(arr)):
            raise HeartBagError(f'{path}: {name} holds NaN or infinite values; not written')


def write_heart_bag(path, recording: HeartRecording) -> Path:
    """Write ``recording`` as a new rosbag2 directory at ``path`` (must not exist)."""
    path = Path(path)
    _check_recording(path, recording)
    if path.exists():
        raise HeartBagError(f'{path}: exists already; not overwriting')
    ts = typestore()
    Header = ts.types['std_msgs/msg/Header']
    Time = ts.types['builtin_interfaces/msg/Time']
    PointStamped = ts.types[POINT_TYPE]
    Point = ts.types['geometry_msgs/msg/Point']
    Vector3Stamped = ts.types[VECTOR_TYPE]
    Vector3 = ts.types['geometry_msgs/msg/Vector3']
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    for key, value in sorted(recording.metadata.items()):
        writer.set_custom_data(_META_PREFIX + str(key), str(value))
    with writer:
        poi = writer.add_connection(POI_TOPIC, POINT_TYPE, typestore=ts)
        truth = (
            writer.add_connection(POI_TRUTH_TOPIC, POINT_TYPE, typestore=ts)
            if recording.truth_positions is not None
            else None
        )
        freqs = (
            writer.add_connection(FREQUENCIES_TRUTH_TOPIC, VECTOR_TYPE, typestore=ts)
            if recording.truth_frequencies is not None
            else None
        )
        for j in range(len(recording)):
            stamp = int(recording.stamps_ns[j])
            sec, nanosec = divmod(stamp, NS_PER_S)
            header = Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=recording.frame_id)
            x, y, z = (float(v) for v in recording.positions[j])
            writer.write(
                poi,
                stamp,
                ts.serialize_cdr(PointStamped(header=header, point=Point(x=x, y=y, z=z)), POINT_TYPE),
            )
            if truth is not None:
                x, y, z = (float(v) for v in recording.truth_positions[j])
                msg = PointStamped(header=header, point=Point(x=x, y=y, z=z))
                writer.write(truth, stamp, ts.serialize_cdr(msg, POINT_TYPE))
            if freqs is not None:
                w_r, w_c = (float(v) for v in recording.truth_frequencies[j])
                msg = Vector3Stamped(header=header, vector=Vector3(x=w_r, y=w_c, z=0.0))
                writer.write(freqs, stamp, ts.serialize_cdr(msg, VECTOR_TYPE))
    return path


def _read_custom_data(path: Path) -> dict[str, str]:
    try:
        info = yaml.safe_load((path / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise HeartBagError(f'{path}: unreadable metadata.yaml ({exc})') from None
    data = info.get('custom_data') or {}
    return {k[len(_META_PREFIX) :]: str(v) for k, v in data.items() if str(k).startswith(_META_PREFIX)}


def _read_topic(reader: Reader, path: Path, topic: str, msgtype: str, required: bool):
    """(stamps (n,), values (n, 3), frame_id) of one topic, or None if absent and not required."""
    connections = [c for c in reader.connections if c.topic == topic]
    if not connections:
        if not required:
            return None
        found = sorted({c.topic for c in reader.connections})
        raise HeartBagError(f'{path}: topic {topic!r} not in the bag (topics: {found})')
    for c in connections:
        if c.msgtype != msgtype:
            raise HeartBagError(f'{path}: topic {topic!r} has type {c.msgtype!r}, expected {msgtype!r}')
    ts = typestore()
    stamps = []
    values = []
    frame_id = None
    try:
        for connection, _, raw in reader.messages(connections=connections):
            msg = ts.deserialize_cdr(raw, connection.msgtype)
            stamps.append(int(msg.header.stamp.sec) * NS_PER_S + int(msg.header.stamp.nanosec))
            v = msg.point if msgtype == POINT_TYPE else msg.vector
            values.append((v.x, v.y, v.z))
            frame_id = frame_id if frame_id is not None else msg.header.frame_id
    except HeartBagError:
        raise
    except Exception as exc:  # rosbags raises many types for damaged files
        raise HeartBagError(
            f'{path}: corrupt or truncated bag while reading {topic!r} ({type(exc).__name__}: {exc})'
        ) from None
    if not stamps:
        raise HeartBagError(f'{path}: topic {topic!r} holds no messages')
    stamps = np.array(stamps, dtype=np.int64)
    bad = np.flatnonzero(np.diff(stamps) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise HeartBagError(
            f'{path}: topic {topic!r} stamps not strictly increasing at message {i} '
            f'({stamps[i - 1]} ns then {stamps[i]} ns)'
        )
    return stamps, np.array(values, dtype=float), frame_id


def read_heart_bag(path, topic: str = POI_TOPIC) -> HeartRecording:
    """Read a heart bag; ``HeartBagError`` names the path and topic of anything wrong.

    Samples with a NaN or infinite coordinate are dropped (with their truth rows) and counted
    in ``dropped_non_finite``. Truth topics, when present, must carry the POI topic's stamps.
    """
    path = Path(path)
    if not path.exists():
        raise HeartBagError(f'{path}: no such bag directory')
    if not path.is_dir():
        raise HeartBagError(f'{path}: not a rosbag2 directory (expected a directory with metadata.yaml)')
    metadata = _read_custom_data(path) if (path / 'metadata.yaml').exists() else {}
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:  # FileNotFoundError, ReaderError, struct errors of a damaged mcap
        raise HeartBagError(f'{path}: cannot open bag ({type(exc).__name__}: {exc})') from None
    try:
        stamps, positions, frame_id = _read_topic(reader, path, topic, POINT_TYPE, True)
        truth = _read_topic(reader, path, POI_TRUTH_TOPIC, POINT_TYPE, False)
        freqs = _read_topic(reader, path, FREQUENCIES_TRUTH_TOPIC, VECTOR_TYPE, False)
    finally:
        reader.close()
    for name, item in ((POI_TRUTH_TOPIC, truth), (FREQUENCIES_TRUTH_TOPIC, freqs)):
        if item is not None and not np.array_equal(item[0], stamps):
            raise HeartBagError(
                f'{path}: topic {name!r} stamps do not match {topic!r} '
                f'({item[0].shape[0]} vs {stamps.shape[0]} messages)'
            )
    finite = np.all(np.isfinite(positions), axis=1)
    if truth is not None:
        finite &= np.all(np.isfinite(truth[1]), axis=1)
    if freqs is not None:
        finite &= np.all(np.isfinite(freqs[1][:, :2]), axis=1)
    dropped = int(np.count_nonzero(~finite))
    if not np.any(finite):
        raise HeartBagError(f'{path}: topic {topic!r} has no finite sample ({dropped} NaN/inf dropped)')
    return HeartRecording(
        stamps_ns=stamps[finite],
        positions=positions[finite],
        truth_positions=None if truth is None else truth[1][finite],
        truth_frequencies=None if freqs is None else freqs[1][finite][:, :2],
        metadata=metadata,
        frame_id=frame_id or BASE_FRAME,
        dropped_non_finite=dropped,
        dropped_stamps_ns=stamps[~finite],
    )
