"""What robot_sim's safety envelope allows a recorded run, read from its bag: the judge of every
run (``safety_outcome``: exit 6 past it) and of the fault campaign (``fault_analysis``).

``envelope_terms``: per /robot/tip sample, |tip - the latest valid measured /heart/poi at or
before it| less ``heart_max_speed`` x that sample's age (capped at ``heart_timeout_s``) and less
what the heart's unseen motion over the interval before that sample adds to the envelope when it
arrives (``heart_max_speed`` x the interval beyond ``envelope``: 3 mm at 25 Hz, nothing from
50 Hz up; after a short gap carried over the next samples, ``safety_envelope.unseen_motion``):
the envelope the supervisor enforces (``robot_sim_pkg.core.safety_envelope``). Valid samples
(``valid_poi``): finite, within ``outlier_m`` of the truth when the bag has it at the same
stamps, and not stamped more than ``clock_tolerance_s`` after they reached the graph
(``poi_arrival_s``; wall clock: the sensor's clock ahead). Not scored for ``reacquire_s`` after
heart data comes back from a gap longer than ``heart_timeout_s`` (the heart moved unseen: the
first new sample can be farther than the envelope from a tip held at rest; the safe law brings
the tip back to it within that time). Likewise when the supervisor's acquisition ends
(``acquisition_s`` after the first step with a valid POI: its envelope shrinks from
max(``acquisition_envelope_m``, initial distance + 1 mm) to ``envelope_m``, and a tip not yet
inside -- a controller that started late, the robot held by the watchdog -- puts it in its safe
state at once): until the tip is inside the tracking envelope, at most ``reacquire_s``, it is
held to the acquisition envelope instead (reported as the excess over the tracking envelope, so
the same bound applies); from then on to the tracking envelope.

Wall clock: the bag's log time is when the recorder got to a message, late by the recorder's
own lag when it falls behind on a loaded machine (measured: 0.2-0.35 s for seconds); robot_sim
got the same sample on time. Judged by those log times, samples stamped 0.2 s ahead (the clock
jump) looked valid although the supervisor had rejected every one (its /diagnostics distance to
its POI unchanged), and on-time samples looked late (a gap the supervisor never saw). So a
sample's arrival (``poi_arrival_s``) is its log time less the recorder's lag then, measured on
robot_sim's /joint_states logged around it (their log time less their stamp, beyond its median:
the recorder logs the topics in the order their messages arrived, so a sample logged between
two robot steps reached the graph between them).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from robot_sim_pkg.core.safety_envelope import unseen_motion
from robot_sim_pkg.core.safety_params import ACQUISITION_SLACK, SafetySupervisorParams

from .run_bag import RunRecord

_SAFETY = SafetySupervisorParams()  # robot_sim's safety.* defaults: the model cannot drift from them


@dataclass(frozen=True)
class EnvelopeModel:
    """What the supervisor's envelope allows (robot_sim ``safety.*`` defaults): see the module docstring."""

    heart_max_speed: float = _SAFETY.heart_max_speed  # [m/s] safety.heart_max_speed
    heart_timeout_s: float = _SAFETY.heart_timeout  # [s] safety.heart_timeout
    clock_tolerance_s: float = _SAFETY.heart_clock_tolerance  # [s] safety.heart_clock_tolerance
    outlier_m: float = 0.005  # [m] farther from the truth: an injected outlier, not heart data
    reacquire_s: float = 0.1  # [s] not scored after heart data returns from a gap
    envelope_m: float = _SAFETY.envelope  # [m] safety.envelope
    acquisition_s: float = _SAFETY.acquisition_time  # [s] safety.acquisition_time
    acquisition_envelope_m: float = _SAFETY.acquisition_envelope  # [m] safety.acquisition_envelope
    acquisition_slack_m: float = ACQUISITION_SLACK  # [m] the initial distance's slack

    @classmethod
    def of(cls, params: SafetySupervisorParams) -> EnvelopeModel:
        """The envelope a run's own robot_sim ``safety.*`` parameters (``params``) allow."""
        return cls(
            heart_max_speed=params.heart_max_speed,
            heart_timeout_s=params.heart_timeout,
            clock_tolerance_s=params.heart_clock_tolerance,
            envelope_m=params.envelope,
            acquisition_s=params.acquisition_time,
            acquisition_envelope_m=params.acquisition_envelope,
        )


def recorder_lag_s(rec: RunRecord, log_t: np.ndarray) -> np.ndarray:
    """The recorder's own lag [s] at the log times ``log_t``: how much later than usual it logged
    robot_sim's /joint_states around then (log time less stamp, beyond its median; interpolated
    between the steps logged before and after, constant outside; 0 without them, as in lockstep)."""
    if rec.joint_log_t.size != rec.joint_t.size or rec.joint_t.size == 0:
        return np.zeros_like(log_t)
    late = rec.joint_log_t - rec.joint_t
    order = np.argsort(rec.joint_log_t, kind='stable')
    excess = np.maximum(late[order] - np.median(late), 0.0)
    return np.interp(log_t, rec.joint_log_t[order], excess)


def poi_arrival_s(rec: RunRecord) -> np.ndarray:
    """When each /heart/poi sample reached the graph [s]: its log time less the recorder's lag
    then (module docstring; lockstep: the log time is the stamp, the lag 0)."""
    return rec.heart_log_t - recorder_lag_s(rec, rec.heart_log_t)


def valid_poi(rec: RunRecord, model: EnvelopeModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(stamps [s], positions [m], available from [s]) of the measured POI samples the envelope
    is built on. A sample is usable from its stamp or its arrival (``poi_arrival_s``), whichever
    is later, never earlier."""
    valid = np.all(np.isfinite(rec.heart_p), axis=1)
    if rec.truth_t.size == rec.heart_t.size and np.array_equal(rec.truth_t, rec.heart_t):
        valid &= ~(np.linalg.norm(rec.heart_p - rec.truth_p, axis=1) > model.outlier_m)
    available = rec.heart_t
    if rec.heart_log_t.size == rec.heart_t.size:
        arrival = poi_arrival_s(rec)
        valid &= ~(rec.heart_t - arrival > model.clock_tolerance_s)
        available = np.maximum.accumulate(np.maximum(rec.heart_t, arrival))
    return rec.heart_t[valid], rec.heart_p[valid], available[valid]


def envelope_distances_mm(
    rec: RunRecord, settle_s: float, model: EnvelopeModel = EnvelopeModel()
) -> tuple[float, float]:
    """(largest |tip - latest valid POI|, largest of that less heart_max_speed x the sample's age)
    [mm] from ``settle_s`` after both exist (module docstring)."""
    terms = envelope_terms(rec, settle_s, model)
    if terms is None:
        return math.nan, math.nan
    _, distance, beyond = terms
    return float(distance.max() * 1e3), float(beyond.max() * 1e3)


def envelope_terms(
    rec: RunRecord, settle_s: float, model: EnvelopeModel = EnvelopeModel()
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """``envelope_distances_mm``'s terms per scored tip sample: (tip stamps [s], |tip - latest valid
    POI| [m], that less what the envelope grows by [m]); None without a tip and a valid POI."""
    ref_t, ref_p, ref_avail = valid_poi(rec, model)
    if rec.tip_t.size == 0 or ref_t.size == 0:
        return None
    start = max(rec.tip_t[0], ref_avail[0])  # the supervisor's first step with a valid POI
    keep = rec.tip_t >= start + settle_s
    returns = ref_avail[1:][np.diff(ref_avail) > model.heart_timeout_s]  # data back after a gap
    for r in returns:
        keep &= ~((rec.tip_t >= r) & (rec.tip_t < r + model.reacquire_s))
    tip_t, tip = rec.tip_t[keep], rec.tip[keep]
    index = np.searchsorted(ref_avail, tip_t, side='right') - 1
    valid = index >= 0
    if not np.any(valid):
        return None
    distance = np.linalg.norm(tip[valid] - ref_p[index[valid]], axis=1)
    age = np.clip(tip_t[valid] - ref_t[index[valid]], 0.0, model.heart_timeout_s)
    # what the interval before each sample adds to the envelope when it arrives (the supervisor's
    # own rule, safety_envelope.unseen_motion, carried over the samples after a gap), per sample,
    # then per tip stamp
    unseen, per_sample_list = 0.0, []
    for dt in np.diff(ref_t, prepend=ref_t[0]).tolist():
        unseen = unseen_motion(dt, model.heart_max_speed, model.heart_timeout_s, unseen)
        per_sample_list.append(max(model.envelope_m, unseen))
    per_sample = np.array(per_sample_list)
    arrival_extra = (per_sample - model.envelope_m)[index[valid]]
    beyond = distance - model.heart_max_speed * age - arrival_extra
    # the acquisition envelope until the tip is inside the tracking one after the acquisition, at
    # most reacquire_s (module docstring), as the excess over the tracking envelope
    first = int(np.searchsorted(rec.tip_t, start, side='left'))
    first_ref = int(np.searchsorted(ref_avail, rec.tip_t[first], side='right')) - 1
    initial = float(np.linalg.norm(rec.tip[first] - ref_p[first_ref]))
    extra = max(model.acquisition_envelope_m, initial + model.acquisition_slack_m) - model.envelope_m
    t, end = tip_t[valid], start + model.acquisition_s
    inside = np.flatnonzero((t >= end) & (beyond <= model.envelope_m))
    until = min(t[inside[0]] if inside.size else math.inf, end + model.reacquire_s)
    acquiring = t < until  # the larger of the acquisition envelope and the arrival term applies
    beyond[acquiring] += arrival_extra[acquiring] - np.maximum(max(extra, 0.0), arrival_extra[acquiring])
    return t, distance, beyond
