"""The quintic (C^2) ramp of the regulator's start-up: the observer's decay-rate schedule and the
control law's soft start."""

from __future__ import annotations


def quintic_ramp(s: float) -> tuple[float, float, float]:
    """sigma(s) = 10 s^3 - 15 s^4 + 6 s^5 on [0, 1] (0 before, 1 after) and its first two
    derivatives in s."""
    if s >= 1.0:
        return 1.0, 0.0, 0.0
    if s <= 0.0:
        return 0.0, 0.0, 0.0
    s2 = s * s
    return (
        s2 * s * (10.0 - 15.0 * s + 6.0 * s2),
        30.0 * s2 * (1.0 - s) ** 2,
        60.0 * s * (1.0 - s) * (1.0 - 2.0 * s),
    )


__all__ = ['quintic_ramp']
