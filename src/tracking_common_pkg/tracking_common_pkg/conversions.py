"""Message <-> core-type conversions shared by every node (standard messages only)."""

from __future__ import annotations

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, Vector3Stamped
import numpy as np
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from .cdr_codec import stamp_from_label
from .core.timing import NS_PER_S
from .core.types import FrequencyEstimate
from .topics import BASE_FRAME

ESTIMATOR_NAME = 'frequency_estimator'
_LEVELS = {
    'ok': DiagnosticStatus.OK,
    'held': DiagnosticStatus.WARN,
    'initial': DiagnosticStatus.WARN,
    'unavailable': DiagnosticStatus.ERROR,
}
_COMMAND_LABEL = 'effort'


def ns_to_time(stamp_ns: int) -> Time:
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def time_to_ns(stamp: Time) -> int:
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def point_msg(stamp_ns: int, position, frame_id: str = BASE_FRAME) -> PointStamped:
    msg = PointStamped()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.point.x, msg.point.y, msg.point.z = (float(v) for v in position)
    return msg


def point_from_msg(msg: PointStamped) -> tuple[int, np.ndarray]:
    """(stamp_ns, position (3,)); the position may be non-finite: callers check."""
    return time_to_ns(msg.header.stamp), np.array([msg.point.x, msg.point.y, msg.point.z])


def vector_msg(stamp_ns: int, vector, frame_id: str = BASE_FRAME) -> Vector3Stamped:
    msg = Vector3Stamped()
    msg.header.stamp = ns_to_time(stamp_ns)
    msg.header.frame_id = frame_id
    msg.vector.x, msg.vector.y, msg.vector.z = (float(v) for v in vector)
    return msg


def estimate_to_msg(est: FrequencyEstimate) -> DiagnosticArray:
    """``/heart/frequencies`` (docs/architecture.md); an absent w_r travels as w_r = '0.0' with
    w_r_status 'absent' (overall status 'ok' when w_c is fitted)."""
    msg = DiagnosticArray()
    msg.header.stamp = ns_to_time(est.stamp_ns)
    status = DiagnosticStatus(
        level=_LEVELS[est.status], name=ESTIMATOR_NAME, message=est.status, hardware_id='heart'
    )
    values = [
        KeyValue(key='w_r', value=repr(float(est.w_r))),
        KeyValue(key='w_c', value=repr(float(est.w_c))),
        KeyValue(key='residual', value=repr(float(est.residual))),
        KeyValue(key='w_r_status', value=est.w_r_status),
        KeyValue(key='w_c_status', value=est.w_c_status),
    ]
    values += [KeyValue(key=str(k), value=repr(float(v))) for k, v in est.extra.items()]
    status.values = values
    msg.status = [status]
    return msg


def estimate_from_msg(msg: DiagnosticArray) -> FrequencyEstimate:
    """Parse ``/heart/frequencies``; raises ``ValueError`` naming what is malformed (also an
    'absent' w_r that is not 0.0, or an absent w_c: ``FrequencyEstimate`` checks the contract)."""
    status = next((s for s in msg.status if s.name == ESTIMATOR_NAME), None)
    if status is None:
        raise ValueError(f"/heart/frequencies: no DiagnosticStatus named '{ESTIMATOR_NAME}'")
    values = {kv.key: kv.value for kv in status.values}
    try:
        w_r, w_c, residual = (float(values[k]) for k in ('w_r', 'w_c', 'residual'))
        extra = {
            k: float(v)
            for k, v in values.items()
            if k not in ('w_r', 'w_c', 'residual', 'w_r_status', 'w_c_status')
        }
        return FrequencyEstimate(
            stamp_ns=time_to_ns(msg.header.stamp),
            w_r=w_r,
            w_c=w_c,
            residual=residual,
            status=status.message,
            w_r_status=values.get('w_r_status', 'unavailable'),
            w_c_status=values.get('w_c_status', 'unavailable'),
            extra=extra,
        )
    except KeyError as exc:
        raise ValueError(f'/heart/frequencies: missing value {exc.args[0]!r}') from None
    except ValueError as exc:
        raise ValueError(f'/heart/frequencies: malformed estimate ({exc})') from None


def command_to_msg(tau, stamp_ns: int | None) -> Float64MultiArray:
    """Joint torques [N m] as a forward_command_controller message, stamped in the layout label."""
    msg = Float64MultiArray()
    label = _COMMAND_LABEL if stamp_ns is None else f'{_COMMAND_LABEL}@{int(stamp_ns)}'
    msg.layout.dim = [MultiArrayDimension(label=label, size=3, stride=3)]
    msg.data = [float(v) for v in tau]
    return msg


def command_from_msg(msg: Float64MultiArray) -> tuple[np.ndarray, int | None]:
    """(tau, stamp_ns or None). tau may have any length or non-finite values: callers check."""
    stamp_ns = stamp_from_label(msg.layout.dim[0].label) if msg.layout.dim else None
    return np.asarray(msg.data, dtype=float), stamp_ns
