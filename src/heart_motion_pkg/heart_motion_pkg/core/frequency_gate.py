"""Plausibility gate of one estimated frequency (w_r or w_c), with its last good and initial value.

A fitted value is accepted if it lies in the band and, when its standard error is known (varpro
mode), if the error is small enough and the change since the last good value is at most
``max_jump`` per cycle elapsed since it (unless the caller re-searched the value: then the jump
check is skipped, so a wrong last value can never lock the gate). The published value of a
frequency is the accepted fit (``fitted``), else the last good value (``held``), else the initial
value (``initial``, only with configured initial frequencies), else NaN (``unavailable``); the
varpro tracker adds ``absent`` for w_r (no breathing, published as 0.0).
"""

from __future__ import annotations

import math

from tracking_common_pkg.core.timing import NS_PER_S

#: Per-frequency statuses (docs/architecture.md).
FITTED = 'fitted'
HELD = 'held'
INITIAL = 'initial'
UNAVAILABLE = 'unavailable'
ABSENT = 'absent'  # w_r only: no breathing in the data (published w_r = 0.0)


class FrequencyGate:
    """Gate and memory of one frequency (module docstring).

    Args:
        band: plausible range (low, high) [rad/s].
        max_std: largest accepted standard error [rad/s].
        max_jump: largest accepted change from the last good value per elapsed cycle [rad/s].
        cycle_s: estimator cycle [s].
        initial: value published before the first good fit [rad/s], or None (found by the search).
    """

    def __init__(
        self,
        band: tuple[float, float],
        max_std: float,
        max_jump: float,
        cycle_s: float,
        initial: float | None = None,
    ) -> None:
        self.band = band
        self.max_std = max_std
        self.max_jump = max_jump
        self.cycle_s = cycle_s
        self.initial = initial
        self.good: float | None = None  # last accepted value [rad/s] ...
        self.good_ns: int | None = None  # ... and the boundary it was fitted at [ns]
        self.rejections = 0  # consecutive rejections since the last accepted value

    def plausible(
        self,
        w: float,
        std: float | None,
        boundary_ns: int,
        jump_from: float | None = None,
        check_jump: bool = True,
    ) -> bool:
        """Whether fit ``w`` [rad/s] with standard error ``std`` (None: band check only, paper mode)
        of a window ending at ``boundary_ns`` passes the gate. The jump is measured from the last
        good value, or from ``jump_from`` (a freshly searched start: at most one cycle's jump);
        ``check_jump`` False skips it (a first claim)."""
        if not (math.isfinite(w) and self.band[0] <= w <= self.band[1]):
            return False
        if std is None:
            return True
        if not (math.isfinite(std) and std <= self.max_std):
            return False
        if not check_jump:
            return True
        if jump_from is not None:
            return abs(w - jump_from) <= self.max_jump
        if self.good is not None:
            assert self.good_ns is not None  # set together with ``good`` by accept()
            cycles = max((boundary_ns - self.good_ns) / (self.cycle_s * NS_PER_S), 1.0)
            if abs(w - self.good) > self.max_jump * cycles:
                return False
        return True

    def accept(self, w: float, boundary_ns: int) -> None:
        """Remember ``w`` as the last good value, fitted at ``boundary_ns``."""
        self.good = w
        self.good_ns = boundary_ns
        self.rejections = 0

    def forget(self) -> None:
        """Drop the last good and the initial value (lost: the next fit searches the data)."""
        self.good = self.good_ns = self.initial = None
        self.rejections = 0

    def known(self) -> float | None:
        """The value a fit starts from: the last good one, else the initial one, else None."""
        return self.good if self.good is not None else self.initial

    def published(self, accepted: bool, w: float) -> tuple[float, str]:
        """(value [rad/s], status) to publish after a fit giving ``w`` (``accepted`` by the gate)."""
        if accepted:
            return w, FITTED
        if self.good is not None:
            return self.good, HELD
        if self.initial is not None:
            return self.initial, INITIAL
        return math.nan, UNAVAILABLE


__all__ = ['ABSENT', 'FITTED', 'HELD', 'INITIAL', 'UNAVAILABLE', 'FrequencyGate']
