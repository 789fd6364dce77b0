"""Serialized-message shortcuts equal rclpy's own (de)serialisation exactly (no DDS needed).

Reference: ``rclpy.serialization`` and ``tracking_common_pkg.conversions.command_from_msg``.
Also covers ``tracking_common_pkg.serialized`` (used by the controller node).
"""

import itertools
import math
import struct

from geometry_msgs.msg import PointStamped, Vector3Stamped
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from robot_sim_pkg.serialized_messages import (
    StateMessageTemplates,
    _fast_command,
    _fast_joint_state,
    command_bytes,
    parse_command,
    parse_joint_state,
)
from tracking_common_pkg import topics
from tracking_common_pkg.conversions import command_from_msg, command_to_msg, point_msg, vector_msg
from tracking_common_pkg.serialized import StampedTripleTemplate, parse_point_stamped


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


def _bits(values) -> tuple[bytes, ...]:
    return tuple(struct.pack('<d', v) for v in values)


_ODD_FLOATS = [math.nan, math.inf, -math.inf, -0.0, 5e-324, 1e308, 0.1]


def test_parse_joint_state_equals_rclpy_for_any_shape():
    rng = np.random.default_rng(11)
    fast_hits = 0
    for frame in ('', 'b', 'base_link', 'abcdefg'):
        for names in ([], ['j1'], list(topics.JOINT_NAMES), ['a', 'bb', 'ccc', 'dddd']):
            for n in itertools.product(range(5), repeat=3):
                msg = JointState()
                msg.header.frame_id = frame
                msg.header.stamp.sec = int(rng.integers(0, 2**31 - 1))
                msg.header.stamp.nanosec = int(rng.integers(0, 10**9))
                msg.name = names
                msg.position, msg.velocity, msg.effort = (
                    (rng.normal(size=k) * 10.0 ** rng.integers(-12, 3)).tolist() for k in n
                )
                if n[0] == 3:
                    msg.position[1] = _ODD_FLOATS[int(rng.integers(len(_ODD_FLOATS)))]
                raw = serialize_message(msg)
                ref = deserialize_message(raw, JointState)
                stamp_ns, position, velocity = parse_joint_state(raw)
                assert stamp_ns == ref.header.stamp.sec * 10**9 + ref.header.stamp.nanosec
                assert _bits(position) == _bits(ref.position) and _bits(velocity) == _bits(ref.velocity)
                fast_hits += _fast_joint_state(raw) is not None
    assert fast_hits == 4 * 4 * 125  # little-endian CDR always takes the fast path


def test_parse_joint_state_refuses_garbage():
    assert _fast_joint_state(b'\x00\x01\x00\x00\xff\xff') is None
    with pytest.raises(Exception):  # noqa: B017 - rclpy raises its own error types
        parse_joint_state(b'\x00\x01\x00\x00\xff\xff')


def test_command_bytes_equal_rclpy_serialisation():
    rng = np.random.default_rng(13)
    stamps = [None, 0, 7, 10**9] + [int(rng.integers(0, 10 ** (1 + k % 15))) for k in range(200)]
    for stamp in stamps:
        tau = (rng.normal(size=3) * 10.0 ** rng.integers(-10, 3)).tolist()
        raw = command_bytes(tau, stamp)
        # rclpy leaves alignment padding uninitialised, so compare what a subscriber gets
        assert len(raw) == len(serialize_message(command_to_msg(tau, stamp))), stamp
        msg = deserialize_message(raw, Float64MultiArray)
        assert msg.layout == command_to_msg(tau, stamp).layout
        assert _bits(msg.data) == _bits(tau)
        assert _same_command(parse_command(raw), command_from_msg(command_to_msg(tau, stamp)))
    assert command_bytes(np.array([0.1, 0.2, 0.3]), 5) == command_bytes([0.1, 0.2, 0.3], 5)


def test_stamped_triple_templates_equal_conversions():
    rng = np.random.default_rng(17)
    points = StampedTripleTemplate(PointStamped, topics.BASE_FRAME)
    vectors = StampedTripleTemplate(Vector3Stamped, topics.BASE_FRAME)
    for stamp in [0, 5, 10**9, 123456789012] + [int(rng.integers(0, 2**60)) for _ in range(100)]:
        xyz = (rng.normal(size=3) * 10.0 ** rng.integers(-12, 3)).tolist()
        xyz[int(rng.integers(3))] = _ODD_FLOATS[int(rng.integers(len(_ODD_FLOATS)))]
        p = deserialize_message(points.pack(stamp, xyz), PointStamped)
        ref = point_msg(stamp, xyz)
        assert p.header == ref.header
        assert _bits((p.point.x, p.point.y, p.point.z)) == _bits((ref.point.x, ref.point.y, ref.point.z))
        v = deserialize_message(vectors.pack(stamp, xyz), Vector3Stamped)
        ref = vector_msg(stamp, xyz)
        assert v.header == ref.header
        assert _bits((v.vector.x, v.vector.y, v.vector.z)) == _bits(
            (ref.vector.x, ref.vector.y, ref.vector.z)
        )
        parsed_stamp, parsed = parse_point_stamped(points.pack(stamp, xyz))
        assert parsed_stamp == stamp and _bits(parsed) == _bits(xyz)


def test_parse_point_stamped_equals_rclpy():
    rng = np.random.default_rng(19)
    for frame in ('', 'a', 'base_link', 'abcdefg', 'abcdefgh'):
        for _ in range(20):
            stamp = int(rng.integers(0, 2**60))
            xyz = rng.normal(size=3).tolist()
            msg = point_msg(stamp, xyz, frame)
            assert parse_point_stamped(serialize_message(msg)) == (stamp, tuple(xyz))
