"""Collect a controller's inputs in any arrival order; release each step's inputs canonically.

Messages from DDS arrive in an order that depends on the machine's load. ``ControllerInputSync``
buffers them and hands the controller core, for each control step t_k, exactly:

* the joint state stamped t_k (steps are served oldest first),
* every heart sample with stamp <= t_k not yet handed out, in stamp order -- released only once
  the set is known complete (a sample with stamp > t_k arrived, or end of data),
* every estimate whose boundary is due at t_k (``EstimateSchedule.due_index``) not yet handed
  out, in boundary order -- in strict mode the step waits for each of them, unless the heart
  data ended before that boundary.

In strict (lockstep) mode the result is a pure function of the data, whatever the arrival order.
In relaxed (wall-clock) mode a step is released as soon as its joint state is there, with
whatever samples and estimates have arrived by then.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
import math

import numpy as np

from .timing import EstimateSchedule, seconds_to_ns
from .types import FrequencyEstimate, HeartSamples, StepInputs


def _empty_heart() -> HeartSamples:
    """One shared empty batch (read-only arrays) for the many steps that get no new sample."""
    empty = HeartSamples.empty()
    empty.stamps_ns.flags.writeable = False
    empty.positions.flags.writeable = False
    return empty


_EMPTY_HEART = _empty_heart()
_isfinite = math.isfinite


@dataclass
class SyncCounters:
    """Inputs the synchroniser refused (each with a reason) or had to wait for."""

    non_monotonic_heart: int = 0
    non_finite_heart: int = 0
    duplicate_estimates: int = 0
    non_monotonic_joint_states: int = 0
    non_finite_joint_states: int = 0
    extra: dict = field(default_factory=dict)

    def as_dict(self) -> dict[str, int]:
        out = {k: v for k, v in self.__dict__.items() if k != 'extra'}
        out.update(self.extra)
        return out


class ControllerInputSync:
    """See module docstring. ``strict=True`` for lockstep, ``False`` for wall clock."""

    def __init__(self, schedule: EstimateSchedule, strict: bool = True) -> None:
        self._schedule = schedule
        self._strict = strict
        self._heart_stamps: deque[int] = deque()
        self._heart_positions: deque[tuple[float, float, float]] = deque()
        self._last_heart_ns: int | None = None
        self._end_of_data_ns: int | None = None
        self._end_boundary: tuple[int, int] | None = None  # (end of data, its last boundary)
        self._estimates: dict[int, FrequencyEstimate] = {}  # boundary index -> estimate
        self._next_estimate_index = 1
        self._due = (0, 0, 0)  # (from, until, due index) of _due_index's memo (empty)
        self._joint_states: deque[tuple[int, np.ndarray, np.ndarray]] = deque()
        self._last_joint_ns: int | None = None
        self.counters = SyncCounters()

    # -- inputs ---------------------------------------------------------------------------
    def add_heart_sample(self, stamp_ns: int, position: np.ndarray) -> bool:
        """Buffer one POI sample. Returns False (and counts it) if it is refused."""
        p = np.asarray(position, dtype=float).reshape(3)
        x, y, z = p.tolist()
        if self._last_heart_ns is not None and stamp_ns <= self._last_heart_ns:
            self.counters.non_monotonic_heart += 1
            return False
        if not (_isfinite(x) and _isfinite(y) and _isfinite(z)):
            # Refused, but its stamp still says the sensor has reported up to here: without it a
            # lockstep step whose watermark sample is NaN would wait for ever (fault campaign).
            self.counters.non_finite_heart += 1
            self._last_heart_ns = int(stamp_ns)
            return False
        self._last_heart_ns = int(stamp_ns)
        self._heart_stamps.append(int(stamp_ns))
        self._heart_positions.append((x, y, z))
        return True

    def add_heart_samples(self, stamps_ns: list[int], positions: list[list[float]]) -> int:
        """``add_heart_sample`` for each sample of a batch given as Python ints and float triples (a
        bag's stream, fed ahead of the steps); returns how many were accepted."""
        accepted = 0
        last = self._last_heart_ns
        keep_stamp, keep_position = self._heart_stamps.append, self._heart_positions.append
        for stamp_ns, (x, y, z) in zip(stamps_ns, positions, strict=True):
            stamp_ns = int(stamp_ns)
            x, y, z = float(x), float(y), float(z)
            if last is not None and stamp_ns <= last:
                self.counters.non_monotonic_heart += 1
                continue
            last = stamp_ns
            if not (_isfinite(x) and _isfinite(y) and _isfinite(z)):
                self.counters.non_finite_heart += 1  # its stamp still counts (add_heart_sample)
                continue
            keep_stamp(stamp_ns)
            keep_position((x, y, z))
            accepted += 1
        self._last_heart_ns = last
        return accepted

    def set_end_of_data(self, last_stamp_ns: int) -> None:
        """The source has published every sample; the last one is stamped ``last_stamp_ns``."""
        self._end_of_data_ns = int(last_stamp_ns)

    def add_estimate(self, estimate: FrequencyEstimate) -> bool:
        """Buffer a frequency estimate; its boundary index is taken from its stamp."""
        cycle_ns = self._schedule.cycle_s * 1e9
        n = int(round(estimate.stamp_ns / cycle_ns))
        if self._strict and self._schedule.boundary_ns(n) != estimate.stamp_ns:
            # Not on a boundary: in lockstep this is a contract violation; keep it under the
            # nearest boundary index anyway so a later exact one can replace it.
            self.counters.extra['off_boundary_estimates'] = (
                self.counters.extra.get('off_boundary_estimates', 0) + 1
            )
        if not self._strict:
            n = max(self._estimates, default=self._next_estimate_index - 1) + 1
            n = max(n, self._next_estimate_index)
        if n < self._next_estimate_index or n in self._estimates:
            self.counters.duplicate_estimates += 1
            return False
        self._estimates[n] = estimate
        return True

    def add_joint_state(
        self,
        stamp_ns: int,
        theta: np.ndarray,
        dtheta: np.ndarray,
        values: Sequence[float] | None = None,
    ) -> bool:
        """Queue the measured joint state of one control step. ``values``: the six numbers of
        ``theta`` and ``dtheta`` as Python floats when the caller has them (then ``theta`` and
        ``dtheta`` must be (3,) float arrays: the lockstep loop's path, no conversions)."""
        if values is None:
            q = np.asarray(theta, dtype=float).reshape(3)
            dq = np.asarray(dtheta, dtype=float).reshape(3)
            values = q.tolist() + dq.tolist()
        else:
            q, dq = theta, dtheta
        if not all(map(_isfinite, values)):
            self.counters.non_finite_joint_states += 1
            return False
        if self._last_joint_ns is not None and stamp_ns <= self._last_joint_ns:
            self.counters.non_monotonic_joint_states += 1
            return False
        self._last_joint_ns = int(stamp_ns)
        self._joint_states.append((int(stamp_ns), q, dq))
        return True

    def drop_stale_joint_states(self) -> int:
        """Wall clock: keep only the newest queued joint state; returns how many were dropped."""
        dropped = 0
        while len(self._joint_states) > 1:
            self._joint_states.popleft()
            dropped += 1
        self.counters.extra['skipped_steps'] = self.counters.extra.get('skipped_steps', 0) + dropped
        return dropped

    # -- release --------------------------------------------------------------------------
    @property
    def end_of_data_ns(self) -> int | None:
        return self._end_of_data_ns

    @property
    def pending_joint_states(self) -> int:
        return len(self._joint_states)

    def _heart_complete(self, t_ns: int) -> bool:
        """Every sample with stamp <= t_ns is here: a later one arrived, or the last one did.

        The end-of-data marker travels on its own topic and may overtake the last samples, so
        it completes the set only once the sample it names has arrived.
        """
        if self._last_heart_ns is None:
            return False
        if self._last_heart_ns > t_ns:
            return True
        return self._end_of_data_ns is not None and self._last_heart_ns >= self._end_of_data_ns

    def _due_index(self, t_ns: int) -> int:
        """``schedule.due_index(t_ns)``, memoized over the interval of step times it holds for:
        n for boundary_ns(n) + latency <= t_ns < boundary_ns(n + 1) + latency (asked every step)."""
        lo, hi, n = self._due
        if lo <= t_ns < hi:
            return n
        schedule = self._schedule
        n = schedule.due_index(t_ns)
        latency_ns = seconds_to_ns(schedule.latency_s)
        lo = schedule.boundary_ns(n) + latency_ns if n > 0 else -(2**63)
        self._due = (lo, schedule.boundary_ns(n + 1) + latency_ns, n)
        return n

    def _due_estimate_indices(self, t_ns: int) -> range:
        last = self._due_index(t_ns)
        end = self._end_of_data_ns
        if end is not None:
            # No estimate exists for a boundary after the last sample (memoized: asked every step).
            if self._end_boundary is None or self._end_boundary[0] != end:
                self._end_boundary = (end, self._schedule.last_boundary_at_or_before(end))
            last = min(last, self._end_boundary[1])
        return range(self._next_estimate_index, last + 1)

    def waiting_for(self) -> str:
        """Human-readable list of what the next step still needs (for stall messages)."""
        if not self._joint_states:
            return 'a /joint_states message for the next step'
        t_ns = self._joint_states[0][0]
        missing = []
        if self._strict and not self._heart_complete(t_ns):
            last = 'none' if self._last_heart_ns is None else f'{self._last_heart_ns} ns'
            missing.append(f'/heart/poi samples after t={t_ns} ns (latest {last}) or /heart/end_of_data')
        if self._strict:
            for n in self._due_estimate_indices(t_ns):
                if n not in self._estimates:
                    missing.append(f'/heart/frequencies for boundary t_b={self._schedule.boundary_ns(n)} ns')
                    break
        return ', '.join(missing) if missing else 'nothing (ready)'

    def next_step(self) -> StepInputs | None:
        """The next step's inputs if complete (strict) or available (relaxed), else None."""
        if not self._joint_states:
            return None
        t_ns, theta, dtheta = self._joint_states[0]
        due = self._due_estimate_indices(t_ns)
        if self._strict:
            if not self._heart_complete(t_ns):
                return None
            if due and any(n not in self._estimates for n in due):
                return None
            indices: Sequence[int] = due  # a range (usually empty: no estimate due this step)
        else:
            indices = sorted(n for n in self._estimates if n >= self._next_estimate_index)
        self._joint_states.popleft()
        stamps = []
        positions = []
        while self._heart_stamps and self._heart_stamps[0] <= t_ns:
            stamps.append(self._heart_stamps.popleft())
            positions.append(self._heart_positions.popleft())
        heart = (
            HeartSamples(np.array(stamps, dtype=np.int64), np.array(positions).reshape(-1, 3))
            if stamps
            else _EMPTY_HEART
        )
        estimates = tuple(self._estimates.pop(n) for n in indices) if indices else ()
        if indices:
            self._next_estimate_index = indices[-1] + 1
        return StepInputs(
            stamp_ns=t_ns,
            theta=theta,
            dtheta=dtheta,
            heart=heart,
            estimates=estimates,
            end_of_data_ns=self._end_of_data_ns,
        )
