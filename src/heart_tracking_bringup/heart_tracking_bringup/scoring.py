"""Score a recorded run bag with the core metrics and format the comparison table."""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path

import numpy as np

from .core.metrics import (
    SCORED_AGAINST_TEXT,
    SCORED_AGAINST_TRUTH,
    EffortScore,
    EstimatorScore,
    MetricsParams,
    TrackingScore,
    effort_score,
    estimator_score,
    scoring_reference,
    tracking_score,
)
from .run_bag import RunBagError, RunRecord, read_run_bag
from .safety_outcome import SafetyOutcome, safety_outcome


@dataclass
class RunScore:
    label: str
    bag: Path
    record: RunRecord
    tracking: TrackingScore
    effort: EffortScore | None
    estimator: EstimatorScore
    real_time_factor: float = math.nan
    #: ``core.metrics.SCORED_AGAINST_TRUTH`` or ``SCORED_AGAINST_MEASURED``.
    scored_against: str = SCORED_AGAINST_TRUTH
    safety: SafetyOutcome | None = None

    def as_dict(self) -> dict:
        return {
            'label': self.label,
            'bag': str(self.bag),
            'rms_mm': self.tracking.rms_mm,
            'peak_mm': self.tracking.peak_mm,
            'rms_after_mm': self.tracking.rms_after_mm,
            'peak_after_mm': self.tracking.peak_after_mm,
            'dynamic_torque_rms_nm': self.effort.dynamic_rms if self.effort else math.nan,
            'peak_torque_nm': [float(v) for v in self.effort.peak_per_joint] if self.effort else [],
            'rms_torque_nm': [float(v) for v in self.effort.rms_per_joint] if self.effort else [],
            'continuous_limit_nm': [float(v) for v in self.effort.continuous_limit] if self.effort else [],
            'estimator_rms_w_r': self.estimator.rms_w_r,
            'estimator_rms_w_c': self.estimator.rms_w_c,
            'estimates': self.estimator.count,
            'real_time_factor': self.real_time_factor,
            'scored_against': self.scored_against,
            'safety_events': self.safety.events if self.safety else 0,
            'safety_event_times_s': [t for t, _ in self.safety.event_times] if self.safety else [],
            'max_tip_poi_distance_mm': self.safety.max_distance_mm if self.safety else math.nan,
        }


@dataclass(frozen=True)
class Scores:
    """The three scores of one run and what the tracking error was scored against."""

    tracking: TrackingScore
    effort: EffortScore | None
    estimator: EstimatorScore
    scored_against: str


def score_arrays(
    joint: tuple[np.ndarray, np.ndarray, np.ndarray],
    steps: tuple[np.ndarray, np.ndarray],
    heart: tuple[np.ndarray, np.ndarray],
    truth: tuple[np.ndarray, np.ndarray],
    estimates: tuple[np.ndarray, np.ndarray],
    frequency_truth: tuple[np.ndarray, np.ndarray],
    params: MetricsParams,
) -> Scores:
    """Score one run from arrays (a run bag's, or the offline loop's): ``joint`` = (t [s], theta,
    dtheta), ``steps`` = (theta, tau) at the control steps, ``heart`` / ``truth`` = (t [s],
    positions [m]) measured / noise-free (empty truth: scored against the measured POI),
    ``estimates`` = (t_b [s], (w_r, w_c)), ``frequency_truth`` = (t [s], (w_r, w_c))."""
    t_ref, y_ref, against = scoring_reference(*truth, *heart)
    tracking = tracking_score(*joint, t_ref, y_ref, params)
    theta, tau = steps
    effort = effort_score(theta, tau, params.robot) if np.asarray(tau).shape[0] else None
    return Scores(tracking, effort, estimator_score(*estimates, *frequency_truth), against)


def score_run(
    bag: str | Path, transient_s: float = 2.0, real_time_factor: float = math.nan, label: str | None = None
) -> RunScore:
    """Read ``bag`` and score it (against /heart/poi_truth, or /heart/poi when the bag has no truth:
    ``RunScore.scored_against`` says which)."""
    record = read_run_bag(bag)
    if record.joint_t.size < 2:
        topics_found = ', '.join(sorted(record.counts)) or 'none of the graph topics'
        raise RunBagError(
            f'{bag}: not a run bag: {record.joint_t.size} /joint_states message(s) (it holds '
            f'{topics_found}; a heart bag is replayed with cardiac run --bag, not scored)'
        )
    scores = score_arrays(
        (record.joint_t, record.theta, record.dtheta),
        record.step_torques(),
        (record.heart_t, record.heart_p),
        (record.truth_t, record.truth_p),
        (record.estimate_t, record.estimate_w),
        (record.freq_truth_t, record.freq_truth),
        MetricsParams(transient_s=transient_s),
    )
    return RunScore(
        label or Path(bag).parent.name,
        Path(bag),
        record,
        scores.tracking,
        scores.effort,
        scores.estimator,
        real_time_factor,
        scores.scored_against,
        safety_outcome(record),
    )


def format_number(value: float | None, digits: int = 3) -> str:
    return '-' if value is None or not math.isfinite(value) else f'{value:.{digits}f}'


def render_table(head: list[str], rows: list[list[str]], markdown: bool = False) -> str:
    """A table of strings: right-aligned columns for the terminal, or a markdown table."""
    if markdown:
        lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
        lines += ['| ' + ' | '.join(r) + ' |' for r in rows]
        return '\n'.join(lines)
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(head)]
    lines = ['  '.join(h.rjust(w) for h, w in zip(head, widths))]
    lines += ['  '.join(c.rjust(w) for c, w in zip(r, widths)) for r in rows]
    return '\n'.join(lines)


def scored_against_sentence(scores: list[RunScore]) -> str:
    """What the runs' tracking errors were scored against (``core.metrics.SCORED_AGAINST_TEXT``),
    e.g. 'scored against the noise-free heart truth (/heart/poi_truth) at its samples'."""
    kinds = sorted({s.scored_against for s in scores})
    return '; '.join(SCORED_AGAINST_TEXT[k] for k in kinds)


def format_table(scores: list[RunScore], markdown: bool = False) -> str:
    """The comparison table (one row per run)."""
    head = [
        'controller',
        'RMS [mm]',
        'peak [mm]',
        'RMS after [mm]',
        'peak after [mm]',
        'tau_dyn RMS [N m]',
        'peak abs(tau) j1/j2/j3 [N m]',
        'w_r err RMS',
        'w_c err RMS [rad/s]',
        'RTF',
        'scored against',
        'safety events',
        'max tip-POI [mm]',
    ]
    rows = []
    for s in scores:
        peaks = '/'.join(f'{v:.3f}' for v in s.effort.peak_per_joint) if s.effort else '-'
        rows.append(
            [
                s.label,
                format_number(s.tracking.rms_mm),
                format_number(s.tracking.peak_mm),
                format_number(s.tracking.rms_after_mm),
                format_number(s.tracking.peak_after_mm),
                format_number(s.effort.dynamic_rms if s.effort else math.nan, 4),
                peaks,
                format_number(s.estimator.rms_w_r, 4),
                format_number(s.estimator.rms_w_c, 4),
                format_number(s.real_time_factor, 2),
                s.scored_against,
                str(s.safety.events) if s.safety else '-',
                format_number(s.safety.max_distance_mm, 2) if s.safety else '-',
            ]
        )
    return render_table(head, rows, markdown)


__all__ = [
    'EffortScore',
    'RunScore',
    'Scores',
    'format_table',
    'render_table',
    'score_arrays',
    'score_run',
    'scored_against_sentence',
]
