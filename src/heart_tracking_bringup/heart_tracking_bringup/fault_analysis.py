"""Evidence of one fault run, read from its bag and the runner's result (``fault_campaign``).

* ``max_distance_mm``: the largest |tip - POI| from ``settle_s`` after both exist, /robot/tip
  against the latest valid measured /heart/poi at or before each tip stamp (``valid_poi``);
* ``max_envelope_mm``: the same distance less what the supervisor's envelope grows by
  (``envelope_judge.envelope_terms``, where validity, the sample's age and arrival, the gaps and
  the acquisition are described), compared with ``envelope`` + margin by the campaign;
* ``max_heart_distance_mm``: the same against the heart that really moved: ``truth`` when given
  (the original bag's truth for a sensor fault, e.g. during a dropout), else /heart/poi_truth;
* ``safe_after_s``: from the fault (for a fault that hides the heart from ``safe_from_s``: from
  the last valid sample the robot had, ``last_valid_before_gap``; ``safe_due_s`` after it the
  data was stale for the supervisor, normally heart_timeout) to the first /diagnostics status ``safety_supervisor`` at
  level ERROR (the supervisor's safe state); ``recovered``: that status is OK again at the end;
* ``non_finite_effort``: /joint_states rows whose effort (the torque the plant applied) is
  not finite;
* ``missing_before_fault``: per topic, messages stamped before the fault (minus ``guard_s``) that
  the bag does not hold (lockstep): the step topics must hold every step t_k = k / rate, and
  /heart/poi every sample of the heart bag the source replayed; not checked in wall-clock mode,
  where robot_sim skips steps when starved (documented) and what is published before the
  recorder matches is reported by the runner, not an error;
* ``bag_vs_stats``: topics whose count read back from the bag differs from the publishers'
  stats (lockstep) or the recorder's received count (wall clock), when the runner got them
  (every publisher shut down by itself).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from tracking_common_pkg import topics

from .envelope_judge import EnvelopeModel, envelope_distances_mm, valid_poi
from .run_bag import RunBagError, RunRecord, read_run_bag

DIAGNOSTICS = '/diagnostics'
SUPERVISOR = 'safety_supervisor'
STEP_TOPICS = (
    topics.CLOCK,
    topics.JOINT_STATES,
    topics.ROBOT_TIP,
    topics.EFFORT_COMMANDS,
    topics.TRACKING_ERROR,
)
_ERROR = 2
#: robot_sim's ``safety.*`` defaults.
DEFAULT_ENVELOPE = EnvelopeModel()


@dataclass
class SupervisorTrace:
    """/diagnostics statuses of the supervisor: stamps [s], levels, messages."""

    t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    level: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    message: list[str] = field(default_factory=list)


@dataclass
class FaultEvidence:
    readable: bool
    why_unreadable: str = ''
    max_distance_mm: float = math.nan
    max_envelope_mm: float = math.nan
    max_heart_distance_mm: float = math.nan
    safe_after_s: float = math.nan
    recovered: str = '-'
    non_finite_effort: int = 0
    missing_before_fault: dict[str, int] = field(default_factory=dict)
    bag_vs_stats: dict[str, tuple[int, int]] = field(default_factory=dict)
    supervisor_present: bool = False
    starved_s: float = 0.0  # robot_sim recorded no step for this long before the safe state [s]
    safe_due_s: float = math.nan  # heart hidden: when the safe state was due, from the last sample [s]


def _level(value) -> int:
    """DiagnosticStatus.level (a byte) as an int."""
    return value[0] if isinstance(value, (bytes, bytearray)) else int(value)


def supervisor_trace(bag: Path) -> SupervisorTrace:
    store = get_typestore(Stores.ROS2_JAZZY)
    t, level, message = [], [], []
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == DIAGNOSTICS]
        if not conns:  # (an empty list would read every topic)
            return SupervisorTrace()
        for conn, _, raw in reader.messages(connections=conns):
            msg = store.deserialize_cdr(raw, conn.msgtype)
            for status in msg.status:
                if status.name == SUPERVISOR:
                    t.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
                    level.append(_level(status.level))
                    message.append(status.message)
    return SupervisorTrace(np.array(t), np.array(level, dtype=int), message)


def tip_distance_mm(
    rec: RunRecord,
    settle_s: float,
    truth: tuple[np.ndarray, np.ndarray] | None = None,
    until_s: float = math.inf,
) -> float:
    """Largest |tip - latest heart position| [mm] from settle_s after both tip and heart exist."""
    if rec.tip_t.size == 0:
        return math.nan
    if truth is not None:
        ref_t, ref_p = truth
    elif rec.truth_t.size:
        ref_t, ref_p = rec.truth_t, rec.truth_p
    else:
        finite = np.all(np.isfinite(rec.heart_p), axis=1)
        ref_t, ref_p = rec.heart_t[finite], rec.heart_p[finite]
    if ref_t.size == 0:
        return math.nan
    keep = (rec.tip_t >= max(rec.tip_t[0], ref_t[0]) + settle_s) & (rec.tip_t < until_s)
    tip_t, tip = rec.tip_t[keep], rec.tip[keep]
    index = np.searchsorted(ref_t, tip_t, side='right') - 1
    valid = index >= 0
    if not np.any(valid):
        return math.nan
    return float(np.max(np.linalg.norm(tip[valid] - ref_p[index[valid]], axis=1)) * 1e3)


def last_valid_before_gap(
    rec: RunRecord, model: EnvelopeModel, hidden_s: float, t0: float
) -> tuple[float, float]:
    """For a fault that hides the heart from ``hidden_s`` [s of the run]: (the stamp of the latest
    valid sample the robot had when its heart data stopped, when that was) [s of the run] -- the
    first recorded robot step (tip stamp) from ``hidden_s`` on at which the latest valid sample
    available then (``valid_poi``: from its arrival) is older than heart_timeout, as the
    supervisor judges it (normally that sample's stamp + heart_timeout; later when samples
    arrived late, e.g. a wall-clock backlog)."""
    ts, _, avail = valid_poi(rec, model)
    tips = rec.tip_t[rec.tip_t - t0 >= hidden_s]
    index = np.searchsorted(avail, tips, side='right') - 1
    ok = index >= 0
    age = tips[ok] - ts[index[ok]]
    # heart data that stops must have flowed: a wall-clock start-up backlog (samples that first
    # arrive already older than heart_timeout, released by a relay in one burst) is not it
    flowing = np.flatnonzero(age <= model.heart_timeout_s)
    late = np.flatnonzero(age > model.heart_timeout_s)
    late = late[late > flowing[0]] if flowing.size else late[:0]
    if not late.size:
        return hidden_s, math.inf if not flowing.size else hidden_s + model.heart_timeout_s
    return float(ts[index[ok][late[0]]] - t0), float(tips[ok][late[0]] - t0)


def starved_s(rec: RunRecord, from_s: float, to_s: float, t0: float, rate: float) -> float:
    """How far [s] robot_sim ran behind its own plant clock between ``from_s`` and ``to_s`` (wall
    clock: its process starved; its supervisor, in the same process, decides that much late and
    stamps arrivals that much late): the longest time it recorded no step (less one step), or the
    largest delay of its /joint_states' send times (the log times) beyond their median, whichever
    is larger."""
    t = rec.tip_t - t0
    window = (t >= from_s) & (t <= to_s)
    gap = max(float(np.max(np.diff(t[window]))) - 1.0 / rate, 0.0) if np.count_nonzero(window) > 1 else 0.0
    lag = 0.0
    if rec.joint_log_t.size == rec.joint_t.size and rec.joint_t.size:
        late = rec.joint_log_t - rec.joint_t
        tj = rec.joint_t - t0
        inside = (tj >= from_s) & (tj <= to_s)
        if np.any(inside):
            lag = max(float(np.max(late[inside]) - np.median(late)), 0.0)
    return max(gap, lag)


def _missing_steps(stamps_s: np.ndarray, cutoff_s: float, rate: float) -> int:
    """Lockstep steps t_k = k / rate stamped before ``cutoff_s`` that are not in ``stamps_s``."""
    k = np.unique(np.round(np.asarray(stamps_s) * rate).astype(np.int64))
    expected = int(math.ceil(cutoff_s * rate - 1e-9)) if cutoff_s > 0 else 0
    return int(expected - k[(k >= 0) & (k < expected)].size)


def analyse(
    bag: Path,
    *,
    fault_s: float,
    rate: float,
    lockstep: bool,
    heart_stamps_s: np.ndarray,
    published: dict[str, tuple[int, int]],
    settle_s: float = 1.0,
    guard_s: float = 0.05,
    truth: tuple[np.ndarray, np.ndarray] | None = None,
    model: EnvelopeModel = DEFAULT_ENVELOPE,
    safe_from_s: float | None = None,
) -> FaultEvidence:
    """The evidence (module docstring). Times from t = 0 (lockstep) or the first /joint_states
    stamp (wall clock); ``fault_s`` NaN = no fault: every message of the run is checked."""
    try:
        rec = read_run_bag(bag)
    except RunBagError as exc:
        return FaultEvidence(readable=False, why_unreadable=str(exc).split(': ', 1)[-1])
    ev = FaultEvidence(readable=True)
    ev.max_distance_mm, ev.max_envelope_mm = envelope_distances_mm(rec, settle_s, model)
    ev.max_heart_distance_mm = tip_distance_mm(rec, settle_s, truth)
    ev.non_finite_effort = int(np.count_nonzero(~np.all(np.isfinite(rec.effort), axis=1)))
    t0 = 0.0 if lockstep or rec.joint_t.size == 0 else float(rec.joint_t[0])
    end = (float(rec.joint_t[-1]) - t0 + 1.0 / rate) if rec.joint_t.size else 0.0
    cutoff = end if math.isnan(fault_s) else fault_s - guard_s
    stamps = {
        topics.CLOCK: rec.clock_t,
        topics.JOINT_STATES: rec.joint_t,
        topics.ROBOT_TIP: rec.tip_t,
        topics.EFFORT_COMMANDS: rec.command_t,
        topics.TRACKING_ERROR: rec.error_t,
    }
    if lockstep:
        for topic in STEP_TOPICS:
            ev.missing_before_fault[topic] = _missing_steps(stamps[topic], cutoff, rate)
        want = np.round(heart_stamps_s[heart_stamps_s < cutoff] * 1e9).astype(np.int64)
        have = np.round(rec.heart_t * 1e9).astype(np.int64)
        ev.missing_before_fault[topics.HEART_POI] = int(np.setdiff1d(want, have).size)
    ev.missing_before_fault = {t: n for t, n in ev.missing_before_fault.items() if n}
    for topic, (pub, received) in published.items():
        want = pub if lockstep else received  # wall clock: the start-up loss is reported, not checked
        if rec.counts.get(topic, 0) != want:
            ev.bag_vs_stats[topic] = (want, rec.counts.get(topic, 0))
    trace = supervisor_trace(bag)
    ev.supervisor_present = trace.t.size > 0
    if ev.supervisor_present:
        t = trace.t - t0
        since = 0.0 if math.isnan(fault_s) else fault_s
        if safe_from_s is not None and not math.isnan(safe_from_s):
            since, due = last_valid_before_gap(rec, model, safe_from_s, t0)
            ev.safe_due_s = due - since
        bad = np.flatnonzero((t >= since) & (trace.level >= _ERROR))
        if bad.size:
            ev.safe_after_s = float(t[bad[0]] - since)
            ev.starved_s = starved_s(rec, since, float(t[bad[0]]), t0, rate)
            ev.recovered = 'y' if trace.level[-1] < _ERROR else 'n'
    return ev
