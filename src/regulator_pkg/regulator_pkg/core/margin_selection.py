"""Which model the engaged observer runs on a slow sensor, chosen by how well each predicts the
samples (``margin_selection_ratio``, issue 9).

Two models: the default one (oscillators below ``nyquist_margin``, 0.8, of the Nyquist frequency)
and the wide one (below ``wide_nyquist_margin``, 0.97; while no respiratory harmonic runs, the
cardiac harmonics up to ``n_cardiac_without_breathing`` too: ``ObserverGains.set_wide_margin``).
They differ only where an oscillator lies between the two margins, i.e. below about 30 Hz. There
they decide the error: on a heart whose beat repeats (the recorded phantom) the sharp systole's
7th and 8th harmonics are real and modelling them cuts the error by a quarter; on a heart whose
rate wanders from beat to beat they dephase between samples and cost more than they give. Which
case it is shows in the samples, as each model's one-sample-ahead miss (RMS over 4-10 s on the
bundled bags, default against wide: phantom 0.53-0.68 against 0.41-0.48 mm, video 0.50-0.55
against 0.63-0.72, apnoea 0.69-0.95 against 0.81-1.18).

So, while the two would run different oscillators, a copy of the engaged observer with the other
model (the *candidate*) runs beside it, fed the same samples and estimates (a step or
``WORK_GAP_NS`` later, so that no step does both observers' work), and the two
``PredictionScore`` (the exponentially weighted mean square of each sample's miss, time constant
``engagement.SCORE_TIME_CONSTANT``) are compared at every sample:

* at an engagement with the replayed Kalman start (``engagement_replay``), the other model is
  replayed from the same copy over the same samples, one batch of samples per control step from
  ``WORK_GAP_NS`` after the engagement (``engagement_replay.ReplayRun``, as the observer's own
  replay before it), and taken at once, when it has caught up (about 40 ms later at 25 Hz), if
  its miss over them is below ``margin_selection_ratio`` x the observer's;
* later, the candidate takes over once its RMS miss has stayed below ``margin_selection_ratio`` x
  the observer's for ``margin_selection_dwell`` [s] (from ``SCORE_TIME_CONSTANT`` after a copy
  started, so that its score is its own). Its oscillators have converged meanwhile, so the switch
  needs no second start.

Each switch is counted (``nyquist_margin_switches``, with both RMS misses in the message), and the
two swap roles. The candidate's own counts are dropped (the observer counts what the samples and
estimates did); a candidate that restarts (lost the heart) is dropped and copied again at the
next estimate.

Cost, only while the models differ: one more observer fed at the sensor rate (at 25 Hz 1 % of
real time: the offline loop's CPU over 20 s of the phantom and video 2.54-2.59 -> 2.74-2.84 s),
one more design per estimate (3-4 ms, 20 ms after the observer's), and the second replay (a
design, then about 0.4 ms per control step for 30-60 steps, once).
"""

from __future__ import annotations

from collections.abc import Callable
import copy
import math

import numpy as np

from tracking_common_pkg.core.types import FrequencyEstimate, HeartSamples

from .engagement import SCORE_TIME_CONSTANT
from .engagement_replay import ObserverReplay, ReplayRun
from .harmonic_observer import HarmonicObserver

Count = Callable[..., None]
#: The candidate's heavy work (a copy, a design: 3-5 ms) waits this long after the owner's (an
#: estimate applied, an engagement) and after its own [ns], and its other work (the samples, the
#: replay) runs one piece per step and never in a step where the observer was fed: the slowest
#: step stays the owner's own (an estimate or the engagement's design, 3-4 ms at 25-30 Hz, as
#: without the selection), not the sum of both.
WORK_GAP_NS = 20_000_000


def _silent(name: str, message: str | None = None) -> None:
    """The candidate's counts: dropped (the observer counts what the samples and estimates did)."""


class _Replay(ReplayRun):
    """The other model's replayed Kalman start, run a little at a time (``ReplayRun``, one sample
    batch per step): first the estimate applied to the copy with the other margin (a design),
    then the samples, until it has caught up."""

    def __init__(
        self,
        taken: tuple[HarmonicObserver, int, list[HeartSamples]],
        estimate: FrequencyEstimate,
        wide: bool,
    ) -> None:
        trial, stamp_ns, samples = taken
        super().__init__(trial, stamp_ns, samples, estimate, batches=1)
        self.wide = wide

    def step(self) -> tuple[bool, HarmonicObserver | None]:
        """One step's work: (done, the caught-up observer or None when it failed)."""
        if self.fed < 0:
            self.trial.wide_margin = self.wide  # the estimate rebuilds the oscillators with it
            return (False, None) if self.design() else (True, None)
        done, failure = self.advance()
        if failure is not None:
            return True, None
        if done:
            self.trial._count = _silent
            return True, self.trial
        return False, None


class MarginSelection:
    """The candidate observer with the other Nyquist margin, and the switch (module docstring).

    Args:
        ratio: the candidate takes over when its RMS miss stays below this x the observer's (0 = off).
        dwell_s: for this long [s].
        shared: objects the copies share with the observer (the owner, the parameters, the robot
            model), never copied.
    """

    def __init__(self, ratio: float, dwell_s: float, shared: tuple[object, ...]) -> None:
        self.ratio = float(ratio)
        self.dwell_s = float(dwell_s)
        self._shared = shared
        self.candidate: HarmonicObserver | None = None
        #: the engagement's second replay until it has caught up
        self._pending: _Replay | None = None
        self._scored_from_ns = 0  # the candidate's score is its own from here
        self._better_since_ns: int | None = None
        self._quiet_from_ns = 0  # no heavy work before (WORK_GAP_NS)
        self._estimate_due: FrequencyEstimate | None = None  # for the candidate, deferred
        self._queued: list[HeartSamples] = []  # samples for the candidate, deferred
        self._renew_due = False  # ``renew`` deferred

    def drop(self) -> None:
        """No candidate and no pending work (the owner disengaged)."""
        self.candidate = None
        self._pending = None
        self._estimate_due = None
        self._renew_due = False
        self._queued = []

    @property
    def busy(self) -> bool:
        """True while deferred work waits (the owner calls ``chosen`` at every step then)."""
        return bool(
            self._pending is not None or self._estimate_due is not None or self._renew_due or self._queued
        )

    def _busy_until(self, t_ns: int) -> None:
        self._quiet_from_ns = max(self._quiet_from_ns, t_ns + WORK_GAP_NS)

    def feed(self, heart: HeartSamples, t_ns: int) -> None:
        """The samples the observer was just fed at step t_ns: kept for the candidate, which is
        fed them at a later step (``chosen``: never in the step the observer did its own work)."""
        if not len(heart):
            return
        if self._pending is not None:
            self._pending.append(heart)
        if self.candidate is not None:
            self._queued.append(heart)
        self._quiet_from_ns = max(self._quiet_from_ns, t_ns + 1)

    def _feed_queued(self) -> None:
        """The candidate fed what the observer was fed; one that restarts is dropped."""
        candidate, queued = self.candidate, self._queued
        self._queued = []
        if candidate is None:
            return
        resets = candidate.resets
        for heart in queued:
            candidate.feed(heart, None)
        if candidate.resets != resets:
            self.candidate = None

    def apply_estimate(self, estimate: FrequencyEstimate, t_ns: int) -> None:
        """An estimate the observer was just given: the candidate gets it ``WORK_GAP_NS`` later,
        then ``renew`` runs (``chosen``); an engagement's replay not yet run is dropped."""
        self._pending = None
        self._estimate_due = estimate if self.candidate is not None else None
        self._renew_due = True
        self._busy_until(t_ns)

    def renew(self, observer: HarmonicObserver, t_ns: int) -> None:
        """After the observer's oscillators may have changed (an estimate, engagement): start a
        candidate with the other margin if there is none and the margins run different oscillators;
        drop it if they no longer do."""
        if self.candidate is not None:
            if np.array_equal(self.candidate.active, observer.active):
                self.candidate = None
            return
        if not observer.margins_differ():
            return
        self._busy_until(t_ns)
        candidate = copy.deepcopy(observer, {id(o): o for o in self._shared})
        candidate._count = _silent
        candidate.set_wide_margin(not observer.wide_margin, t_ns)
        if not np.array_equal(candidate.active, observer.active):
            self.watch(candidate, t_ns + int(SCORE_TIME_CONSTANT * 1e9))

    def watch(self, candidate: HarmonicObserver, scored_from_ns: int) -> None:
        """Compare ``candidate`` with the observer from ``scored_from_ns`` on (``chosen``)."""
        self.candidate = candidate
        self._scored_from_ns = scored_from_ns
        self._better_since_ns = None

    def start_replayed(
        self, replay: ObserverReplay, estimate: FrequencyEstimate, observer: HarmonicObserver, t_ns: int
    ) -> None:
        """At an engagement with the replayed Kalman start (``observer``, its result): the other
        model is replayed likewise from the same copy over the same samples and those fed since,
        a little per step from ``WORK_GAP_NS`` later on (``chosen``; module docstring)."""
        self.drop()
        self._busy_until(t_ns)
        if observer.margins_differ() and (taken := replay.take()) is not None:
            self._pending = _Replay(taken, estimate, not observer.wide_margin)

    def _better(self, candidate: HarmonicObserver, observer: HarmonicObserver) -> bool:
        return candidate.score.mean_square < self.ratio * self.ratio * observer.score.mean_square

    def _switch(
        self, candidate: HarmonicObserver, observer: HarmonicObserver, t_ns: int, count: Count, why: str
    ) -> None:
        p = observer.params
        model = (
            f'the wide model (oscillators up to {p.wide_nyquist_margin:g} of the Nyquist frequency)'
            if candidate.wide_margin
            else f'the default model (oscillators up to {p.nyquist_margin:g} of the Nyquist frequency)'
        )
        count(
            'nyquist_margin_switches',
            f't={t_ns} ns: {model} from here: it predicted the samples '
            f'{math.sqrt(candidate.score.mean_square) * 1e3:.3f} mm RMS against '
            f'{math.sqrt(observer.score.mean_square) * 1e3:.3f} mm {why}',
        )
        candidate._count = count

    def chosen(self, observer: HarmonicObserver, t_ns: int, count: Count) -> HarmonicObserver:
        """The observer to run on from step ``t_ns``: the candidate once it has predicted the samples
        better for ``dwell_s`` (counted ``nyquist_margin_switches``), else ``observer``. After an
        engagement with the replayed Kalman start the other model is replayed first, and taken at
        once if it predicted the replayed samples better."""
        if t_ns < self._quiet_from_ns:
            return observer
        if self._queued:  # then the comparison below, which is cheap
            self._feed_queued()
            self._quiet_from_ns = t_ns + 1  # one piece of work per step
        elif self._pending is not None:
            return self._resolve(observer, t_ns, count)
        elif self._estimate_due is not None:
            if self.candidate is not None:
                self.candidate.apply_estimate(self._estimate_due, t_ns)
            self._estimate_due = None
            self._busy_until(t_ns)
            return observer
        elif self._renew_due:
            self._renew_due = False
            self.renew(observer, t_ns)
            return observer
        candidate = self.candidate
        if candidate is None or t_ns < self._scored_from_ns:
            return observer
        if not self._better(candidate, observer):
            self._better_since_ns = None
            return observer
        if self._better_since_ns is None:
            self._better_since_ns = t_ns
        if (t_ns - self._better_since_ns) * 1e-9 < self.dwell_s:
            return observer
        self._switch(candidate, observer, t_ns, count, f'for {self.dwell_s:g} s')
        observer._count = _silent
        self.watch(observer, t_ns)  # the other way round from here (fed the same all along)
        return candidate

    def _resolve(self, observer: HarmonicObserver, t_ns: int, count: Count) -> HarmonicObserver:
        assert self._pending is not None
        designing = self._pending.fed < 0
        done, other = self._pending.step()
        if designing:
            self._busy_until(t_ns)
        if not done:
            return observer
        self._pending = None
        if other is None or np.array_equal(other.active, observer.active):
            return observer
        if not self._better(other, observer):
            self.watch(other, t_ns)
            return observer
        self._switch(other, observer, t_ns, count, 'over the replayed samples')
        observer._count = _silent
        self.watch(observer, t_ns)
        return other


__all__ = ['MarginSelection']
