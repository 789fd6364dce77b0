"""The tracking envelope around the latest valid heart sample, aware of the sample's age (ROS-free).

The supervisor (``safety_supervisor``) only sees the heart through its samples. Between two of
them -- 4 ms at 257 Hz, 40 ms at 25 Hz, 0.2 s in a dropout -- the heart moves on unseen, so a tip
that follows the real heart perfectly is up to ``heart_max_speed x age`` from the latest sample.
The envelope therefore grows with the age of the latest valid sample:

    allowed(t) = base + heart_max_speed * min(t - stamp_latest, heart_timeout)

with ``base`` the tracking envelope (3 mm; the acquisition envelope at start-up). Once no valid
sample has come for ``heart_timeout`` the heart data has stopped: the supervisor's safe state
(``heart_data_stopped``) holds the tip at rest; the envelope's centre stays the last valid sample.

``heart_max_speed`` bounds how fast a heart moves: 0.15 m/s, from the bundled bags (the largest
true POI speed is 0.1225 m/s, bags/tachycardia at 160 bpm; benchmark_heart 0.094, pig_ventilated
0.109; the recorded phantom moves at up to 0.1015 m/s between its 25 Hz samples) plus about 20 %.

A sample is *valid* (``SampleGate.check``) when it is finite, not stamped in the future of its
arrival by more than ``clock_tolerance`` (wall clock: the sensor's clock ran ahead of the robot's),
and consistent with that speed bound: a sample farther from the last valid one than
``heart_max_speed x (time between their stamps) + outlier_gate`` (measurement noise) is an outlier
the heart cannot have produced, and the supervisor does not follow it. The bound grows with the
gap, so data that really moved (after a dropout, or a step the sensor keeps reporting) is accepted
again after at most (jump - outlier_gate) / heart_max_speed.
"""

from __future__ import annotations

import math

#: The largest heart (POI) speed the envelope allows for [m/s] (module docstring: the source).
HEART_MAX_SPEED = 0.15

VALID, NON_FINITE, OUTLIER, FUTURE = '', 'non_finite', 'outlier', 'future'


def allowed_distance(base: float, age_s: float, heart_max_speed: float, heart_timeout: float) -> float:
    """The envelope's radius [m] around a valid sample ``age_s`` old (module docstring)."""
    return base + heart_max_speed * min(max(age_s, 0.0), heart_timeout)


class SampleGate:
    """Decides whether a heart sample is valid (module docstring); remembers the last valid one."""

    def __init__(self, heart_max_speed: float, outlier_gate: float, clock_tolerance: float) -> None:
        self.heart_max_speed = heart_max_speed
        self.outlier_gate = outlier_gate
        self.clock_tolerance_ns = round(clock_tolerance * 1e9)
        self._last: tuple[int, float, float, float] | None = None

    def check(self, stamp_ns: int, x: float, y: float, z: float, arrival_ns: int | None = None) -> str:
        """'' (valid: it becomes the last valid sample) or why not: non_finite, future, outlier."""
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
            return NON_FINITE
        if arrival_ns is not None and stamp_ns - arrival_ns > self.clock_tolerance_ns:
            return FUTURE
        last = self._last
        if last is not None:
            reach = self.heart_max_speed * (stamp_ns - last[0]) * 1e-9 + self.outlier_gate
            if math.dist((x, y, z), last[1:]) > reach:
                return OUTLIER
        self._last = (int(stamp_ns), x, y, z)
        return VALID


__all__ = ['FUTURE', 'HEART_MAX_SPEED', 'NON_FINITE', 'OUTLIER', 'VALID', 'SampleGate', 'allowed_distance']
