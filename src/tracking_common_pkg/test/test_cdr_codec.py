"""tracking_common_pkg.cdr_codec equals rclpy's own (de)serialisation exactly (no DDS needed).

References: ``rclpy.serialization.serialize_message`` / ``deserialize_message``,
``tracking_common_pkg.conversions`` (``command_from_msg``, ``point_msg``, ...), and rosbags' CDR
serialiser (an independent implementation that writes zero padding, for either byte order).
Encoders: the same bytes as rclpy, except the alignment padding rclpy leaves uninitialised (the
codec writes zeros there; every byte that differs is shown to be ignored by rclpy's decoder).
Decoders: the same values, bit for bit, for every shape and either byte order; malformed bytes
raise ``ValueError``.
"""

import itertools
import math
import struct

from geometry_msgs.msg import PointStamped, Vector3Stamped
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from tracking_common_pkg import topics
from tracking_common_pkg.cdr_codec import (
    StampedTripleTemplate,
    StateMessageTemplates,
    _fast_command,
    _fast_joint_state,
    command_bytes,
    parse_command,
    parse_joint_state,
    parse_point_stamped,
    stamp_from_cdr,
)
from tracking_common_pkg.conversions import command_from_msg, command_to_msg, point_msg, vector_msg

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types


def _same_command(a, b) -> bool:
    return a[1] == b[1] and a[0].shape == b[0].shape and np.array_equal(a[0], b[0], equal_nan=True)


def _equal_but_padding(ours: bytes, msg) -> None:
    """``ours`` is ``serialize_message(msg)`` byte for byte, but for zeros where rclpy left garbage
    that its own decoder ignores (uninitialised alignment padding)."""
    ref = serialize_message(msg)
    assert len(ours) == len(ref)
    decoded = deserialize_message(ours, type(msg))
    assert decoded == msg
    for i in (i for i in range(len(ours)) if ours[i] != ref[i]):
        assert ours[i] == 0, i
        changed = bytearray(ours)
        changed[i] = ref[i]
        assert deserialize_message(bytes(changed), type(msg)) == decoded, i


def _rosbags_msg(msg):
    """The rosbags twin of an rclpy message of the graph's types."""
    name = f'{type(msg).__module__.split(".")[0]}/msg/{type(msg).__name__}'
    cls = T[name]
    values = {}
    for field, kind in msg.get_fields_and_field_types().items():
        value = getattr(msg, field)
        if hasattr(value, 'get_fields_and_field_types'):
            value = _rosbags_msg(value)
        elif isinstance(value, list) and value and hasattr(value[0], 'get_fields_and_field_types'):
            value = [_rosbags_msg(v) for v in value]
        elif kind.startswith('sequence<double'):
            value = np.array(value, dtype=float)
        elif kind.startswith('sequence<string'):
            value = list(value)
        values[field] = value
    return cls(**values)


def _rosbags_cdr(msg, little_endian: bool = True) -> bytes:
    twin = _rosbags_msg(msg)
    return bytes(TS.serialize_cdr(twin, twin.__msgtype__, little_endian=little_endian))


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
    with pytest.raises(ValueError, match='Float64MultiArray: truncated at byte 4 of 6'):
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
    with pytest.raises(ValueError, match='JointState: truncated at byte 4 of 6'):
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


# -- stamp_from_cdr (the recorder), against rosbags' serialisation of each type -----------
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


# -- encoders byte for byte; decoders on either byte order and on malformed bytes -------------
def _joint_state(sec, nanosec, frame, names, position, velocity, effort) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    msg.header.frame_id = frame
    msg.name = list(names)
    msg.position, msg.velocity, msg.effort = list(position), list(velocity), list(effort)
    return msg


def _stamped_triple(msg_type, stamp_ns, frame, xyz):
    return (point_msg if msg_type is PointStamped else vector_msg)(stamp_ns, xyz, frame)


def test_encoders_write_rclpy_bytes_byte_for_byte():
    rng = np.random.default_rng(23)
    for frame in ('', 'a', 'base_link', 'abcdefg', 'abcdefgh'):
        for names in (topics.JOINT_NAMES, ('a', 'bb', 'ccc'), ('', 'x', 'yyyyy')):
            templates = StateMessageTemplates(frame, names)
            for _ in range(5):
                sec, nanosec = int(rng.integers(0, 2**31 - 1)), int(rng.integers(0, 10**9))
                q, w, e, p = (tuple(rng.normal(size=3).tolist()) for _ in range(4))
                clock = Clock()
                clock.clock.sec, clock.clock.nanosec = sec, nanosec
                expected = [
                    (templates.clock(sec, nanosec), clock),
                    (
                        templates.joint_state(sec, nanosec, q, w, e),
                        _joint_state(sec, nanosec, frame, names, q, w, e),
                    ),
                    (templates.tip(sec, nanosec, p), point_msg(sec * 10**9 + nanosec, p, frame)),
                ]
                for ours, msg in expected:
                    _equal_but_padding(ours, msg)
                    assert ours == _rosbags_cdr(msg)
        for msg_type in (PointStamped, Vector3Stamped):
            template = StampedTripleTemplate(msg_type, frame)
            stamp, xyz = int(rng.integers(0, 2**60)), rng.normal(size=3).tolist()
            msg = _stamped_triple(msg_type, stamp, frame, xyz)
            _equal_but_padding(template.pack(stamp, xyz), msg)
            assert template.pack(stamp, xyz) == _rosbags_cdr(msg)
    for stamp in [None, 0, 5, 10**9] + [int(rng.integers(0, 10 ** (1 + k % 15))) for k in range(60)]:
        tau = rng.normal(size=3).tolist()
        msg = command_to_msg(tau, stamp)
        _equal_but_padding(command_bytes(tau, stamp), msg)
        assert command_bytes(tau, stamp) == _rosbags_cdr(msg)
    with pytest.raises(ValueError, match='unsupported type'):
        StampedTripleTemplate(JointState, 'base_link')


def _graph_messages():
    rng = np.random.default_rng(29)
    out = [command_to_msg(rng.normal(size=3), 17), command_to_msg([0.1, 0.2], None)]
    out[-1].layout.dim.append(MultiArrayDimension(label='second', size=2, stride=2))
    for n in ((3, 3, 3), (0, 2, 1), (1, 0, 0)):
        out.append(
            _joint_state(5, 6, 'base_link', ('j1', 'jj2')[: n[0] % 3], *(rng.normal(size=k) for k in n))
        )
    out += [point_msg(123456789012, rng.normal(size=3), frame) for frame in ('', 'abc', 'base_link')]
    return out


def _parse(msg, raw):
    if isinstance(msg, Float64MultiArray):
        return parse_command(raw)
    if isinstance(msg, JointState):
        return parse_joint_state(raw)
    return parse_point_stamped(raw)


def _reference(msg):
    if isinstance(msg, Float64MultiArray):
        return command_from_msg(msg)
    stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
    if isinstance(msg, JointState):
        return stamp, tuple(msg.position), tuple(msg.velocity)
    return stamp, (msg.point.x, msg.point.y, msg.point.z)


def _same(a, b) -> bool:
    if isinstance(a[0], np.ndarray):
        return _same_command(a, b)
    return a[0] == b[0] and all(_bits(x) == _bits(y) for x, y in zip(a[1:], b[1:]))


def test_decoders_read_big_endian_cdr():
    for msg in _graph_messages():
        raw = _rosbags_cdr(msg, little_endian=False)
        assert raw[:2] == b'\x00\x00'
        assert _same(_parse(msg, raw), _reference(msg)), msg


def test_malformed_bytes_raise_value_error():
    """Every truncation of each message type: where rclpy's decoder refuses the bytes ours raises
    ValueError, where it accepts them ours gives its values. A count past the end of the bytes or
    an unknown encapsulation raise ValueError too (rclpy logs 'sequence size exceeds remaining
    buffer', takes an empty sequence and reads on: not imitated)."""
    refused = 0
    for msg in _graph_messages():
        raw = serialize_message(msg)
        for data in [raw[:n] for n in range(len(raw))] + [raw + bytes(8)]:
            try:
                ref = deserialize_message(data, type(msg))
            except Exception:  # rclpy raises its own error types
                refused += 1
                with pytest.raises(ValueError):
                    _parse(msg, data)
                continue
            assert _same(_parse(msg, data), _reference(ref)), (msg, data)
        count = 4 if isinstance(msg, Float64MultiArray) else 12  # layout.dim or frame_id length
        huge = raw[:count] + b'\xff\xff\xff\x7f' + raw[count + 4 :]
        for corrupt in (b'\x07\x01' + raw[2:], huge, b''):
            with pytest.raises(ValueError):
                _parse(msg, corrupt)
    assert refused > 200
