"""The Kalman start replayed at engagement (engagement 'data', ``engagement_replay_samples``).

Until the first usable estimate the robot follows the POI, and the observer runs with the drift
alone. When an estimate supports w_c, the harmonics join with the Kalman start (prior variance
``observer_prior_variance``, the Riccati recursion sample by sample): they need a few dozen samples
to converge, 1-2 s at 25 Hz, which the engagement blend used to wait for. Instead, the observer
is taken back to a copy of itself ``engagement_replay_samples``-2x that many samples earlier, the
estimate is applied there, and the samples since are fed again: at engagement the harmonics have
converged over those samples, as if the estimate had come then. The frequencies are the same
either way (the estimate's); only the past samples are used twice.

The replay runs a little at a time (``ReplayRun``): at the estimate, the copy with the estimate
applied (one design, as the estimate would cost the live observer); then at most
``REPLAY_BATCHES_PER_STEP`` sample batches per control step, the samples fed to the live observer
meanwhile appended, and the engagement at the step it has caught up (at 25-60 Hz 9-16 ms after the
estimate; the follower steers the robot until then). Run in one step, the replay of 32-64 samples
took 13-21 ms (33 ms on the loaded 2-core machine of a wall-clock graph), and a wall-clock robot held
the last torque meanwhile: on the recorded phantom the tip drifted 5 mm off the heart.

Cost: a copy of the observer (0.4-0.5 ms) every ``engagement_replay_samples`` samples before
engagement, one design at the estimate, then about 0.4 ms per replayed sample, at most
``REPLAY_BATCHES_PER_STEP`` per step. A replay whose observer restarts or leaves the workspace is
discarded (counted), and the estimate is applied to the live observer as without replay. Measured
on the suite and held-out seeds: docs/architecture.md, "The Kalman start replayed at engagement".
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
#: Sample batches (a step's samples: one at sensor rates below the control rate) a replay feeds
#: per control step: about 0.4 ms each, so no step of the replay is much slower than an estimate's
#: (and none after one that needed a design: ``HarmonicObserver.designs``).
REPLAY_BATCHES_PER_STEP = 4

Count = Callable[..., None]


class ReplayRun:
    """A copy of the observer replayed a little at a time (``engagement_replay``, and the other
    model's replay in ``margin_selection``): ``design`` applies the estimate at the copy's step,
    then each ``advance`` feeds at most ``batches`` of the samples, those the live observer is fed
    meanwhile ``append``-ed, until it has caught up. The copy's counts are kept (``applying``: the
    estimate's own; the samples' are dropped, the live observer counted what they did)."""

    def __init__(
        self,
        trial: HarmonicObserver,
        stamp_ns: int,
        samples: list[HeartSamples],
        estimate: FrequencyEstimate,
        batches: int = REPLAY_BATCHES_PER_STEP,
    ) -> None:
        self.trial, self.stamp_ns, self.estimate = trial, stamp_ns, estimate
        self.samples = list(samples)
        self.batches = int(batches)
        self.fed = -1  # -1: the estimate not applied yet
        self.counted: list[tuple[str, str | None]] = []
        self.applying: list[tuple[str, str | None]] = []
        trial._count = lambda name, message=None: self.counted.append((name, message))

    def append(self, heart: HeartSamples) -> None:
        self.samples.append(heart)

    def design(self) -> bool:
        """The estimate applied at the copy's step (a design); False if the copy rejects it."""
        accepted = self.trial.apply_estimate(self.estimate, self.stamp_ns, restart=True)
        self.applying = self.counted[:]
        self.counted.clear()
        self.fed = 0
        return accepted

    def advance(self) -> tuple[bool, str | None]:
        """One step's batches, fewer if one needed a design (3-7 ms: the decay ramp's, or the
        adaptive bandwidth's check): (caught up, or failed; why it failed: the replayed observer
        lost the heart, or None)."""
        trial = self.trial
        designs = trial.designs
        end = min(len(self.samples), self.fed + self.batches)
        while self.fed < end and trial.designs == designs:
            trial.feed(self.samples[self.fed], None)
            self.fed += 1
        end = self.fed
        failures = [message or name for name, message in self.counted if name in FAILURE_COUNTERS]
        self.counted.clear()
        if failures:
            return True, failures[0]
        return end == len(self.samples), None

    @property
    def replayed_samples(self) -> int:
        return sum(len(heart) for heart in self.samples)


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
        self._run: ReplayRun | None = None

    def _memo(self) -> dict[int, object]:
        return {id(o): o for o in self._shared}

    def before_feed(self, observer: HarmonicObserver, t_ns: int, heart: HeartSamples) -> None:
        """Called (not engaged) before ``observer.feed(heart)`` at step ``t_ns``: a new copy when the
        newest holds ``window_samples`` samples, and ``heart`` kept for a replay (from the first
        step at which the observer's gain is designed for the measured sensor interval), and
        appended to the replay running."""
        if self.window_samples <= 0 or not len(heart) or not observer.designed_for_interval:
            return  # a copy is designed for the measured sensor interval (the first 8 intervals)
        if self._run is not None:
            self._run.append(heart)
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

    @property
    def running(self) -> bool:
        """A replay was started and has not caught up yet (``advance`` at every step)."""
        return self._run is not None

    def clear(self) -> None:
        self._segments.clear()
        self._run = None

    def start(self, estimate: FrequencyEstimate) -> bool:
        """Start the replay for ``estimate``: a copy of the oldest copy with the estimate applied at
        its step (the design, in this step); the samples are fed by ``advance``. False (nothing
        started) if there is no copy or the copy rejects the estimate (the copies stay, and a
        replay running goes on; the live observer rejects it too and counts why). A replay still
        running is replaced by one for a newer estimate that the copy accepts."""
        if not self._segments:
            return False
        oldest = self._segments[0]
        run = ReplayRun(
            copy.deepcopy(oldest.observer, self._memo()),
            oldest.stamp_ns,
            [heart for segment in self._segments for heart in segment.samples],
            estimate,
        )
        if not run.design():
            return False
        self._run = run
        return True

    def advance(self, count: Count) -> tuple[HarmonicObserver | None, int] | None:
        """One step of the running replay: None while it runs; once it has caught up (the observer,
        how many samples it replayed), the counts of applying the estimate forwarded to ``count``
        and the observer counting to it from then on; (None, 0) if the replayed observer lost the
        heart (only ``engagement_replays_discarded`` counted, the copies dropped: the owner then
        applies the estimate to the live observer)."""
        run = self._run
        if run is None:
            return None
        done, failure = run.advance()
        if not done:
            return None
        self._run = None
        if failure is not None:
            self._segments.clear()
            count(
                'engagement_replays_discarded',
                f'estimate t_b={run.estimate.stamp_ns} ns: the replayed observer lost the heart '
                f'({failure}); applied to the live observer instead',
            )
            return None, 0
        for name, message in run.applying:
            count(name, message)
        run.trial._count = count
        return run.trial, run.replayed_samples

    @property
    def estimate(self) -> FrequencyEstimate | None:
        """The estimate of the running replay (None when none runs)."""
        return None if self._run is None else self._run.estimate


__all__ = ['FAILURE_COUNTERS', 'REPLAY_BATCHES_PER_STEP', 'ObserverReplay', 'ReplayRun']
