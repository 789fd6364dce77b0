"""``cardiac report``: markdown + PNG figures from recorded run bags alone (matplotlib, Agg).

Figures (the paper's numbering): 1 heart data, 2 its spectrum with the estimated frequencies,
3 / 5 3-D tracking error of the regulator / the MPC (one figure per controller), 4 the
regulator's torque, 6 error versus effort of every run side by side. The safety supervisor's
safe-state entries (from /diagnostics) are dashed red lines on the error figures, and the table
has its events and the largest tip-to-POI distance per run.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
import sys

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt
import numpy as np

from .core.metrics import M_TO_MM, amplitude_spectrum
from .run_bag import RunBagError
from .scoring import RunScore, format_table, score_run, scored_against_sentence

FIGURE_NUMBERS = {'output_regulator': 3, 'mpc_controller': 5}


def find_runs(paths: list[Path]) -> list[tuple[str, Path, float, bool]]:
    """(label, bag, real-time factor or NaN, found) for each run under ``paths``; ``found``: the
    bag was found in a directory of runs (``<dir>/<run>/bag``), not named itself."""
    runs = []
    for path in paths:
        found = False
        if (path / 'metadata.yaml').is_file():
            candidates = [path]
        elif (path / 'bag' / 'metadata.yaml').is_file():
            candidates = [path / 'bag']
        else:
            candidates = sorted(p.parent for p in path.glob('*/bag/metadata.yaml'))
            found = True
        if not candidates:
            raise RunBagError(f'{path}: no run bag (expected a bag directory, <run>/bag or <dir>/<run>/bag)')
        for bag in candidates:
            run_dir = bag.parent if bag.name == 'bag' else bag
            rtf = math.nan
            label = run_dir.name
            run_json = run_dir / 'run.json'
            if run_json.is_file():
                info = json.loads(run_json.read_text())
                rtf = float(info.get('result', {}).get('real_time_factor') or math.nan)
                label = info.get('result', {}).get('controller', label)
            runs.append((label, bag, rtf, found))
    return runs


def _fig_heart(score: RunScore, out: Path) -> str:
    rec = score.record
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(9, 6))
    for i, (ax, name) in enumerate(zip(axes, 'xyz')):
        ax.plot(rec.heart_t, rec.heart_p[:, i] * M_TO_MM, lw=0.6, label='measured /heart/poi')
        if rec.truth_t.size:
            ax.plot(rec.truth_t, rec.truth_p[:, i] * M_TO_MM, lw=0.6, label='truth')
        ax.set_ylabel(f'{name} [mm]')
        ax.grid(alpha=0.3)
    axes[0].legend(loc='upper right', fontsize=8)
    axes[-1].set_xlabel('t [s]')
    fig.suptitle('Fig. 1  Heart POI motion (base_link)')
    name = 'fig1_heart.png'
    fig.savefig(out / name, dpi=110, bbox_inches='tight')
    plt.close(fig)
    return name


def _fig_spectrum(score: RunScore, out: Path) -> str:
    rec = score.record
    omega, amp = amplitude_spectrum(rec.heart_t, rec.heart_p)
    fig, ax = plt.subplots(figsize=(9, 4))
    keep = omega <= 60.0
    for i, name in enumerate('xyz'):
        ax.semilogy(omega[keep], amp[keep, i] * M_TO_MM + 1e-6, lw=0.8, label=name)
    finite = np.all(np.isfinite(rec.estimate_w), axis=1)
    if finite.any():
        w_r, w_c = np.median(rec.estimate_w[finite], axis=0)
        for k in range(1, 4):
            ax.axvline(
                k * w_r, color='tab:green', ls='--', lw=0.8, label='k w_r (estimated)' if k == 1 else None
            )
        for k in range(1, 5):
            ax.axvline(
                k * w_c, color='tab:red', ls='--', lw=0.8, label='k w_c (estimated)' if k == 1 else None
            )
        ax.set_title(
            f'Fig. 2  Spectrum of the heart data; median estimates w_r = {w_r:.3f}, w_c = {w_c:.3f} rad/s',
            fontsize=10,
        )
    else:
        ax.set_title('Fig. 2  Spectrum of the heart data (no usable estimate recorded)', fontsize=10)
    ax.set_xlabel('omega [rad/s]')
    ax.set_ylabel('amplitude [mm]')
    ax.grid(alpha=0.3, which='both')
    ax.legend(fontsize=8)
    name = 'fig2_spectrum.png'
    fig.savefig(out / name, dpi=110, bbox_inches='tight')
    plt.close(fig)
    return name


def _fig_error(score: RunScore, out: Path, number: int) -> str:
    tr = score.tracking
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(9, 6))
    events = score.safety.event_times if score.safety else []
    for i, (ax, name) in enumerate(zip(axes, 'xyz')):
        ax.plot(tr.times, tr.error[:, i] * M_TO_MM, lw=0.6)
        for k, (t, cause) in enumerate(events):  # the safety supervisor's safe-state entries
            ax.axvline(
                t,
                color='tab:red',
                ls='--',
                lw=0.9,
                label=f'safe state ({cause})' if i == 0 and k < 3 else None,
            )
        ax.set_ylabel(f'e_{name} [mm]')
        ax.grid(alpha=0.3)
    if events:
        axes[0].legend(loc='upper right', fontsize=8)
    axes[-1].set_xlabel('t [s]')
    safety = f'; {len(events)} safety event(s), dashed' if events else ''
    fig.suptitle(
        f'Fig. {number}  Tracking error, {score.label}: RMS {tr.rms_mm:.3f} mm '
        f'({tr.rms_after_mm:.3f} mm after the transient){safety}'
    )
    name = f'fig{number}_error_{score.label}.png'
    fig.savefig(out / name, dpi=110, bbox_inches='tight')
    plt.close(fig)
    return name


def _fig_torque(score: RunScore, out: Path, number: int = 4) -> str:
    rec = score.record
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(9, 6))
    limits = score.effort.continuous_limit if score.effort else [math.nan] * 3
    for i, ax in enumerate(axes):
        ax.plot(rec.command_t, rec.tau[:, i], lw=0.6)
        for sign in (-1, 1):
            ax.axhline(sign * limits[i], color='k', ls=':', lw=0.8)
        ax.set_ylabel(f'tau_{i + 1} [N m]')
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel('t [s]')
    fig.suptitle(f'Fig. {number}  Joint torques, {score.label} (dotted: continuous limits)')
    name = f'fig{number}_torque_{score.label}.png'
    fig.savefig(out / name, dpi=110, bbox_inches='tight')
    plt.close(fig)
    return name


def _fig_error_effort(scores: list[RunScore], out: Path) -> str:
    fig, ax = plt.subplots(figsize=(6, 4.5))
    for s in scores:
        if s.effort is None:
            continue
        ax.scatter(s.effort.dynamic_rms, s.tracking.rms_after_mm, s=60)
        ax.annotate(
            s.label,
            (s.effort.dynamic_rms, s.tracking.rms_after_mm),
            textcoords='offset points',
            xytext=(6, 6),
        )
    ax.set_xlabel('dynamic torque RMS |tau - N(theta)| [N m]')
    ax.set_ylabel('tracking error RMS after transient [mm]')
    ax.set_xlim(left=0.0)
    ax.set_ylim(bottom=0.0)
    ax.grid(alpha=0.3)
    ax.set_title('Fig. 6  Error versus effort (lower left is better)')
    name = 'fig6_error_vs_effort.png'
    fig.savefig(out / name, dpi=110, bbox_inches='tight')
    plt.close(fig)
    return name


def write_report(
    paths: list[Path], out: Path | None = None, transient_s: float = 2.0, scores: list[RunScore] | None = None
) -> Path:
    """Write ``<out>/report.md`` and its figures; returns the markdown path.

    A bag found in a directory of runs that cannot be scored (a run that failed before it
    stepped: its bag holds no joint state) is skipped, said on stderr and listed in the report;
    a bag named itself, or a directory where none can be scored, is ``RunBagError``."""
    runs = find_runs(paths)
    skipped: list[str] = []
    if scores is None:
        scores = []
        for label, bag, rtf, found in runs:
            try:
                scores.append(score_run(bag, transient_s, rtf, label))
            except RunBagError as exc:
                if not found:
                    raise
                skipped.append(str(exc))
                print(f'report: skipped {exc}', file=sys.stderr)
        if not scores:
            raise RunBagError('no run bag could be scored: ' + '; '.join(skipped))
    if out is None:
        out = paths[0] if paths[0].is_dir() and not (paths[0] / 'metadata.yaml').exists() else Path('report')
    out.mkdir(parents=True, exist_ok=True)
    first = scores[0]
    lines = [
        '# Beating-heart tracking report',
        '',
        f'Heart bag replayed: {first.record.heart_t.size} samples, {first.record.heart_t[-1]:.2f} s. '
        f'Runs: {", ".join(f"`{s.label}` ({s.bag})" for s in scores)}.',
        '',
        f'Tracking error {scored_against_sentence(scores)}; "after" = t >= {transient_s:g} s. Torque '
        'effort: RMS of the dynamic torque tau - N(theta) and peak |tau| per joint (continuous limits '
        '0.38 / 0.32 / 0.32 N m). Estimator error: '
        + (
            'estimate at each boundary minus the true instantaneous frequency [rad/s]'
            if first.record.freq_truth_t.size
            else 'not scored (the heart data carry no /heart/frequencies_truth)'
        )
        + '. RTF: simulated / wall seconds of the lockstep graph.',
        '',
        format_table(scores, markdown=True),
        '',
        *(['Skipped (not scorable):', '', *(f'- {why}' for why in skipped), ''] if skipped else []),
        '![Fig. 1](' + _fig_heart(first, out) + ')',
        '',
        '![Fig. 2](' + _fig_spectrum(first, out) + ')',
        '',
    ]
    extra = 7
    for s in scores:
        number = FIGURE_NUMBERS.get(s.label)
        if number is None:
            number, extra = extra, extra + 1
        lines += [f'![Fig. {number}](' + _fig_error(s, out, number) + ')', '']
        if s.label == 'output_regulator' and s.record.command_t.size:
            lines += ['![Fig. 4](' + _fig_torque(s, out) + ')', '']
    lines += ['![Fig. 6](' + _fig_error_effort(scores, out) + ')', '']
    path = out / 'report.md'
    path.write_text('\n'.join(lines))
    return path
