"""stamp_from_cdr against rosbags' own CDR serialisation of each type (no rclpy)."""

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from heart_tracking_bringup.core.cdr_stamp import stamp_from_cdr

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types


def _time(ns):
    return T['builtin_interfaces/msg/Time'](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def _header(ns):
    return T['std_msgs/msg/Header'](stamp=_time(ns), frame_id='base_link')


STAMP = 12_345_678_901


@pytest.mark.parametrize(
    'msgtype, msg',
    [
        (
            'geometry_msgs/msg/PointStamped',
            T['geometry_msgs/msg/PointStamped'](
                header=_header(STAMP), point=T['geometry_msgs/msg/Point'](x=1.0, y=2.0, z=3.0)
            ),
        ),
        (
            'geometry_msgs/msg/Vector3Stamped',
            T['geometry_msgs/msg/Vector3Stamped'](
                header=_header(STAMP), vector=T['geometry_msgs/msg/Vector3'](x=1.0, y=2.0, z=3.0)
            ),
        ),
        (
            'sensor_msgs/msg/JointState',
            T['sensor_msgs/msg/JointState'](
                header=_header(STAMP),
                name=['joint1'],
                position=np.array([0.1]),
                velocity=np.array([0.2]),
                effort=np.array([0.3]),
            ),
        ),
        ('std_msgs/msg/Header', _header(STAMP)),
        ('rosgraph_msgs/msg/Clock', T['rosgraph_msgs/msg/Clock'](clock=_time(STAMP))),
        (
            'diagnostic_msgs/msg/DiagnosticArray',
            T['diagnostic_msgs/msg/DiagnosticArray'](header=_header(STAMP), status=[]),
        ),
        (
            'std_msgs/msg/Float64MultiArray',
            T['std_msgs/msg/Float64MultiArray'](
                layout=T['std_msgs/msg/MultiArrayLayout'](
                    dim=[T['std_msgs/msg/MultiArrayDimension'](label=f'effort@{STAMP}', size=3, stride=3)],
                    data_offset=0,
                ),
                data=np.array([0.1, 0.2, 0.3]),
            ),
        ),
    ],
)
def test_stamp_of_each_graph_type(msgtype, msg):
    assert stamp_from_cdr(msgtype, bytes(TS.serialize_cdr(msg, msgtype))) == STAMP


def test_big_endian_cdr():
    msg = T['rosgraph_msgs/msg/Clock'](clock=_time(STAMP))
    data = bytes(TS.serialize_cdr(msg, 'rosgraph_msgs/msg/Clock', little_endian=False))
    assert stamp_from_cdr('rosgraph_msgs/msg/Clock', data) == STAMP


def test_unstamped_command_and_short_bytes_give_none():
    msg = T['std_msgs/msg/Float64MultiArray'](
        layout=T['std_msgs/msg/MultiArrayLayout'](
            dim=[T['std_msgs/msg/MultiArrayDimension'](label='effort', size=3, stride=3)], data_offset=0
        ),
        data=np.array([0.1, 0.2, 0.3]),
    )
    assert (
        stamp_from_cdr('std_msgs/msg/Float64MultiArray', bytes(TS.serialize_cdr(msg, msg.__msgtype__)))
        is None
    )
    assert stamp_from_cdr('geometry_msgs/msg/PointStamped', b'\x00\x01\x00\x00\x01') is None
    assert stamp_from_cdr('std_msgs/msg/String', b'\x00\x01\x00\x00' + bytes(8)) is None
