"""robot_sim's lockstep messages as serialized CDR, without building Python message objects.

The hot path publishes three messages and takes one command per step; rclpy's conversion between
Python message objects and C structs costs about 18 us of that per step (measured: JointState
7.6 -> 2.7 us to publish; a command's deserialisation 11 us -> about 2 us).  Here:

* ``StateMessageTemplates`` serializes a /clock, /joint_states and /robot/tip message once with
  rclpy itself (``serialize_message``), finds where the stamp and the numbers sit by writing
  distinct sentinel values, and then only packs new numbers into copies of those bytes.  The
  layout is rclpy's own, so a subscriber deserialises exactly the floats packed (the node tests
  compare every published float with the offline plant).
* ``parse_command`` reads a ``std_msgs/Float64MultiArray`` command of the usual shape (one
  dimension labelled ``effort@<digits>``) straight from its CDR bytes, and hands anything else
  to ``deserialize_message`` + ``conversions.command_from_msg``, so the result is always the one
  ``command_from_msg`` gives (tested on many shapes).

The controller side (``TrackingControllerNode``) uses the same idea for its own hot path:

* ``parse_joint_state`` reads the stamp and the numbers of a serialized ``sensor_msgs/JointState``
  straight from its little-endian CDR bytes (any sequence lengths; anything else goes through
  ``deserialize_message``), so the floats are the ones rclpy would hand over, bit for bit.
* ``command_bytes`` serializes the stamped command exactly as ``serialize_message(command_to_msg(
  tau, stamp_ns))`` does.
* (``/heart/poi`` and ``/tracking/error`` use ``tracking_common_pkg.serialized``.)
"""

from __future__ import annotations

import struct

from geometry_msgs.msg import PointStamped
import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from tracking_common_pkg.conversions import command_from_msg, time_to_ns

_STAMP = struct.Struct('<iI')
_THREE = struct.Struct('<3d')
_UINT = struct.Struct('<I')
_STAMP_LEN = struct.Struct('<iII')  # header.stamp.sec, header.stamp.nanosec, len(frame_id) + 1
_NS_PER_S = 1_000_000_000
_COMMAND_HEAD = b'\x00\x01\x00\x00' + _UINT.pack(1)  # CDR LE encapsulation, layout.dim count 1
_SIZE_STRIDE_OFFSET_COUNT = struct.Struct('<IIII')
_ENCAPSULATION_LE = b'\x00\x01'
_LABEL_PREFIX = b'effort@'
_SENTINEL_SEC, _SENTINEL_NANOSEC = 0x5EC0_5EC0, 0x0ABC_DEF1


def _offset(data: bytes, pattern: bytes, what: str) -> int:
    first = data.find(pattern)
    if first < 0 or data.find(pattern, first + 1) >= 0:
        raise RuntimeError(f'serialized_messages: cannot locate {what} in the CDR template')
    return first


def _sentinels(base: float) -> tuple[float, float, float]:
    return (base + 0.125, base + 0.25, base + 0.375)


class StateMessageTemplates:
    """Serialized /clock, /joint_states and /robot/tip with fresh stamps and numbers."""

    def __init__(self, frame_id: str, joint_names: tuple[str, ...]) -> None:
        if len(joint_names) != 3:
            raise ValueError(f'StateMessageTemplates: expected 3 joint names, got {joint_names!r}')
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = _SENTINEL_SEC, _SENTINEL_NANOSEC
        joint = JointState()
        joint.header.stamp.sec, joint.header.stamp.nanosec = _SENTINEL_SEC, _SENTINEL_NANOSEC
        joint.header.frame_id = frame_id
        joint.name = list(joint_names)
        joint.position = list(_sentinels(1.0e9))
        joint.velocity = list(_sentinels(2.0e9))
        joint.effort = list(_sentinels(3.0e9))
        tip = PointStamped()
        tip.header.stamp.sec, tip.header.stamp.nanosec = _SENTINEL_SEC, _SENTINEL_NANOSEC
        tip.header.frame_id = frame_id
        tip.point.x, tip.point.y, tip.point.z = _sentinels(4.0e9)
        stamp = _STAMP.pack(_SENTINEL_SEC, _SENTINEL_NANOSEC)
        self._clock = bytearray(serialize_message(clock))
        self._clock_stamp = _offset(self._clock, stamp, 'the /clock stamp')
        self._joint = bytearray(serialize_message(joint))
        self._joint_stamp = _offset(self._joint, stamp, 'the /joint_states stamp')
        self._position = _offset(self._joint, _THREE.pack(*_sentinels(1.0e9)), 'the positions')
        self._velocity = _offset(self._joint, _THREE.pack(*_sentinels(2.0e9)), 'the velocities')
        self._effort = _offset(self._joint, _THREE.pack(*_sentinels(3.0e9)), 'the efforts')
        self._tip = bytearray(serialize_message(tip))
        self._tip_stamp = _offset(self._tip, stamp, 'the /robot/tip stamp')
        self._point = _offset(self._tip, _THREE.pack(*_sentinels(4.0e9)), 'the tip point')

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


def _fast_command(raw: bytes) -> tuple[np.ndarray, int] | None:
    """(tau, stamp) for one dimension labelled ``effort@<ASCII digits>`` and 3 values; else None."""
    if len(raw) < 12 or raw[:2] != _ENCAPSULATION_LE:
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


def parse_command(raw: bytes) -> tuple[np.ndarray, int | None]:
    """``command_from_msg`` of a serialized Float64MultiArray (fast for the usual shape).

    Raises:
        Exception: from ``deserialize_message`` when the bytes are not a Float64MultiArray.
    """
    fast = _fast_command(raw)
    if fast is not None:
        return fast
    return command_from_msg(deserialize_message(raw, Float64MultiArray))


def command_bytes(tau, stamp_ns: int | None) -> bytes:
    """``serialize_message(command_to_msg(tau, stamp_ns))`` for three torques, built directly."""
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
    if len(raw) < 16 or raw[:2] != _ENCAPSULATION_LE:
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
    return sec * _NS_PER_S + nanosec, position, velocity


def parse_joint_state(raw: bytes) -> tuple[int, tuple[float, ...], tuple[float, ...]]:
    """(stamp_ns, position, velocity) of a serialized ``sensor_msgs/JointState`` (any lengths).

    Raises:
        Exception: from ``deserialize_message`` when the bytes are not a JointState.
    """
    fast = _fast_joint_state(raw)
    if fast is not None:
        return fast
    msg = deserialize_message(raw, JointState)
    return time_to_ns(msg.header.stamp), tuple(msg.position), tuple(msg.velocity)


__all__ = [
    'StateMessageTemplates',
    'command_bytes',
    'parse_command',
    'parse_joint_state',
]
