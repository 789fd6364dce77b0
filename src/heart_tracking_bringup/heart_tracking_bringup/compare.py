"""``cardiac compare``: every controller on the same heart bag, one table, one report.

Layout: ``<out>/<controller>/`` per run (bag, logs, stats, run.json, see ``runner``), then
``<out>/summary.json``, ``<out>/table.txt`` and the report (``<out>/report.md`` + figures).

Exit: the first failed run's code (2, 3, 4) and nothing more; otherwise, after the table and
the report, 6 (``EXIT_SAFETY``) if robot_sim's safety supervisor had to act in any run (each
is named with its causes) or a run diverged (its tip left the safety envelope, ``safety_outcome``),
else 5 with ``--check`` if a controller missed its bar, else 0.
"""

from __future__ import annotations

from dataclasses import replace
import json
import math
from pathlib import Path
import sys

from .experiment import Experiment
from .runner import EXIT_SAFETY, GraphRunner, print_progress
from .scoring import format_table, score_run, scored_against_sentence

#: Accuracy bars (RMS tracking error after the transient, mm) from the controllers' issues and
#: their engineers' measurements (src/mpc_pkg/README.md, src/tracking_controller_pkg/README.md);
#: --check exits 5 when one is missed.
ACCURACY_BARS_MM = {'output_regulator': 0.15, 'mpc_controller': 0.20, 'computed_torque_pd': 0.45}
EXIT_MISSED_BAR = 5


def run_compare(exp: Experiment, out: Path, report: bool = True, check: bool = False) -> int:
    scores = []
    diverged = []  # (controller, the runner's word on it)
    print(f'cardiac compare: {", ".join(exp.controllers)} on {exp.bag} -> {out}', file=sys.stderr)
    for controller in exp.controllers:
        run_exp = replace(exp, controller=controller)
        result = GraphRunner(run_exp, out / controller, progress=print_progress).run()
        print(result.message, file=sys.stderr)
        if result.exit_code not in (0, EXIT_SAFETY):
            print(
                f'cardiac compare: {controller} failed; logs in {out / controller / "logs"}', file=sys.stderr
            )
            return result.exit_code
        if result.diverged:
            diverged.append((controller, result.divergence))
        scores.append(score_run(result.bag, exp.transient_s, result.real_time_factor, controller))
    table = format_table(scores)
    print(
        f'\nTracking error {scored_against_sentence(scores)} '
        f'(after = t >= {exp.transient_s:g} s), dynamic torque tau - N(theta), estimator error vs '
        'truth, real-time factor, safety supervisor events and largest tip-to-POI distance:'
    )
    print(table)
    (out / 'table.txt').write_text(table + '\n')
    (out / 'summary.json').write_text(json.dumps([s.as_dict() for s in scores], indent=1))
    if report:
        from .report import write_report

        path = write_report([out], out, transient_s=exp.transient_s, scores=scores)
        print(f'report: {path}')
    acted = [s for s in scores if s.safety is not None and s.safety.acted]
    for s in acted:
        print(f'cardiac compare: {s.label}: {s.safety.summary()}', file=sys.stderr)
    for controller, why in diverged:
        print(f'cardiac compare: {controller} DIVERGED: {why}', file=sys.stderr)
    if acted or diverged:
        return EXIT_SAFETY
    if check:
        missed = [
            (s.label, s.tracking.rms_after_mm, ACCURACY_BARS_MM[s.label])
            for s in scores
            if not (
                math.isfinite(s.tracking.rms_after_mm)
                and s.tracking.rms_after_mm <= ACCURACY_BARS_MM[s.label]
            )
        ]
        for label, value, bar in missed:
            print(
                f'cardiac compare: {label} missed its bar: {value:.3f} mm RMS after transient > {bar} mm',
                file=sys.stderr,
            )
        if missed:
            return EXIT_MISSED_BAR
    return 0
