"""What robot_sim's safety supervisor did in a recorded run, read back from the bag.

* the largest tip-to-POI distance: each ``/robot/tip`` sample (p(theta_k), stamped t_k) against
  the latest finite ``/heart/poi`` sample with stamp <= t_k -- the supervisor's own measure,
  recomputed from the recording, not taken from its word;
* the events and state changes from ``/diagnostics`` (status ``safety_supervisor``): the last
  message's ``events`` count, and every change of state with its time and cause;
* whether the tip left the supervisor's envelope (``envelope_judge.envelope_terms``: the distance
  less what the heart may have moved since the latest valid sample, the acquisition envelope at
  the start) by more than ``DIVERGED_MARGIN_MM``: a diverged run, whatever the supervisor said
  (it may be disabled, ``safety.enabled: false``, or have missed it).

``EXIT_SAFETY`` (``run_result``, named by ``runner`` too) is what a run that needed the supervisor,
or diverged, exits with.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path

import numpy as np

from tracking_common_pkg import topics

from .envelope_judge import EnvelopeModel, envelope_terms
from .run_bag import RunRecord, read_run_bag

#: The topics ``read_safety_outcome`` reads (a fraction of the bag).
SAFETY_TOPICS = (topics.ROBOT_TIP, topics.HEART_POI, topics.DIAGNOSTICS)
#: ... and ``apply_safety_outcome``: the recorder's lag (wall clock) and the truth (injected outliers).
JUDGED_TOPICS = (*SAFETY_TOPICS, topics.JOINT_STATES, topics.HEART_POI_TRUTH)
#: How far past the envelope the recorded tip may go [mm] before the run counts as diverged (the
#: fault campaign's margin: the bag's view of when a sample arrived is not robot_sim's own).
DIVERGED_MARGIN_MM = 1.0


@dataclass
class SafetyOutcome:
    """Attributes:
    events: safe-state entries (the last /diagnostics ``events``; 0 without diagnostics).
    max_distance_mm: largest |tip - latest POI| over the run [mm] (NaN without data).
    changes: (t [s], state, cause) at each recorded state change, the first state included.
    diagnostics: /diagnostics messages of the supervisor in the bag.
    """

    events: int = 0
    max_distance_mm: float = math.nan
    changes: list[tuple[float, str, str]] = field(default_factory=list)
    diagnostics: int = 0

    @property
    def acted(self) -> bool:
        return self.events > 0

    @property
    def event_times(self) -> list[tuple[float, str]]:
        """(t [s], cause) of every event: a change from tracking to the safe state."""
        return [
            (t, cause)
            for (_, before, _), (t, state, cause) in zip(self.changes, self.changes[1:])
            if before == 'tracking' and state == 'safe_state'
        ] + [(t, c) for t, state, c in self.changes[:1] if state == 'safe_state']

    def summary(self) -> str:
        distance = '-' if not math.isfinite(self.max_distance_mm) else f'{self.max_distance_mm:.2f} mm'
        if not self.acted:
            return f'safety supervisor: no event; max tip-POI distance {distance}'
        causes = ', '.join(f'{cause} at {t:.3f} s' for t, cause in self.event_times)
        final = self.changes[-1][1] if self.changes else '?'
        return (
            f'safety supervisor acted: {self.events} event(s) ({causes}); final state {final}; '
            f'max tip-POI distance {distance}'
        )


def tip_poi_distance(
    tip_t: np.ndarray, tip: np.ndarray, heart_t: np.ndarray, heart_p: np.ndarray
) -> np.ndarray:
    """|tip_i - latest finite POI with stamp <= tip_t[i]| [m] per tip sample (NaN before the first)."""
    finite = np.all(np.isfinite(heart_p), axis=1)
    ht, hp = heart_t[finite], heart_p[finite]
    out = np.full(tip_t.shape[0], math.nan)
    if ht.size == 0:
        return out
    idx = np.searchsorted(ht, tip_t, side='right') - 1
    ok = idx >= 0
    out[ok] = np.linalg.norm(tip[ok] - hp[idx[ok]], axis=1)
    return out


def safety_outcome(record: RunRecord) -> SafetyOutcome:
    d = tip_poi_distance(record.tip_t, record.tip, record.heart_t, record.heart_p)
    finite = d[np.isfinite(d)]
    changes: list[tuple[float, str, str]] = []
    for t, state, cause in zip(record.safety_t.tolist(), record.safety_state, record.safety_cause):
        if not changes or changes[-1][1] != state:
            changes.append((t, state, cause))
    return SafetyOutcome(
        events=int(record.safety_events[-1]) if record.safety_events.size else 0,
        max_distance_mm=float(finite.max() * 1e3) if finite.size else math.nan,
        changes=changes,
        diagnostics=int(record.safety_t.size),
    )


def read_safety_outcome(bag: str | Path) -> SafetyOutcome:
    """``safety_outcome`` of the bag, reading only ``SAFETY_TOPICS``; raises ``RunBagError``."""
    return safety_outcome(read_run_bag(bag, only=SAFETY_TOPICS))


def envelope_breach(
    record: RunRecord, model: EnvelopeModel, margin_mm: float = DIVERGED_MARGIN_MM
) -> tuple[float, float] | None:
    """(the tip's largest excess over the envelope [mm], its time [s of the run]) when the recorded
    tip went farther than ``margin_mm`` past the envelope ``model`` allows, else None; a tip that
    is not finite is a breach (excess inf, at the first such sample), never a pass."""
    terms = envelope_terms(record, 0.0, model)
    if terms is None:
        return None
    t, _, beyond = terms
    start = record.tip_t[0] if record.tip_t.size else 0.0
    unknown = np.flatnonzero(~np.isfinite(beyond))
    if unknown.size:
        return math.inf, float(t[unknown[0]] - start)
    worst = int(np.argmax(beyond))
    excess_mm = float(beyond[worst] - model.envelope_m) * 1e3
    if not excess_mm > margin_mm:
        return None
    return excess_mm, float(t[worst] - start)


def divergence(record: RunRecord, model: EnvelopeModel, supervised: bool) -> str:
    """How the recorded tip left the envelope ``model`` allows (``envelope_breach``), for the run's
    message; '' when it did not. ``supervised`` False: robot_sim's supervisor was disabled."""
    breach = envelope_breach(record, model)
    if breach is None:
        return ''
    excess_mm, t = breach
    who = 'is disabled (robot_sim safety.enabled: false)' if not supervised else 'did not act'
    if not math.isfinite(excess_mm):
        return f'the recorded tip is not finite at {t:.3f} s, and the safety supervisor {who}'
    return (
        f'the tip went {excess_mm:.2f} mm past the safety envelope at {t:.3f} s '
        f'(envelope {model.envelope_m * 1e3:g} mm around the latest POI sample, grown by its age; '
        f'{DIVERGED_MARGIN_MM:g} mm allowed), and the safety supervisor {who}'
    )


def apply_safety_outcome(
    result, robot_sim_stats: dict, envelope: EnvelopeModel | None = None, supervised: bool = True
) -> bool:
    """Fill a ``run_result.RunResult``'s safety fields from robot_sim's stats (``robot_sim_stats``) and
    the bag's /diagnostics and tip/POI (``safety_outcome``); append the summary to its message. True
    when the supervisor acted or the tip left the ``envelope`` (robot_sim's ``safety.*``;
    ``supervised`` False: its supervisor was disabled) by more than ``DIVERGED_MARGIN_MM``, so the
    run diverged (the runner then exits ``EXIT_SAFETY``)."""
    counters = robot_sim_stats.get('counters', {})
    result.safety_causes = {
        k.removeprefix('safety_cause_'): int(v)
        for k, v in counters.items()
        if k.startswith('safety_cause_') and v
    }
    record = read_run_bag(result.bag, only=JUDGED_TOPICS)
    outcome = safety_outcome(record)
    result.safety_events = max(int(counters.get('safety_events', 0)), outcome.events)
    result.max_tip_poi_distance_mm = outcome.max_distance_mm
    outcome.events = result.safety_events
    result.message += f'; {outcome.summary()}'
    if result.safety_events:
        return True
    result.divergence = divergence(record, envelope if envelope is not None else EnvelopeModel(), supervised)
    if not result.divergence:
        return False
    result.message += f'; DIVERGED: {result.divergence}'
    return True


__all__ = [
    'DIVERGED_MARGIN_MM',
    'JUDGED_TOPICS',
    'SAFETY_TOPICS',
    'SafetyOutcome',
    'apply_safety_outcome',
    'divergence',
    'envelope_breach',
    'read_safety_outcome',
    'safety_outcome',
    'tip_poi_distance',
]
