"""Hot-path messages as serialized CDR bytes, without building Python message objects.

rclpy's conversion between Python message objects and C structs costs tens of microseconds per
message; the lockstep controller publishes and takes thousands per simulated second. Here:

* ``StampedTripleTemplate`` serializes a ``PointStamped`` / ``Vector3Stamped`` (fixed frame)
  once with rclpy itself, finds where the stamp and the three numbers sit by writing sentinel
  values, and then only packs new numbers into that template. The layout is rclpy's own, so a
  subscriber deserialises exactly the floats packed (and ``float(v)`` of each value, as
  ``conversions.point_msg`` / ``vector_msg`` store them).
* ``parse_point_stamped`` reads a serialized ``geometry_msgs/PointStamped`` straight from its
  little-endian CDR bytes, and hands anything else to ``deserialize_message``, so the result is
  always the one rclpy's message gives.
"""

from __future__ import annotations

import struct

from geometry_msgs.msg import PointStamped, Vector3Stamped
from rclpy.serialization import deserialize_message, serialize_message

from .conversions import time_to_ns
from .core.timing import NS_PER_S

_STAMP = struct.Struct('<iI')
_STAMP_LEN = struct.Struct('<iII')  # header.stamp.sec, header.stamp.nanosec, len(frame_id) + 1
_THREE = struct.Struct('<3d')
_ENCAPSULATION_LE = b'\x00\x01'
_SENTINEL_SEC, _SENTINEL_NANOSEC = 0x5EC0_5EC0, 0x0ABC_DEF1
_SENTINELS = (5.0e9 + 0.125, 5.0e9 + 0.25, 5.0e9 + 0.375)
_FIELDS = {PointStamped: 'point', Vector3Stamped: 'vector'}


def _offset(data: bytes, pattern: bytes, what: str) -> int:
    first = data.find(pattern)
    if first < 0 or data.find(pattern, first + 1) >= 0:
        raise RuntimeError(f'serialized: cannot locate {what} in the CDR template')
    return first


class StampedTripleTemplate:
    """Serialized ``PointStamped`` or ``Vector3Stamped`` with a fixed frame, fresh stamp and xyz."""

    def __init__(self, msg_type: type, frame_id: str) -> None:
        if msg_type not in _FIELDS:
            raise ValueError(f'StampedTripleTemplate: unsupported type {msg_type!r}')
        msg = msg_type()
        msg.header.stamp.sec, msg.header.stamp.nanosec = _SENTINEL_SEC, _SENTINEL_NANOSEC
        msg.header.frame_id = frame_id
        triple = getattr(msg, _FIELDS[msg_type])
        triple.x, triple.y, triple.z = _SENTINELS
        self._buf = bytearray(serialize_message(msg))
        self._stamp = _offset(self._buf, _STAMP.pack(_SENTINEL_SEC, _SENTINEL_NANOSEC), 'the stamp')
        self._xyz = _offset(self._buf, _THREE.pack(*_SENTINELS), 'the numbers')
        # rclpy leaves the alignment padding before the doubles uninitialised: zero it so the
        # bytes depend only on the values.
        frame_end = 4 + 12 + len(frame_id.encode()) + 1
        self._buf[frame_end : self._xyz] = bytes(self._xyz - frame_end)

    def pack(self, stamp_ns: int, xyz) -> bytes:
        """The serialized message stamped ``stamp_ns`` [ns] with the three numbers ``xyz``."""
        sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
        buf = self._buf
        _STAMP.pack_into(buf, self._stamp, sec, nanosec)
        _THREE.pack_into(buf, self._xyz, *xyz)
        return bytes(buf)


def parse_point_stamped(raw: bytes) -> tuple[int, tuple[float, float, float]]:
    """(stamp_ns, (x, y, z)) of a serialized ``geometry_msgs/PointStamped``.

    Raises:
        Exception: from ``deserialize_message`` when the bytes are not a PointStamped.
    """
    if len(raw) >= 16 and raw[:2] == _ENCAPSULATION_LE:
        sec, nanosec, frame_size = _STAMP_LEN.unpack_from(raw, 4)
        pos = (12 + frame_size + 7) & ~7  # CDR alignment counts from the payload (after 4 bytes)
        if 4 + pos + 24 == len(raw):
            return sec * NS_PER_S + nanosec, _THREE.unpack_from(raw, 4 + pos)
    msg = deserialize_message(raw, PointStamped)
    return time_to_ns(msg.header.stamp), (msg.point.x, msg.point.y, msg.point.z)


__all__ = ['StampedTripleTemplate', 'parse_point_stamped']
