"""The output regulator alone on every suite bag and the benchmark, one line each (issue 9).

The cases of ``cardiac suite`` (config/experiments/suite.yaml) for one controller, through the
offline loop (``offline.run_offline``: equal to the lockstep graph, robot_sim's safety supervisor
included), scored as ``cardiac suite`` scores them: RMS / peak after the 2 s transient [mm]
(against the truth, or the measured POI for the recorded phantom), the supervisor's events, and
the controller's engagement counters, the peak |tau| per joint after the transient.

Usage (workspace root, env sourced):
    OMP_NUM_THREADS=1 python benchmarks/regulator_suite_quick.py [--controller output_regulator]
        [--bags human_rest,apnoea] [--set output_regulator.default.observer_decay_rate=3 ...]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from heart_tracking_bringup.core.metrics import MetricsParams
from heart_tracking_bringup.offline import run_offline
from heart_tracking_bringup.scoring import score_arrays
from heart_tracking_bringup.suite import load_suite

BAGS = (
    'human_rest',
    'pig_ventilated',
    'tachycardia',
    'apnoea',
    'video_rate_25hz',
    'phantom_heart_p0_25hz',
    'benchmark_heart',
)
COUNTERS = (
    'hint_confirmations',
    'engagements',
    'steps_not_engaged',
    'observer_resets',
    'observer_design_fallbacks',
    'safe_commands',
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--controller', default='output_regulator')
    ap.add_argument('--bags', default=','.join(BAGS))
    ap.add_argument('--set', action='append', default=[], metavar='NODE.PARAM=VALUE')
    ap.add_argument('--duration', type=float, default=None)
    args = ap.parse_args()
    suite = load_suite('suite').select(args.bags.split(','), [args.controller])
    for case in suite.cases:
        if case.bag.name == 'short_heart':
            continue
        exp = suite.experiment(case, args.duration, args.set)
        start = time.perf_counter()
        run = run_offline(exp)
        wall = time.perf_counter() - start
        res, stream = run.result, run.stream
        t_heart = stream.stamps_ns * 1e-9
        empty = (np.zeros(0), np.zeros((0, 3)))
        scores = score_arrays(
            (res.stamps_ns * 1e-9, res.theta, res.dtheta),
            (res.theta, res.tau),
            (t_heart, stream.positions),
            empty if stream.truth_positions is None else (t_heart, stream.truth_positions),
            (np.zeros(0), np.zeros((0, 2))),
            (np.zeros(0), np.zeros((0, 2))),
            MetricsParams(transient_s=exp.transient_s, robot=run.phantom),
        )
        tr = scores.tracking
        c = res.counters
        extra = ' '.join(f'{k}={c.get(k, 0)}' for k in COUNTERS if k in c)
        after = res.stamps_ns * 1e-9 >= exp.transient_s
        peak_tau = np.max(np.abs(res.tau[after]), axis=0)
        print(
            f'{case.scenario:24s} rms {tr.rms_after_mm:7.3f} peak {tr.peak_after_mm:7.3f} mm '
            f'safety {int(c.get("safety_events", 0))} effort {scores.effort.dynamic_rms:.3f} '
            f'peak tau {"/".join(f"{v:.2f}" for v in peak_tau)} N m '
            f'{extra} ({wall:.0f} s)',
            flush=True,
        )


if __name__ == '__main__':
    main()
