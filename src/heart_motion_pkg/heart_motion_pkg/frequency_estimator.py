"""``frequency_estimator`` node: once-per-cycle (w_r, w_c) from /heart/poi onto /heart/frequencies.

Boundaries t_b = origin + n * estimator_cycle (n >= 1); origin = 0 in lockstep (heart stamps
start at 0), the first sample's stamp in wall-clock mode. The estimate of boundary t_b is fitted
once every sample with stamp <= t_b is held (a later sample arrived, or /heart/end_of_data says
the last sample, already received, is at or after t_b), and published latched, stamped t_b:
exactly one message per boundary up to the last sample (docs/architecture.md, "Time").

Non-finite samples and samples whose stamp does not increase are rejected and counted, never
fitted. The estimation itself is ``core.frequency_estimator.FrequencyEstimator``.

Parameters (config/frequency_estimator.yaml): ``mode`` selects the block ``<mode>.*`` of the
mode's settings (``PRESET_FIELDS``: window, model orders, start, iteration limit); the other
``FrequencyEstimatorParams`` fields and ``FrequencyEstimatorNodeParams`` are declared once.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
import numpy as np
from rclpy.node import Node
from std_msgs.msg import Header

from tracking_common_pkg import topics
from tracking_common_pkg.conversions import estimate_to_msg, point_from_msg, time_to_ns
from tracking_common_pkg.core.parameter_fields import check_parameters, parameter
from tracking_common_pkg.core.timing import NS_PER_S
from tracking_common_pkg.node_main import SubscriberQuota, run_node
from tracking_common_pkg.parameters import declare_dataclass, declare_with_presets
from tracking_common_pkg.stats import NodeStats

from .core.frequency_estimator import FrequencyEstimator
from .core.frequency_estimator_params import MODE_PRESETS, PRESET_FIELDS, FrequencyEstimatorParams

NODE_NAME = 'frequency_estimator'


@dataclass(frozen=True)
class FrequencyEstimatorNodeParams:
    """The node's own parameters (the estimator's are ``FrequencyEstimatorParams``)."""

    estimator_cycle: float = parameter(
        1.0, 'Estimator cycle: boundaries t_b = origin + n * cycle', units='s', low=0.01, high=60.0
    )
    lockstep: bool = parameter(
        True, 'true: boundaries at n * cycle from t = 0; false: from the first sample.'
    )
    min_estimate_subscribers: int = parameter(
        0,
        'When stopped, first wait (5 s at most) until /heart/frequencies has had this many '
        'subscriptions matched (over time): the latched estimates reach a late one only while this node lives.',
        low=0,
        high=1000,
    )
    stats_file: str = parameter('', 'If set, JSON counters are written there at shutdown.')

    def __post_init__(self) -> None:
        check_parameters(self)


class FrequencyEstimatorNode(Node):
    """See module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        node_params = declare_dataclass(self, FrequencyEstimatorNodeParams)
        # mode selects the block <mode>.* (window, orders, start, iterations); the rest is shared.
        _, self._params = declare_with_presets(
            self,
            FrequencyEstimatorParams,
            MODE_PRESETS,
            preset_fields=PRESET_FIELDS,
            default_mode='varpro',
            fixed={'cycle_s': node_params.estimator_cycle},
        )
        self._core = FrequencyEstimator(self._params)
        self._cycle_s = node_params.estimator_cycle
        self._lockstep = node_params.lockstep
        self._stats_file = node_params.stats_file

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
        quota = SubscriberQuota(node_params.min_estimate_subscribers)
        self._pub = self.create_publisher(
            DiagnosticArray,
            topics.HEART_FREQUENCIES,
            topics.LATCHED_QOS,
            event_callbacks=quota.event_callbacks(),
        )
        self.shutdown_subscribers = [quota.attach(self._pub)]  # node_main.wait_for_acknowledgements
        self.create_subscription(PointStamped, topics.HEART_POI, self._on_poi, topics.STREAM_QOS)
        self.create_subscription(Header, topics.HEART_END_OF_DATA, self._on_end, topics.MARKER_QOS)
        self.get_logger().info(
            f'mode {self._params.mode}, window {self._params.window_s} s, orders '
            f'N_r={self._params.n_r} N_c={self._params.n_c} N_h={self._params.n_h}, '
            f'cycle {self._cycle_s} s'
        )
        self.get_logger().info(
            f'waiting for samples on {topics.HEART_POI} (heart_source or a bag player); one estimate on '
            f'{topics.HEART_FREQUENCIES} per {self._cycle_s:g} s of heart data'
        )

    def _boundary_ns(self, n: int) -> int:
        return self._origin_ns + int(round(n * self._cycle_s * NS_PER_S))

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
    return run_node(FrequencyEstimatorNode, args, config_errors=(ValueError,))


if __name__ == '__main__':
    raise SystemExit(main())
