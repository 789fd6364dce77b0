"""What robot_sim's safety supervisor did in a recorded run, read back from the bag.

* the largest tip-to-POI distance: each ``/robot/tip`` sample (p(theta_k), stamped t_k) against
  the latest finite ``/heart/poi`` sample with stamp <= t_k -- the supervisor's own measure,
  recomputed from the recording, not taken from its word;
* the events and state changes from ``/diagnostics`` (status ``safety_supervisor``): the last
  message's ``events`` count, and every change of state with its time and cause.

``EXIT_SAFETY`` (``run_result``, named by ``runner`` too) is what a run that needed the supervisor exits with.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path

import numpy as np

from tracking_common_pkg import topics

from .run_bag import RunRecord, read_run_bag

#: The topics ``read_safety_outcome`` reads (a fraction of the bag).
SAFETY_TOPICS = (topics.ROBOT_TIP, topics.HEART_POI, topics.DIAGNOSTICS)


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


def apply_safety_outcome(result, robot_sim_stats: dict) -> bool:
    """Fill a ``run_result.RunResult``'s safety fields from robot_sim's stats (``robot_sim_stats``) and
    the bag's /diagnostics and tip/POI (``read_safety_outcome``); append the summary to its
    message. True when the supervisor acted (the runner then exits ``EXIT_SAFETY``)."""
    counters = robot_sim_stats.get('counters', {})
    result.safety_causes = {
        k.removeprefix('safety_cause_'): int(v)
        for k, v in counters.items()
        if k.startswith('safety_cause_') and v
    }
    outcome = read_safety_outcome(result.bag)
    result.safety_events = max(int(counters.get('safety_events', 0)), outcome.events)
    result.max_tip_poi_distance_mm = outcome.max_distance_mm
    outcome.events = result.safety_events
    result.message += f'; {outcome.summary()}'
    return bool(result.safety_events)


__all__ = [
    'SAFETY_TOPICS',
    'SafetyOutcome',
    'apply_safety_outcome',
    'read_safety_outcome',
    'safety_outcome',
    'tip_poi_distance',
]
