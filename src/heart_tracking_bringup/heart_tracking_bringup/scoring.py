"""Score a recorded run bag with the core metrics and format the comparison table."""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path

from .core.metrics import (
    EffortScore,
    EstimatorScore,
    MetricsParams,
    TrackingScore,
    effort_score,
    estimator_score,
    tracking_score,
)
from .run_bag import RunRecord, read_run_bag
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
            'safety_events': self.safety.events if self.safety else 0,
            'safety_event_times_s': [t for t, _ in self.safety.event_times] if self.safety else [],
            'max_tip_poi_distance_mm': self.safety.max_distance_mm if self.safety else math.nan,
        }


def score_run(
    bag: str | Path, transient_s: float = 2.0, real_time_factor: float = math.nan, label: str | None = None
) -> RunScore:
    """Read ``bag`` and score it (truth: /heart/poi_truth, or /heart/poi when the bag has no truth)."""
    record = read_run_bag(bag)
    params = MetricsParams(transient_s=transient_s)
    t_truth, y_truth = (
        (record.truth_t, record.truth_p) if record.truth_t.size else (record.heart_t, record.heart_p)
    )
    tracking = tracking_score(record.joint_t, record.theta, record.dtheta, t_truth, y_truth, params)
    theta, tau = record.step_torques()
    effort = effort_score(theta, tau, params.robot) if tau.shape[0] else None
    estimator = estimator_score(record.estimate_t, record.estimate_w, record.freq_truth_t, record.freq_truth)
    return RunScore(
        label or Path(bag).parent.name,
        Path(bag),
        record,
        tracking,
        effort,
        estimator,
        real_time_factor,
        safety_outcome(record),
    )


def _f(value: float, digits: int = 3) -> str:
    return '-' if value is None or not math.isfinite(value) else f'{value:.{digits}f}'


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
        'safety events',
        'max tip-POI [mm]',
    ]
    rows = []
    for s in scores:
        peaks = '/'.join(f'{v:.3f}' for v in s.effort.peak_per_joint) if s.effort else '-'
        rows.append(
            [
                s.label,
                _f(s.tracking.rms_mm),
                _f(s.tracking.peak_mm),
                _f(s.tracking.rms_after_mm),
                _f(s.tracking.peak_after_mm),
                _f(s.effort.dynamic_rms if s.effort else math.nan, 4),
                peaks,
                _f(s.estimator.rms_w_r, 4),
                _f(s.estimator.rms_w_c, 4),
                _f(s.real_time_factor, 2),
                str(s.safety.events) if s.safety else '-',
                _f(s.safety.max_distance_mm, 2) if s.safety else '-',
            ]
        )
    if markdown:
        lines = ['| ' + ' | '.join(head) + ' |', '|' + '---|' * len(head)]
        lines += ['| ' + ' | '.join(r) + ' |' for r in rows]
        return '\n'.join(lines)
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h) for i, h in enumerate(head)]
    lines = ['  '.join(h.rjust(w) for h, w in zip(head, widths))]
    lines += ['  '.join(c.rjust(w) for c, w in zip(r, widths)) for r in rows]
    return '\n'.join(lines)


__all__ = ['EffortScore', 'RunScore', 'format_table', 'score_run']
