"""``frequency_estimator`` node: once-per-cycle (w_r, w_c) from /heart/poi onto /heart/frequencies.

Boundaries t_b = origin + n * estimator_cycle (n >= 1); origin = 0 in lockstep (heart stamps
start at 0), the first sample's stamp in wall-clock mode. The estimate of boundary t_b is fitted
once every sample with stamp <= t_b is held (a later sample arrived, or /heart/end_of_data says
the last sample, already received, is at or after t_b), and published latched, stamped t_b:
exactly one message per boundary up to the last sample (docs/architecture.md, "Time").

Non-finite samples and samples whose stamp does not increase are rejected and counted, never
fitted. The estimation itself is ``core.frequency_estimator.FrequencyEstimator``.
"""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
import numpy as np
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node
from std_msgs.msg import Header

from tracking_common_pkg import topics
from tracking_common_pkg.conversions import estimate_to_msg, point_from_msg, time_to_ns
from tracking_common_pkg.node_main import run_node
from tracking_common_pkg.stats import NodeStats

from .core.frequency_estimator import MODES, FrequencyEstimator, FrequencyEstimatorParams

NODE_NAME = 'frequency_estimator'
_NS = 1_000_000_000


class FrequencyEstimatorConfigError(RuntimeError):
    """A parameter the estimator cannot run with (fatal)."""


def _range(lo: float, hi: float) -> list[FloatingPointRange]:
    return [FloatingPointRange(from_value=lo, to_value=hi)]


class FrequencyEstimatorNode(Node):
    """See module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        d = self.declare_parameter
        d('mode', 'varpro', ParameterDescriptor(description=f'estimation mode, one of {MODES}'))
        d(
            'window_s',
            0.0,
            ParameterDescriptor(
                description='fit window ending at each boundary [s]; 0 = mode default (varpro 3, paper 1)',
                floating_point_range=_range(0.0, 60.0),
            ),
        )
        d(
            'min_window_s',
            0.0,
            ParameterDescriptor(
                description='shortest data span that is fitted [s]; 0 = mode default (varpro 2.5)',
                floating_point_range=_range(0.0, 60.0),
            ),
        )
        for name, text in (
            ('n_r', 'respiratory harmonics N_r'),
            ('n_c', 'cardiac harmonics N_c'),
            ('n_h', 'coupled pairs N_h (<= N_c)'),
        ):
            d(
                name,
                -1,
                ParameterDescriptor(
                    description=f'model order {text} of eq. (2); -1 = mode default',
                    integer_range=[IntegerRange(from_value=-1, to_value=50, step=1)],
                ),
            )
        d(
            'w_r_init',
            0.0,
            ParameterDescriptor(
                description='initial w_r [rad/s]; 0 = mode default (varpro: spectral peak, paper: 2.146)',
                floating_point_range=_range(0.0, 100.0),
            ),
        )
        d(
            'w_c_init',
            0.0,
            ParameterDescriptor(
                description='initial w_c [rad/s]; 0 = mode default (varpro: spectral peak, paper: 12.591)',
                floating_point_range=_range(0.0, 200.0),
            ),
        )
        d('w_r_band', [0.6, 4.0], ParameterDescriptor(description='plausible w_r range [low, high] rad/s'))
        d('w_c_band', [5.0, 20.0], ParameterDescriptor(description='plausible w_c range [low, high] rad/s'))
        d(
            'max_w_r_std',
            0.1,
            ParameterDescriptor(
                description='largest accepted standard error of w_r [rad/s]',
                floating_point_range=_range(1e-6, 100.0),
            ),
        )
        d(
            'max_w_c_std',
            0.05,
            ParameterDescriptor(
                description='largest accepted standard error of w_c [rad/s]',
                floating_point_range=_range(1e-6, 100.0),
            ),
        )
        d(
            'max_w_r_jump',
            0.3,
            ParameterDescriptor(
                description='largest accepted change of w_r from its last good value per elapsed cycle [rad/s]',
                floating_point_range=_range(1e-6, 100.0),
            ),
        )
        d(
            'max_w_c_jump',
            0.5,
            ParameterDescriptor(
                description='largest accepted change of w_c from its last good value per elapsed cycle [rad/s]',
                floating_point_range=_range(1e-6, 100.0),
            ),
        )
        d(
            'max_iterations',
            0,
            ParameterDescriptor(
                description='Levenberg-Marquardt iteration limit; 0 = mode default (varpro 30, paper 200)',
                integer_range=[IntegerRange(from_value=0, to_value=10000, step=1)],
            ),
        )
        d(
            'estimator_cycle',
            1.0,
            ParameterDescriptor(description='estimator cycle [s]', floating_point_range=_range(0.01, 60.0)),
        )
        d(
            'lockstep',
            True,
            ParameterDescriptor(
                description='true: boundaries at n * cycle from t = 0; false: from the first sample'
            ),
        )
        d(
            'report_fit_time',
            False,
            ParameterDescriptor(
                description='add the wall time of each fit (fit_time_s) to the estimate (not reproducible)'
            ),
        )
        d(
            'stats_file',
            '',
            ParameterDescriptor(description='if set, JSON counters are written there at shutdown'),
        )

        p = {
            name: self.get_parameter(name).value
            for name in (
                'mode',
                'window_s',
                'min_window_s',
                'n_r',
                'n_c',
                'n_h',
                'w_r_init',
                'w_c_init',
                'w_r_band',
                'w_c_band',
                'max_w_r_std',
                'max_w_c_std',
                'max_w_r_jump',
                'max_w_c_jump',
                'max_iterations',
                'estimator_cycle',
                'report_fit_time',
            )
        }
        for band in ('w_r_band', 'w_c_band'):
            if len(p[band]) != 2:
                raise FrequencyEstimatorConfigError(
                    f"parameter '{band}' must be [low, high] rad/s, got {p[band]}"
                )
        try:
            self._params = FrequencyEstimatorParams(
                mode=p['mode'],
                window_s=p['window_s'] or None,
                min_window_s=p['min_window_s'] or None,
                n_r=None if p['n_r'] < 0 else p['n_r'],
                n_c=None if p['n_c'] < 0 else p['n_c'],
                n_h=None if p['n_h'] < 0 else p['n_h'],
                w_r_init=p['w_r_init'] or None,
                w_c_init=p['w_c_init'] or None,
                w_r_band=tuple(p['w_r_band']),
                w_c_band=tuple(p['w_c_band']),
                max_w_r_std=p['max_w_r_std'],
                max_w_c_std=p['max_w_c_std'],
                max_w_r_jump=p['max_w_r_jump'],
                max_w_c_jump=p['max_w_c_jump'],
                cycle_s=p['estimator_cycle'],
                max_iterations=p['max_iterations'] or None,
                report_fit_time=p['report_fit_time'],
            )
        except ValueError as exc:
            raise FrequencyEstimatorConfigError(f'bad parameter: {exc}') from None
        self._core = FrequencyEstimator(self._params)
        self._cycle_s = float(p['estimator_cycle'])
        self._lockstep = bool(self.get_parameter('lockstep').value)
        self._stats_file = str(self.get_parameter('stats_file').value)

        self._origin_ns: int | None = 0 if self._lockstep else None
        self._next_boundary = 1
        self._last_ns: int | None = None
        self._end_ns: int | None = None
        self._pending_t: list[int] = []
        self._pending_p: list[np.ndarray] = []
        self.stats = NodeStats(NODE_NAME)
        self.stats.received.update({topics.HEART_POI: 0, topics.HEART_END_OF_DATA: 0})
        self.stats.published.update({topics.HEART_FREQUENCIES: 0})
        self.stats.counters.update(
            {
                'non_finite_samples': 0,
                'non_monotonic_samples': 0,
                'samples_accepted': 0,
                'estimates_ok': 0,
                'estimates_held': 0,
                'estimates_initial': 0,
                'estimates_unavailable': 0,
            }
        )
        self._pub = self.create_publisher(DiagnosticArray, topics.HEART_FREQUENCIES, topics.LATCHED_QOS)
        self.create_subscription(PointStamped, topics.HEART_POI, self._on_poi, topics.STREAM_QOS)
        self.create_subscription(Header, topics.HEART_END_OF_DATA, self._on_end, topics.MARKER_QOS)
        self.get_logger().info(
            f'mode {self._params.mode}, window {self._params.window_s} s, orders '
            f'N_r={self._params.n_r} N_c={self._params.n_c} N_h={self._params.n_h}, '
            f'cycle {self._cycle_s} s'
        )

    def _boundary_ns(self, n: int) -> int:
        return self._origin_ns + int(round(n * self._cycle_s * _NS))

    def _on_poi(self, msg: PointStamped) -> None:
        self.stats.received[topics.HEART_POI] += 1
        stamp_ns, position = point_from_msg(msg)
        if not all(math.isfinite(v) for v in position):
            self.stats.counters['non_finite_samples'] += 1
            self.get_logger().warning(
                f'{topics.HEART_POI}: non-finite sample at {stamp_ns} ns dropped', throttle_duration_sec=1.0
            )
            return
        if self._last_ns is not None and stamp_ns <= self._last_ns:
            self.stats.counters['non_monotonic_samples'] += 1
            self.get_logger().warning(
                f'{topics.HEART_POI}: sample at {stamp_ns} ns not after {self._last_ns} ns dropped',
                throttle_duration_sec=1.0,
            )
            return
        if self._origin_ns is None:
            self._origin_ns = stamp_ns
        self._last_ns = stamp_ns
        self._pending_t.append(stamp_ns)
        self._pending_p.append(position)
        self.stats.counters['samples_accepted'] += 1
        self._advance()

    def _on_end(self, msg: Header) -> None:
        self.stats.received[topics.HEART_END_OF_DATA] += 1
        self._end_ns = time_to_ns(msg.stamp)
        self.get_logger().info(f'end of data at {self._end_ns} ns')
        self._advance()

    def _advance(self) -> None:
        """Fit and publish every boundary whose samples are complete."""
        while self._last_ns is not None:
            t_b = self._boundary_ns(self._next_boundary)
            if self._end_ns is not None and t_b > self._end_ns:
                return  # no estimate after the last sample
            complete = self._last_ns > t_b or (self._end_ns is not None and self._last_ns >= self._end_ns)
            if not complete:
                return
            if self._pending_t:
                self._core.add_samples(np.array(self._pending_t, dtype=np.int64), np.array(self._pending_p))
                self._pending_t.clear()
                self._pending_p.clear()
            estimate = self._core.estimate(t_b)
            self._pub.publish(estimate_to_msg(estimate))
            self.stats.published[topics.HEART_FREQUENCIES] += 1
            self.stats.counters[f'estimates_{estimate.status}'] += 1
            self.get_logger().info(
                f't_b={t_b * 1e-9:.3f} s: {estimate.status} w_r={estimate.w_r:.4f} ({estimate.w_r_status}) '
                f'w_c={estimate.w_c:.4f} ({estimate.w_c_status}) rad/s residual={estimate.residual * 1e3:.3f} mm'
            )
            self._next_boundary += 1

    def destroy_node(self) -> None:
        self.stats.write(self._stats_file)
        super().destroy_node()


def main(args=None) -> int:
    return run_node(
        FrequencyEstimatorNode,
        args,
        config_errors=(
            FrequencyEstimatorConfigError,
            InvalidParameterTypeException,
            InvalidParameterValueException,
        ),
    )


if __name__ == '__main__':
    raise SystemExit(main())
