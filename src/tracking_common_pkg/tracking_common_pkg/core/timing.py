"""Lockstep time base: integer-nanosecond step stamps and the estimate schedule.

All bookkeeping that decides which sample or estimate belongs to which control step uses integer
nanoseconds, never float comparisons (docs/architecture.md, "Time").
"""

from __future__ import annotations

from dataclasses import dataclass
import math

NS_PER_S = 1_000_000_000


def seconds_to_ns(t: float) -> int:
    """Round a time in seconds to integer nanoseconds."""
    return int(round(t * NS_PER_S))


def ns_to_seconds(t_ns: int) -> float:
    return t_ns / NS_PER_S


def step_stamp_ns(k: int, rate_hz: float) -> int:
    """t_k = round(k * 1e9 / rate) [ns]: the stamp of control step k at ``rate_hz``."""
    return int(round(k * NS_PER_S / rate_hz))


def validate_rate(name: str, rate_hz: float) -> float:
    rate = float(rate_hz)
    if not (math.isfinite(rate) and rate > 0.0):
        raise ValueError(f'{name} must be a positive rate in Hz, got {rate_hz!r}')
    return rate


@dataclass(frozen=True)
class EstimateSchedule:
    """When each once-per-cycle frequency estimate exists and when controllers apply it.

    Boundary n (n >= 1) is at t_b = n * cycle; its estimate is fitted on samples with stamp <= t_b
    and applied by controllers from the first step with t_k >= t_b + latency.

    Attributes:
        cycle_s: estimator cycle [s] (1 s in the paper).
        latency_s: delay from a boundary to the step that applies its estimate [s].
    """

    cycle_s: float = 1.0
    latency_s: float = 0.01

    def __post_init__(self) -> None:
        if not (math.isfinite(self.cycle_s) and self.cycle_s > 0.0):
            raise ValueError(f'estimator_cycle must be positive seconds, got {self.cycle_s!r}')
        if not (math.isfinite(self.latency_s) and 0.0 <= self.latency_s < self.cycle_s):
            raise ValueError(
                f'estimate_latency must be in [0, estimator_cycle={self.cycle_s}) s, got {self.latency_s!r}'
            )

    def boundary_ns(self, n: int) -> int:
        """t_b of boundary n [ns]."""
        return int(round(n * self.cycle_s * NS_PER_S))

    def last_boundary_at_or_before(self, t_ns: int) -> int:
        """Largest n >= 0 with boundary_ns(n) <= t_ns (0 means none)."""
        n = max(int(math.floor(t_ns / (self.cycle_s * NS_PER_S))) + 1, 0)
        while n > 0 and self.boundary_ns(n) > t_ns:
            n -= 1
        return n

    def due_index(self, t_ns: int) -> int:
        """Largest boundary index whose estimate is applied at or before step time t_ns (0: none)."""
        return self.last_boundary_at_or_before(t_ns - seconds_to_ns(self.latency_s))
