"""The graph's hot-path messages as CDR bytes: every fast encoder and decoder, in one place (no rclpy).

rclpy's conversion between Python message objects and C structs costs tens of microseconds per
message, and the lockstep graph moves thousands per simulated second (the controller's CPU per
8 simulated s fell from 7.15 s to 4.8 s with these).  Publishers and subscriptions are created
with ``raw=True`` and exchange the bytes handled here.  The layout is XCDR1 as rmw_fastrtps
writes it on ROS 2 Jazzy: a 4-byte encapsulation header (``00 01 00 00``: CDR little endian),
then the fields, each aligned to its size counted from the end of that header; strings are a
uint32 length including the NUL, then the bytes and the NUL; a sequence is a uint32 count, then
its elements (doubles aligned to 8 when there is at least one).

Encoders (byte for byte what ``rclpy.serialization.serialize_message`` writes, with the alignment
padding that rclpy leaves uninitialised set to zero; test_cdr_codec.py):

* ``StateMessageTemplates``: robot_sim's /clock, /joint_states and /robot/tip;
* ``StampedTripleTemplate``: a ``PointStamped`` / ``Vector3Stamped`` with a fixed frame
  (/heart/poi, /tracking/error);
* ``command_bytes``: the stamped effort command (``conversions.command_to_msg``).

Decoders (the values ``deserialize_message`` gives, bit for bit; ``ValueError`` for bytes that are
not the type, e.g. truncated):

* ``parse_command``: ``conversions.command_from_msg`` of a serialized ``Float64MultiArray``;
* ``parse_joint_state``: stamp, positions and velocities of a ``sensor_msgs/JointState``;
* ``parse_point_stamped``: stamp and point of a ``geometry_msgs/PointStamped``;
* ``stamp_from_cdr``: the lockstep stamp of any message of the graph, for the recorder.

Each decoder has a fast path for the little-endian shapes the graph sends and a general reader
(either byte order, any sequence lengths) behind it.
"""

from __future__ import annotations

import struct

import numpy as np

from .core.timing import NS_PER_S

#: Types whose first field is a builtin_interfaces/Time (a Header's stamp, or Clock.clock).
TIME_FIRST_TYPES = frozenset(
    {
        'geometry_msgs/msg/PointStamped',
        'geometry_msgs/msg/Vector3Stamped',
        'sensor_msgs/msg/JointState',
        'diagnostic_msgs/msg/DiagnosticArray',
        'std_msgs/msg/Header',
        'rosgraph_msgs/msg/Clock',
    }
)
COMMAND_TYPE = 'std_msgs/msg/Float64MultiArray'
#: Types with a header and three doubles (same layout): what ``StampedTripleTemplate`` writes.
STAMPED_TRIPLE_TYPES = ('geometry_msgs/msg/PointStamped', 'geometry_msgs/msg/Vector3Stamped')

_ENCAPSULATION_LE = b'\x00\x01\x00\x00'
_STAMP = struct.Struct('<iI')
_STAMP_LEN = struct.Struct('<iII')  # header.stamp.sec, header.stamp.nanosec, len(frame_id) + 1
_THREE = struct.Struct('<3d')
_UINT = struct.Struct('<I')
_COMMAND_HEAD = _ENCAPSULATION_LE + _UINT.pack(1)  # layout.dim count 1
_SIZE_STRIDE_OFFSET_COUNT = struct.Struct('<IIII')
_LABEL_PREFIX = b'effort@'
#: Label prefix of a controller's failure fallback (``command_bytes(..., failed=True)``):
#: ``safe@<stamp_ns>`` tells robot_sim's safety supervisor the controller failed this step.
FAILED_LABEL_PREFIX = b'safe@'


def stamp_from_label(label: str) -> int | None:
    """The stamp [ns] of a command's layout label ``effort@<stamp_ns>`` (docs/architecture.md,
    "Command stamp"): the integer after the first '@', or None (no '@', not an integer)."""
    if '@' not in label:
        return None
    try:
        return int(label.split('@', 1)[1])
    except ValueError:
        return None


# -- encoding ------------------------------------------------------------------------------
class _Writer:
    """Little-endian XCDR1 bytes with zero padding; each ``put`` returns the field's offset."""

    def __init__(self) -> None:
        self.buf = bytearray(_ENCAPSULATION_LE)

    def _align(self, size: int) -> int:
        self.buf += bytes(-(len(self.buf) - 4) % size)
        return len(self.buf)

    def stamp(self) -> int:
        offset = self._align(4)
        self.buf += bytes(8)
        return offset

    def string(self, text: str) -> None:
        data = text.encode()
        self._align(4)
        self.buf += _UINT.pack(len(data) + 1) + data + b'\x00'

    def strings(self, texts) -> None:
        self._align(4)
        self.buf += _UINT.pack(len(texts))
        for text in texts:
            self.string(text)

    def doubles(self, count: int) -> int:
        self._align(4)
        self.buf += _UINT.pack(count)
        offset = self._align(8) if count else len(self.buf)
        self.buf += bytes(8 * count)
        return offset

    def triple(self) -> int:
        offset = self._align(8)
        self.buf += bytes(24)
        return offset


class StateMessageTemplates:
    """Serialized /clock, /joint_states and /robot/tip with fresh stamps and numbers."""

    def __init__(self, frame_id: str, joint_names: tuple[str, ...]) -> None:
        if len(joint_names) != 3:
            raise ValueError(f'StateMessageTemplates: expected 3 joint names, got {joint_names!r}')
        clock = _Writer()
        self._clock_stamp = clock.stamp()
        self._clock = clock.buf
        joint = _Writer()
        self._joint_stamp = joint.stamp()
        joint.string(frame_id)
        joint.strings(joint_names)
        self._position = joint.doubles(3)
        self._velocity = joint.doubles(3)
        self._effort = joint.doubles(3)
        self._joint = joint.buf
        tip = _Writer()
        self._tip_stamp = tip.stamp()
        tip.string(frame_id)
        self._point = tip.triple()
        self._tip = tip.buf

    def clock(self, sec: int, nanosec: int) -> bytes:
        _STAMP.pack_into(self._clock, self._clock_stamp, sec, nanosec)
        return bytes(self._clock)

    def joint_state(self, sec: int, nanosec: int, position, velocity, effort) -> bytes:
        buf = self._joint
        _STAMP.pack_into(buf, self._joint_stamp, sec, nanosec)
        _THREE.pack_into(buf, self._position, *position)
        _THREE.pack_into(buf, self._velocity, *velocity)
        _THREE.pack_into(buf, self._effort, *effort)
        return bytes(buf)

    def tip(self, sec: int, nanosec: int, point) -> bytes:
        _STAMP.pack_into(self._tip, self._tip_stamp, sec, nanosec)
        _THREE.pack_into(self._tip, self._point, *point)
        return bytes(self._tip)


def _type_name(msg_type) -> str:
    """'pkg/msg/Name' of a message class (or the string itself)."""
    if isinstance(msg_type, str):
        return msg_type
    return f'{msg_type.__module__.split(".")[0]}/msg/{msg_type.__name__}'


class StampedTripleTemplate:
    """Serialized ``PointStamped`` or ``Vector3Stamped`` with a fixed frame, fresh stamp and xyz.

    ``msg_type``: the message class or its type name (``STAMPED_TRIPLE_TYPES``); both types have
    the same layout, a header and three doubles.
    """

    def __init__(self, msg_type, frame_id: str) -> None:
        if _type_name(msg_type) not in STAMPED_TRIPLE_TYPES:
            raise ValueError(f'StampedTripleTemplate: unsupported type {msg_type!r}')
        writer = _Writer()
        self._stamp = writer.stamp()
        writer.string(frame_id)
        self._xyz = writer.triple()
        self._buf = writer.buf

    def pack(self, stamp_ns: int, xyz) -> bytes:
        """The serialized message stamped ``stamp_ns`` [ns] with the three numbers ``xyz``."""
        sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
        buf = self._buf
        _STAMP.pack_into(buf, self._stamp, sec, nanosec)
        _THREE.pack_into(buf, self._xyz, *xyz)
        return bytes(buf)


def command_bytes(tau, stamp_ns: int | None, failed: bool = False) -> bytes:
    """``serialize_message(command_to_msg(tau, stamp_ns))`` for three torques, built directly.

    ``failed``: the controller's failure fallback, labelled ``safe@<stamp_ns>`` (docs/architecture.md,
    "Command stamp"), so robot_sim's supervisor knows the controller failed.
    """
    if failed:
        label = FAILED_LABEL_PREFIX + b'%d' % int(stamp_ns or 0)
    else:
        label = b'effort' if stamp_ns is None else b'effort@%d' % int(stamp_ns)
    size = len(label) + 1  # CDR strings carry their terminating NUL
    out = bytearray(_COMMAND_HEAD)
    out += _UINT.pack(size)
    out += label
    out += b'\x00' * (1 + (-(8 + size) & 3))  # NUL, then align 4 (offsets count from the payload)
    out += _SIZE_STRIDE_OFFSET_COUNT.pack(3, 3, 0, 3)
    out += b'\x00' * (-(len(out) - 4) & 7)  # align 8 for the doubles
    out += _THREE.pack(*tau)
    return bytes(out)


# -- general decoding ------------------------------------------------------------------------
class _Reader:
    """Sequential XCDR1 reader of either byte order; ``ValueError`` when the bytes run out."""

    def __init__(self, raw: bytes, what: str) -> None:
        self.what = what
        if len(raw) < 4 or raw[0] != 0 or raw[1] not in (0, 1):
            raise ValueError(f'{what}: not CDR (encapsulation {bytes(raw[:4]).hex() or "missing"})')
        self.order = '<' if raw[1] == 1 else '>'
        self.payload = memoryview(raw)[4:]
        self.pos = 0

    def _take(self, fmt: str, size: int, align: int) -> tuple:
        pos = (self.pos + align - 1) & ~(align - 1)
        if pos + size > len(self.payload):
            raise ValueError(f'{self.what}: truncated at byte {4 + pos} of {4 + len(self.payload)}')
        self.pos = pos + size
        return struct.unpack_from(self.order + fmt, self.payload, pos)

    def uint(self) -> int:
        return self._take('I', 4, 4)[0]

    def stamp_ns(self) -> int:
        sec, nanosec = self._take('iI', 8, 4)
        return sec * NS_PER_S + nanosec

    def string(self) -> str:
        size = self.uint()
        data = bytes(self._take(f'{size}s', size, 1)[0])
        return (data[:-1] if data.endswith(b'\x00') else data).decode()

    def strings(self) -> list[str]:
        return [self.string() for _ in range(self.uint())]

    def doubles(self, count: int | None = None) -> tuple[float, ...]:
        if count is None:
            count = self.uint()
        if count == 0:
            return ()
        return self._take(f'{count}d', 8 * count, 8)

    def skip_header(self) -> int:
        stamp_ns = self.stamp_ns()
        self.string()
        return stamp_ns


def _decode_command(raw: bytes) -> tuple[np.ndarray, int | None]:
    reader = _Reader(raw, 'Float64MultiArray')
    labels = []
    for _ in range(reader.uint()):
        labels.append(reader.string())
        reader.uint(), reader.uint()  # size, stride
    reader.uint()  # data_offset
    data = reader.doubles()
    return np.asarray(data, dtype=float), stamp_from_label(labels[0]) if labels else None


def _decode_joint_state(raw: bytes) -> tuple[int, tuple[float, ...], tuple[float, ...]]:
    reader = _Reader(raw, 'JointState')
    stamp_ns = reader.skip_header()
    reader.strings()
    position, velocity = reader.doubles(), reader.doubles()
    reader.doubles()  # effort: only checked for being well formed
    return stamp_ns, position, velocity


def _decode_point_stamped(raw: bytes) -> tuple[int, tuple[float, float, float]]:
    reader = _Reader(raw, 'PointStamped')
    stamp_ns = reader.skip_header()
    return stamp_ns, reader.doubles(3)


# -- fast paths (little endian, the shapes the graph sends) ------------------------------------
def _fast_command(raw: bytes) -> tuple[np.ndarray, int] | None:
    """(tau, stamp) for one dimension labelled ``effort@<ASCII digits>`` and 3 values; else None."""
    if len(raw) < 12 or raw[:2] != _ENCAPSULATION_LE[:2]:
        return None
    payload = memoryview(raw)[4:]
    if _UINT.unpack_from(payload, 0)[0] != 1:  # layout.dim count
        return None
    label_size = _UINT.unpack_from(payload, 4)[0]  # includes the terminating NUL
    end = 8 + label_size
    if label_size < len(_LABEL_PREFIX) + 2 or end + 20 > len(payload):
        return None
    label = bytes(payload[8 : end - 1])
    digits = label[len(_LABEL_PREFIX) :]
    if not label.startswith(_LABEL_PREFIX) or not digits.isdigit():
        return None
    pos = (end + 3) & ~3  # align 4: size, stride, data_offset, data count
    count = _UINT.unpack_from(payload, pos + 12)[0]
    pos = (pos + 16 + 7) & ~7  # align 8 for the doubles
    if count != 3 or pos + 24 != len(payload):
        return None
    return np.array(_THREE.unpack_from(payload, pos)), int(digits)


def _read_string_end(payload: memoryview, pos: int) -> int:
    """Position after the CDR string at ``pos`` (4-aligned length incl. NUL, then the bytes)."""
    pos = (pos + 3) & ~3
    return pos + 4 + _UINT.unpack_from(payload, pos)[0]


def _read_doubles(payload: memoryview, pos: int) -> tuple[tuple[float, ...], int]:
    """(values, position after) of the CDR ``sequence<double>`` at ``pos``."""
    pos = (pos + 3) & ~3
    count = _UINT.unpack_from(payload, pos)[0]
    pos += 4
    if count:
        pos = (pos + 7) & ~7
    end = pos + 8 * count
    if end > len(payload):
        raise ValueError('sequence runs past the end of the message')
    return struct.unpack_from(f'<{count}d', payload, pos), end


def _fast_joint_state(raw: bytes):
    if len(raw) < 16 or raw[:2] != _ENCAPSULATION_LE[:2]:
        return None
    payload = memoryview(raw)[4:]
    try:
        sec, nanosec, frame_size = _STAMP_LEN.unpack_from(payload, 0)
        pos = 12 + frame_size
        pos = (pos + 3) & ~3
        names = _UINT.unpack_from(payload, pos)[0]
        pos += 4
        for _ in range(names):
            pos = _read_string_end(payload, pos)
        position, pos = _read_doubles(payload, pos)
        velocity, pos = _read_doubles(payload, pos)
        _, pos = _read_doubles(payload, pos)  # effort: only checked for being well formed
    except (struct.error, ValueError):
        return None
    if pos > len(payload):
        return None
    return sec * NS_PER_S + nanosec, position, velocity


# -- the decoders ------------------------------------------------------------------------------
def parse_command(raw: bytes) -> tuple[np.ndarray, int | None]:
    """``command_from_msg`` of a serialized Float64MultiArray: (tau, stamp_ns or None).

    Raises:
        ValueError: the bytes are not a Float64MultiArray.
    """
    fast = _fast_command(raw)
    if fast is not None:
        return fast
    return _decode_command(raw)


def command_failed(raw: bytes) -> bool:
    """The serialized command is a controller's failure fallback (label ``safe@<stamp_ns>``)."""
    return raw[12 : 12 + len(FAILED_LABEL_PREFIX)] == FAILED_LABEL_PREFIX


def parse_joint_state(raw: bytes) -> tuple[int, tuple[float, ...], tuple[float, ...]]:
    """(stamp_ns, position, velocity) of a serialized ``sensor_msgs/JointState`` (any lengths).

    Raises:
        ValueError: the bytes are not a JointState.
    """
    fast = _fast_joint_state(raw)
    if fast is not None:
        return fast
    return _decode_joint_state(raw)


def parse_point_stamped(raw: bytes) -> tuple[int, tuple[float, float, float]]:
    """(stamp_ns, (x, y, z)) of a serialized ``geometry_msgs/PointStamped``.

    Raises:
        ValueError: the bytes are not a PointStamped.
    """
    if len(raw) >= 16 and raw[:2] == _ENCAPSULATION_LE[:2]:
        sec, nanosec, frame_size = _STAMP_LEN.unpack_from(raw, 4)
        pos = (12 + frame_size + 7) & ~7  # CDR alignment counts from the payload (after 4 bytes)
        if 4 + pos + 24 == len(raw):
            return sec * NS_PER_S + nanosec, _THREE.unpack_from(raw, 4 + pos)
    return _decode_point_stamped(raw)


def stamp_from_cdr(msgtype: str, data: bytes | memoryview) -> int | None:
    """The lockstep stamp [ns] of a serialized message of the graph, without deserialising it.

    Header-first types and Clock (``TIME_FIRST_TYPES``): int32 sec at byte 4, uint32 nanosec at
    byte 8.  ``Float64MultiArray``: the ``effort@<stamp_ns>`` label of the first layout dimension
    (``stamp_from_label``).  None if this type carries no stamp or the bytes are too short.
    """
    try:
        if msgtype in TIME_FIRST_TYPES:
            return _Reader(data, msgtype).stamp_ns()
        if msgtype == COMMAND_TYPE:
            reader = _Reader(data, msgtype)
            if reader.uint() == 0:
                return None
            length = reader.uint()
            label = bytes(data[12 : 12 + max(length - 1, 0)]).decode('utf-8', errors='replace')
            return stamp_from_label(label)
    except ValueError:
        return None
    return None


__all__ = [
    'COMMAND_TYPE',
    'FAILED_LABEL_PREFIX',
    'STAMPED_TRIPLE_TYPES',
    'TIME_FIRST_TYPES',
    'StampedTripleTemplate',
    'StateMessageTemplates',
    'command_bytes',
    'command_failed',
    'parse_command',
    'parse_joint_state',
    'parse_point_stamped',
    'stamp_from_cdr',
    'stamp_from_label',
]
