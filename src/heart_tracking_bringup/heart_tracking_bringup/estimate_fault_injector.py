"""``estimate_fault_injector`` node: the real frequency estimator with scripted faulty output.

It stands in for ``frequency_estimator`` (same node name, parameters, topics and QoS: it *is*
``heart_motion_pkg.frequency_estimator.FrequencyEstimatorNode``, the real estimator core fitting
the real /heart/poi samples) and changes only what it publishes on /heart/frequencies, boundary
by boundary, with ``core.estimate_faults.faulty_estimate`` and the parameters ``fault.*``
(``EstimateFaultParams``: kind none | silent | nan_values | negative | scale | late, start_s, scale,
delay_s, fallback_w_r, fallback_w_c). The runner starts it in the estimator's place with
``runner_hooks.NodeLaunch('heart_tracking_bringup', 'estimate_fault_injector')``
(``fault_campaign``). Counters: ``faulty_estimates``, ``suppressed_estimates``.
"""

from __future__ import annotations

from collections import deque
import time

from diagnostic_msgs.msg import DiagnosticArray

from heart_motion_pkg.frequency_estimator import FrequencyEstimatorNode
from tracking_common_pkg import topics
from tracking_common_pkg.conversions import estimate_from_msg, estimate_to_msg
from tracking_common_pkg.node_main import run_node
from tracking_common_pkg.parameters import declare_dataclass

from .core.estimate_faults import EstimateFaultParams, faulty_estimate

NODE_NAME = 'frequency_estimator'


class _FaultyPublisher:
    """Wraps the estimator's /heart/frequencies publisher: every message goes through the fault."""

    def __init__(self, node: EstimateFaultInjector, publisher) -> None:
        self._node = node
        self._publisher = publisher
        self._late: deque[tuple[float, DiagnosticArray]] = deque()

    def publish(self, msg: DiagnosticArray) -> None:
        params = self._node.fault
        real = estimate_from_msg(msg)
        out = faulty_estimate(real, params)
        stats = self._node.stats
        if out is None:
            stats.counters['suppressed_estimates'] += 1
            stats.published[topics.HEART_FREQUENCIES] -= 1  # the base class counts every publish
            return
        if params.applies(real):
            stats.counters['faulty_estimates'] += 1
        if params.kind == 'late' and params.applies(real):
            self._late.append((time.monotonic() + params.delay_s, estimate_to_msg(out)))
            stats.published[topics.HEART_FREQUENCIES] -= 1  # counted when it is really published
            return
        self._publisher.publish(estimate_to_msg(out))

    def flush(self) -> None:
        now = time.monotonic()
        while self._late and self._late[0][0] <= now:
            self._publisher.publish(self._late.popleft()[1])
            self._node.stats.published[topics.HEART_FREQUENCIES] += 1

    def get_subscription_count(self) -> int:
        return self._publisher.get_subscription_count()


class EstimateFaultInjector(FrequencyEstimatorNode):
    """See module docstring."""

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.fault = declare_dataclass(self, EstimateFaultParams, prefix='fault.')
        self.stats.counters.update({'faulty_estimates': 0, 'suppressed_estimates': 0})
        self._pub = _FaultyPublisher(self, self._pub)
        self.create_timer(0.005, self._pub.flush)
        self.get_logger().warning(
            f'fault injection on {topics.HEART_FREQUENCIES}: {self.fault.kind} from t_b >= {self.fault.start_s:g} s'
        )


def main(args=None) -> int:
    return run_node(EstimateFaultInjector, args, config_errors=(ValueError,))


if __name__ == '__main__':
    raise SystemExit(main())
