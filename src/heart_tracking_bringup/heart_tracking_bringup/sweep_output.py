"""A sweep's output: the table grouped by scenario (text and markdown), results.csv (one record
per case, ``RECORD_FIELDS``) and the figures (error by scenario, error against each swept
parameter)."""

from __future__ import annotations

from collections.abc import Mapping
import csv
import json
import math
from pathlib import Path
from typing import Any

from .scoring import format_number, render_table
from .suite import CSV_FIELDS, DIVERGED_RMS_MM, HEAD

RECORD_FIELDS = [*CSV_FIELDS, 'frequency_truth', 'swept', 'swept_values', 'status', 'cache', 'key']
TABLE_HEAD = [*HEAD, 'swept', 'status']


def _float(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def truthy(value: Any) -> bool:
    return value is True or str(value) == 'True'


def record_cells(r: Mapping[str, Any]) -> list[str]:
    """A record as the suite table's row (``suite.HEAD``) plus swept and status."""
    truth = truthy(r.get('frequency_truth'))
    absent = int(_float(r.get('estimates_absent_w_r')) or 0) if truth else 0
    w_r = format_number(_float(r['w_r_rms_rad_s']), 3) if truth else 'no truth'
    if truth and absent:
        w_r = f'{w_r} ({absent} absent)'
    rate = _float(r['sample_rate_hz'])
    return [
        str(r['scenario']),
        format_number(rate, 0),
        str(r['controller']),
        str(r['run']),
        str(r['scored_against']),
        format_number(_float(r['rms_after_mm'])),
        format_number(_float(r['peak_after_mm'])),
        format_number(_float(r['dynamic_torque_rms_nm'])),
        w_r,
        format_number(_float(r['w_c_rms_rad_s']), 3) if truth else 'no truth',
        str(r['safety_events']),
        'YES' if truthy(r['diverged']) else 'no',
        str(r.get('swept') or '-'),
        str(r['status']),
    ]


def format_grouped(records: list[dict[str, Any]], markdown: bool = False) -> str:
    """One table per scenario (in first-seen order), rows by controller then grid point."""
    order: dict[str, list[dict[str, Any]]] = {}
    for r in records:
        order.setdefault(str(r['scenario']), []).append(r)
    blocks = []
    for scenario, rows in order.items():
        controllers = list(dict.fromkeys(r['controller'] for r in rows))
        rows = sorted(rows, key=lambda r: controllers.index(r['controller']))
        title = f'**{scenario}**' if markdown else f'-- {scenario}'
        blocks.append(
            title
            + '\n\n' * markdown
            + '\n' * (not markdown)
            + render_table(TABLE_HEAD, [record_cells(r) for r in rows], markdown)
        )
    return '\n\n'.join(blocks)


def _label(name: str) -> str:
    return ''.join(c if c.isalnum() or c in '._-' else '_' for c in name)


def write_figures(records: list[dict[str, Any]], out: Path) -> list[Path]:
    """error_by_scenario.png (median RMS after the transient per scenario and controller, bars
    from the best to the worst grid point) and error_vs_<parameter>.png per swept parameter."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np

    ok = [r for r in records if r['status'] == 'ok' and math.isfinite(_float(r['rms_after_mm']))]
    if not ok:
        return []
    written = []
    scenarios = list(dict.fromkeys(r['scenario'] for r in ok))
    controllers = list(dict.fromkeys(r['controller'] for r in ok))
    fig, ax = plt.subplots(figsize=(max(6.0, 1.2 * len(scenarios) * max(1, len(controllers)) / 2), 4.5))
    width = 0.8 / len(controllers)
    for j, controller in enumerate(controllers):
        med, lo, hi = [], [], []
        for scenario in scenarios:
            v = [
                _float(r['rms_after_mm'])
                for r in ok
                if r['scenario'] == scenario and r['controller'] == controller
            ]
            m = float(np.median(v)) if v else math.nan
            med.append(m)
            lo.append(m - min(v) if v else 0.0)
            hi.append(max(v) - m if v else 0.0)
        x = np.arange(len(scenarios)) + (j - (len(controllers) - 1) / 2) * width
        ax.bar(x, med, width, yerr=[lo, hi], capsize=3, label=controller)
    ax.set_xticks(np.arange(len(scenarios)), scenarios, rotation=30, ha='right')
    ax.set_yscale('log')
    ax.axhline(DIVERGED_RMS_MM, color='red', lw=0.8, ls='--', label=f'diverged ({DIVERGED_RMS_MM:g} mm)')
    ax.set_ylabel('RMS tracking error after the transient [mm]')
    ax.set_title('Error by scenario and controller (median; bars: best to worst grid point)')
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = out / 'error_by_scenario.png'
    fig.savefig(path, dpi=110)
    plt.close(fig)
    written.append(path)

    swept_names = list(dict.fromkeys(name for r in ok for name in _swept(r)))
    for name in swept_names:
        fig, ax = plt.subplots(figsize=(6.4, 4.5))
        series: dict[str, list[tuple[float, float]]] = {}
        for r in ok:
            value = _float(_swept(r).get(name))
            if math.isfinite(value):
                series.setdefault(f'{r["scenario"]} / {r["controller"]}', []).append(
                    (value, _float(r['rms_after_mm']))
                )
        for label, points in series.items():
            points.sort()
            ax.plot([p[0] for p in points], [p[1] for p in points], 'o-', label=label)
        ax.set_xlabel(name)
        ax.set_ylabel('RMS tracking error after the transient [mm]')
        ax.set_yscale('log')
        ax.set_title(f'Error against {name}')
        ax.legend(fontsize=7)
        fig.tight_layout()
        path = out / f'error_vs_{_label(name)}.png'
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def _swept(record: Mapping[str, Any]) -> dict[str, Any]:
    try:
        values = json.loads(str(record.get('swept_values') or '{}'))
    except ValueError:
        return {}
    return values if isinstance(values, dict) else {}


def write_sweep_outputs(records: list[dict[str, Any]], out: Path, header: str, figures: bool = True) -> None:
    out.mkdir(parents=True, exist_ok=True)
    (out / 'table.txt').write_text(header + '\n\n' + format_grouped(records) + '\n')
    (out / 'table.md').write_text(header + '\n\n' + format_grouped(records, markdown=True) + '\n')
    with (out / 'results.csv').open('w', newline='') as stream:
        writer = csv.DictWriter(stream, fieldnames=RECORD_FIELDS, extrasaction='ignore')
        writer.writeheader()
        for r in records:
            writer.writerow(r)
    if figures:
        write_figures(records, out)
