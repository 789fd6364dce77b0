"""The tracking envelope around the latest valid heart sample, aware of the sample's age (ROS-free).

The supervisor (``safety_supervisor``) only sees the heart through its samples. Between two of
them -- 4 ms at 257 Hz, 40 ms at 25 Hz, 0.2 s in a dropout -- the heart moves on unseen, so a tip
that follows the real heart perfectly is up to ``heart_max_speed x age`` from the latest sample.
The envelope therefore grows with the age of the latest valid sample:

    allowed(t) = max(base, unseen) + heart_max_speed * min(t - stamp_latest, heart_timeout)
    unseen     = max(heart_max_speed * min(interval, SLOWEST_SAMPLE_INTERVAL_S),
                     unseen_before - heart_max_speed * interval)

with ``base`` the tracking envelope (3 mm; the acquisition envelope at start-up) and ``interval``
the time between the latest valid sample and the one before it (0 when that is longer than
``heart_timeout``: a dropout, after which the heart data had stopped, not a sample interval; at
most 50 ms, the interval of the slowest sensor the controllers are built for). The first term is the envelope
when a sample arrives: a causal tracker has only just received it, and until then it knew the
heart only up to the sample before, over which the heart may have moved ``heart_max_speed x
interval`` unseen; an envelope tighter than that is a sensor limit, not a controller failure.
It changes nothing from 50 Hz up (0.15 m/s x 20 ms = 3 mm); at 25 Hz it is 6 mm. Measured on the
recorded phantom at 25 Hz (bags/phantom_heart_p0_25hz, a sharp systole at up to 0.10 m/s):
every controller's tip is 4.1-5.2 mm from a fresh sample in systole; with the envelope at 3 mm
there each one was stopped by the supervisor at 1.8-2.5 s and held for the rest of the run
(1.227 mm RMS for all three, where they track at 0.525-1.427 mm). A controller that leaves the
heart is still caught at once (test_system_safety.py: 7.38 mm from a fresh 25 Hz sample at
0.46 s).

After a gap in the data shorter than ``heart_timeout`` (a brief occlusion) the tracker learns
where the heart went from the first sample after it, and needs time to get there: the unseen
motion that sample brought (up to 7.5 mm) is not forgiven at the next sample, 4 ms later at 257
Hz, but shrinks at ``heart_max_speed`` per second of samples (``unseen_motion``: as fast as it
could have grown; 30 ms after a 50 ms gap). With the envelope back at 3 mm one sample after the
gap, every controller that had held or extrapolated through a 100 ms gap at 257 Hz was stopped
while catching up 3.6-4.8 mm (measured 2026-12-24 on bags/short_heart with NaN samples; the
engaged regulator's internal model, which rides through the gap 0.30 mm from the heart, was not).
The price: gaps that recur faster than the allowance shrinks (50 ms of samples lost every 80 ms)
keep the envelope near 7.5 mm for as long as they recur.

Once no valid sample has come for ``heart_timeout`` the heart data has stopped: the supervisor's
safe state (``heart_data_stopped``) holds the tip at rest; the envelope's centre stays the last
valid sample.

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
#: The slowest sensor the controllers are built for: 20 Hz (issue 9: "any sensor rate from 20 Hz") [s].
SLOWEST_SAMPLE_INTERVAL_S = 0.05

VALID, NON_FINITE, OUTLIER, FUTURE = '', 'non_finite', 'outlier', 'future'


def unseen_motion(
    interval_s: float, heart_max_speed: float, heart_timeout: float, before_m: float = 0.0
) -> float:
    """How far [m] the heart may have moved unseen when a valid sample arrives ``interval_s`` after
    the valid one before it, whose own was ``before_m`` (module docstring): heart_max_speed x the
    interval (at most SLOWEST_SAMPLE_INTERVAL_S), or what is left of ``before_m`` less
    heart_max_speed x the interval (a tracker catching up after a gap), the larger; 0 after a
    dropout longer than heart_timeout (the data had stopped: the safe state took over)."""
    if interval_s > heart_timeout:
        return 0.0
    interval = max(interval_s, 0.0)
    return max(
        heart_max_speed * min(interval, SLOWEST_SAMPLE_INTERVAL_S), before_m - heart_max_speed * interval
    )


def allowed_distance(
    base: float,
    age_s: float,
    heart_max_speed: float,
    heart_timeout: float,
    interval_s: float = 0.0,
    unseen_m: float | None = None,
) -> float:
    """The envelope's radius [m] around a valid sample ``age_s`` old that came ``interval_s`` after
    the valid sample before it (0: none before it), or whose unseen motion ``unseen_motion`` gave
    (``unseen_m``: the samples before it counted) (module docstring)."""
    unseen = unseen_motion(interval_s, heart_max_speed, heart_timeout) if unseen_m is None else unseen_m
    return max(base, unseen) + heart_max_speed * min(max(age_s, 0.0), heart_timeout)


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


__all__ = [
    'FUTURE',
    'HEART_MAX_SPEED',
    'NON_FINITE',
    'OUTLIER',
    'SLOWEST_SAMPLE_INTERVAL_S',
    'VALID',
    'SampleGate',
    'allowed_distance',
    'unseen_motion',
]
