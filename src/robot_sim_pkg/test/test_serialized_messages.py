"""Serialized-message shortcuts equal rclpy's own (de)serialisation exactly (no DDS needed).

Reference: ``rclpy.serialization`` and ``tracking_common_pkg.conversions.command_from_msg``.
"""

import math

from geometry_msgs.msg import PointStamped
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from robot_sim_pkg.serialized_messages import StateMessageTemplates, _fast_command, parse_command
from tracking_common_pkg import topics
from tracking_common_pkg.conversions import command_from_msg, command_to_msg


def _same_command(a, b) -> bool:
    return a[1] == b[1] and a[0].shape == b[0].shape and np.array_equal(a[0], b[0], equal_nan=True)


def test_state_templates_deserialize_to_the_packed_values():
    rng = np.random.default_rng(5)
    templates = StateMessageTemplates(topics.BASE_FRAME, topics.JOINT_NAMES)
    for _ in range(200):
        sec, nanosec = int(rng.integers(0, 2**31 - 1)), int(rng.integers(0, 10**9))
        q, w, e, p = (
            tuple(rng.normal(scale=10.0 ** rng.integers(-12, 3), size=3).tolist()) for _ in range(4)
        )
        clock = deserialize_message(templates.clock(sec, nanosec), Clock)
        assert (clock.clock.sec, clock.clock.nanosec) == (sec, nanosec)
        joint = deserialize_message(templates.joint_state(sec, nanosec, q, w, e), JointState)
        assert (joint.header.stamp.sec, joint.header.stamp.nanosec) == (sec, nanosec)
        assert joint.header.frame_id == topics.BASE_FRAME and tuple(joint.name) == topics.JOINT_NAMES
        assert (tuple(joint.position), tuple(joint.velocity), tuple(joint.effort)) == (q, w, e)
        tip = deserialize_message(templates.tip(sec, nanosec, p), PointStamped)
        assert (tip.header.stamp.sec, tip.header.stamp.nanosec) == (sec, nanosec)
        assert tip.header.frame_id == topics.BASE_FRAME
        assert (tip.point.x, tip.point.y, tip.point.z) == p


def test_state_templates_equal_rclpy_serialisation():
    templates = StateMessageTemplates(topics.BASE_FRAME, topics.JOINT_NAMES)
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = 12, 345
    msg.header.frame_id = topics.BASE_FRAME
    msg.name = list(topics.JOINT_NAMES)
    msg.position, msg.velocity, msg.effort = [0.1, -0.2, 0.3], [1.0, 2.0, 3.0], [0.0, 0.5, -1.44]
    raw = templates.joint_state(12, 345, msg.position, msg.velocity, msg.effort)
    assert deserialize_message(raw, JointState) == msg
    assert deserialize_message(serialize_message(msg), JointState) == deserialize_message(raw, JointState)


def _commands():
    rng = np.random.default_rng(9)
    out = []
    for label in [
        'effort@0',
        'effort@7',
        'effort@1000000',
        'effort@123456789012',
        'effort@',
        'effort',
        'effort@-5',
        'effort@+5',
        'effort@1_000',
        'effort@ 12',
        'effort@12a',
        'x@5',
        '',
        'effort@٣',
    ]:
        for n in (0, 1, 2, 3, 4, 7):
            msg = Float64MultiArray()
            msg.layout.dim = [MultiArrayDimension(label=label, size=n, stride=n)]
            msg.data = rng.normal(size=n).tolist()
            out.append(msg)
    for values in ([math.nan, 0.0, 1.0], [math.inf, -math.inf, 0.0], [1e308, -0.0, 5e-324]):
        out.append(command_to_msg(values, 42))
    no_dim = Float64MultiArray()
    no_dim.data = [0.1, 0.2, 0.3]
    two_dims = command_to_msg([0.1, 0.2, 0.3], 17)
    two_dims.layout.dim.append(MultiArrayDimension(label='extra', size=1, stride=1))
    offset = command_to_msg([0.1, 0.2, 0.3], 17)
    offset.layout.data_offset = 4
    out += [no_dim, two_dims, offset]
    for k in range(300):  # stamps of every digit count, so the label length varies the alignment
        out.append(command_to_msg(rng.uniform(-2, 2, 3), int(rng.integers(0, 10 ** (1 + k % 15)))))
    return out


def test_parse_command_equals_command_from_msg():
    fast_hits = 0
    for msg in _commands():
        raw = serialize_message(msg)
        assert _same_command(parse_command(raw), command_from_msg(msg)), msg
        fast_hits += _fast_command(raw) is not None
    assert fast_hits >= 300  # the usual shape takes the fast path


def test_fast_path_refuses_what_it_does_not_know():
    assert _fast_command(b'') is None
    assert _fast_command(b'\x00\x00\x00\x00' + b'\x00' * 40) is None  # big-endian encapsulation
    unstamped = serialize_message(command_to_msg([0.1, 0.2, 0.3], None))
    assert _fast_command(unstamped) is None
    assert parse_command(unstamped)[1] is None


def test_parse_command_rejects_garbage():
    with pytest.raises(Exception):  # noqa: B017 - rclpy raises its own error types
        parse_command(b'\x00\x01\x00\x00\xff\xff')
