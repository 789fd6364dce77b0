"""The Kalman start replayed at engagement (engagement 'data', ``engagement_replay_samples``).

Until the first usable estimate the robot follows the POI, and the observer runs with the drift
alone. When an estimate supports w_c, the harmonics join with the Kalman start (prior variance
``observer_prior_variance``, the Riccati recursion sample by sample): they need a few dozen samples
to converge, 1-2 s at 25 Hz, which the engagement blend used to wait for. Instead, the observer
is taken back to a copy of itself ``engagement_replay_samples``-2x that many samples earlier, the
estimate is applied there, and the samples since are fed again: at engagement the harmonics have
converged over those samples, as if the estimate had come then. The frequencies are the same
either way (the estimate's); only the past samples are used twice.

Cost: a copy of the observer (0.4-0.5 ms) every ``engagement_replay_samples`` samples before
engagement, and one replay of at most twice that many samples at engagement (about 0.5 ms per
sample: at most 64 samples, 32 ms, once; below robot_sim's 50 ms ``command_timeout`` in a
wall-clock run). A replay whose observer restarts or leaves the workspace is discarded (counted),
and the estimate is applied to the live observer as without replay. Measured on the suite and
held-out seeds: docs/architecture.md, "The Kalman start replayed at engagement".
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
import copy
from dataclasses import dataclass, field

from tracking_common_pkg.core.types import FrequencyEstimate, HeartSamples

from .harmonic_observer import HarmonicObserver

#: Counters that discard a replay: its observer lost the heart where the live one may not have.
FAILURE_COUNTERS = frozenset({'observer_resets', 'internal_model_failures'})

Count = Callable[..., None]


@dataclass
class _Segment:
    """A copy of the observer before some samples, and those samples (fed to the live one)."""

    observer: HarmonicObserver
    stamp_ns: int  # the control step the copy was taken at
    samples: list[HeartSamples] = field(default_factory=list)
    n: int = 0


class ObserverReplay:
    """Copies of the observer before engagement, and the replay at it (module docstring).

    Args:
        window_samples: a copy every this many samples; a replay spans this to twice as many
            (0 = off).
        shared: objects the copies share with the live observer (the owner whose ``_count`` it
            calls, the parameters, the robot model), never copied.
    """

    def __init__(self, window_samples: int, shared: tuple[object, ...]) -> None:
        self.window_samples = int(window_samples)
        self._shared = shared
        self._segments: deque[_Segment] = deque(maxlen=2)

    def _memo(self) -> dict[int, object]:
        return {id(o): o for o in self._shared}

    def before_feed(self, observer: HarmonicObserver, t_ns: int, heart: HeartSamples) -> None:
        """Called (not engaged) before ``observer.feed(heart)`` at step ``t_ns``: a new copy when the
        newest holds ``window_samples`` samples, and ``heart`` kept for a replay (from the first
        step at which the observer's gain is designed for the measured sensor interval)."""
        if self.window_samples <= 0 or not len(heart) or not observer.designed_for_interval:
            return  # a copy is designed for the measured sensor interval (the first 8 intervals)
        if not self._segments or self._segments[-1].n >= self.window_samples:
            self._segments.append(_Segment(copy.deepcopy(observer, self._memo()), t_ns))
        newest = self._segments[-1]
        newest.samples.append(heart)
        newest.n += len(heart)

    def take(self) -> tuple[HarmonicObserver, int, list[HeartSamples]] | None:
        """(the oldest copy itself, the step it was taken at [ns], every sample since) for a replay
        run elsewhere (``margin_selection``), or None without a copy; this one is cleared."""
        if not self._segments:
            return None
        oldest = self._segments[0]
        samples = [heart for segment in self._segments for heart in segment.samples]
        self.clear()
        return oldest.observer, oldest.stamp_ns, samples

    @property
    def samples(self) -> int:
        """How many samples a replay now feeds again (``window_samples`` to twice that, or fewer)."""
        return sum(segment.n for segment in self._segments)

    def clear(self) -> None:
        self._segments.clear()

    def replayed(self, estimate: FrequencyEstimate, count: Count) -> HarmonicObserver | None:
        """The oldest copy with ``estimate`` applied at its step and the samples since fed again;
        the copies stay for another replay until ``clear`` (the owner's engagement) or ``take``;
        the counts of applying the estimate are forwarded to ``count``, not those of the replayed
        samples (the live observer counted what they did: samples used, interval changes,
        exclusions when the interval was first measured);
        None (nothing forwarded) if there is no copy, the copy rejects the estimate (the copies
        stay), or the replayed observer lost the heart (``engagement_replays_discarded``; the
        copies are dropped, as after a replay)."""
        if not self._segments:
            return None
        oldest = self._segments[0]
        trial = copy.deepcopy(oldest.observer, self._memo())
        counted: list[tuple[str, str | None]] = []
        trial._count = lambda name, message=None: counted.append((name, message))
        if not trial.apply_estimate(estimate, oldest.stamp_ns, restart=True):
            return None  # the live observer rejects it too (and counts why); the copies stay
        applying = list(counted)  # the estimate's own counts (applied, exclusions, design)
        counted.clear()
        for segment in self._segments:
            for heart in segment.samples:
                trial.feed(heart, None)
        failures = [message or name for name, message in counted if name in FAILURE_COUNTERS]
        if failures:
            self.clear()
            count(
                'engagement_replays_discarded',
                f'estimate t_b={estimate.stamp_ns} ns: the replayed observer lost the heart '
                f'({failures[0]}); applied to the live observer instead',
            )
            return None
        trial._count = count
        for name, message in applying:
            count(name, message)
        return trial


__all__ = ['FAILURE_COUNTERS', 'ObserverReplay']
