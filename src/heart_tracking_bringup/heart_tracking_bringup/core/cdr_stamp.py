"""The lockstep stamp of a serialized (CDR) message of the graph, read without deserialising it.

The recorder stores raw CDR bytes and logs each message at its own stamp (so two lockstep runs
give byte-identical bags). Layouts (XCDR1, 4-byte encapsulation header first, ROS 2 Jazzy):

* header-first types (PointStamped, Vector3Stamped, JointState, DiagnosticArray, std_msgs/Header)
  and rosgraph_msgs/Clock: int32 sec at byte 4, uint32 nanosec at byte 8;
* std_msgs/Float64MultiArray: uint32 number of layout dims at byte 4, then the first dim's label
  as uint32 length (including the NUL) at byte 8 and its characters from byte 12; the stamp is
  the integer after '@' in 'effort@<stamp_ns>' (docs/architecture.md, "Command stamp").
"""

from __future__ import annotations

import struct

NS_PER_S = 1_000_000_000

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


def _endian(data: bytes | memoryview) -> str:
    # Encapsulation id: 0x0000 CDR_BE, 0x0001 CDR_LE (byte 1 is the flag).
    return '<' if data[1] & 1 else '>'


def stamp_from_cdr(msgtype: str, data: bytes | memoryview) -> int | None:
    """The message's stamp [ns], or None if this type carries none or the bytes are too short."""
    try:
        if msgtype in TIME_FIRST_TYPES:
            sec, nanosec = struct.unpack_from(_endian(data) + 'iI', data, 4)
            return sec * NS_PER_S + nanosec
        if msgtype == COMMAND_TYPE:
            order = _endian(data)
            (n_dims,) = struct.unpack_from(order + 'I', data, 4)
            if n_dims == 0:
                return None
            (length,) = struct.unpack_from(order + 'I', data, 8)
            label = bytes(data[12 : 12 + max(length - 1, 0)]).decode('utf-8', errors='replace')
            if '@' not in label:
                return None
            return int(label.split('@', 1)[1])
    except (struct.error, ValueError, IndexError):
        return None
    return None
