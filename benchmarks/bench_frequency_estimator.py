"""Benchmark of the once-per-cycle frequency estimator on the benchmark heart bag (issue 2).

Prints, per 1 s cycle, the errors of w_r and w_c against the bag's true instantaneous
frequencies at the boundary t_b, for the default (varpro) and the paper mode, then the RMS over
cycles after the first window and the wall time per cycle (median, p90) of ``estimate()``.

    . scripts/env.sh && OMP_NUM_THREADS=1 python benchmarks/bench_frequency_estimator.py [--bag PATH]

Targets (default mode): w_c RMS <= 0.02 rad/s, w_r RMS <= 0.05 rad/s, median fit time <= 10 ms
for a 3 s window with OMP_NUM_THREADS=1.
"""

from __future__ import annotations

import argparse
import math
import os
from pathlib import Path
import sys
import time

import numpy as np

from heart_motion_pkg.core.frequency_estimator import FrequencyEstimator
from heart_motion_pkg.core.frequency_estimator_params import preset_params
from heart_motion_pkg.heart_bag import read_heart_bag

DEFAULT_BAG = Path(__file__).resolve().parents[1] / 'bags' / 'benchmark_heart'
S = 1_000_000_000


def run_mode(stamps, positions, params, repeats=1):
    """[(estimate, seconds)] per boundary; the time is the minimum over ``repeats`` runs."""
    results = None
    for _ in range(repeats):
        est = FrequencyEstimator(params)
        est.add_samples(stamps, positions)
        out = []
        for n in range(1, int(stamps[-1] // S) + 1):
            t0 = time.perf_counter()
            e = est.estimate(n * S)
            out.append((e, time.perf_counter() - t0))
        results = (
            out if results is None else [(a[0], min(a[1], b[1])) for a, b in zip(results, out, strict=True)]
        )
    return results


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--bag', default=str(DEFAULT_BAG))
    parser.add_argument('--repeats', type=int, default=3, help='timing: minimum of this many runs per cycle')
    args = parser.parse_args(argv)
    if os.environ.get('OMP_NUM_THREADS') != '1':
        print('note: OMP_NUM_THREADS is not 1; timings are not comparable to the target', file=sys.stderr)
    rec = read_heart_bag(args.bag)
    if rec.truth_frequencies is None:
        print(f'{args.bag}: no /heart/frequencies_truth; cannot score', file=sys.stderr)
        return 1
    stamps = rec.stamps_ns - rec.stamps_ns[0]
    truth = rec.truth_frequencies
    modes = {mode: preset_params(mode) for mode in ('varpro', 'paper')}
    results = {
        name: run_mode(stamps, rec.positions, p, args.repeats if name == 'varpro' else 1)
        for name, p in modes.items()
    }
    print(f'bag {args.bag}: {len(rec)} samples, {rec.duration_s:.3f} s, {rec.sample_rate_hz:.3f} Hz')
    print(
        f'{"t_b":>5} {"w_r":>8} {"w_c":>8} | {"varpro":>8} {"dw_r":>8} {"dw_c":>8} {"ms":>6} | '
        f'{"paper":>8} {"dw_r":>8} {"dw_c":>8} {"ms":>6}'
    )
    for (ev, tv), (ep, tp) in zip(results['varpro'], results['paper'], strict=True):
        j = int(np.searchsorted(stamps, ev.stamp_ns))
        w_r, w_c = truth[j]
        print(
            f'{ev.stamp:5.1f} {w_r:8.4f} {w_c:8.4f} | {ev.status:>8} {ev.w_r - w_r:+8.4f} {ev.w_c - w_c:+8.4f} '
            f'{tv * 1e3:6.2f} | {ep.status:>8} {ep.w_r - w_r:+8.4f} {ep.w_c - w_c:+8.4f} {tp * 1e3:6.1f}'
        )
    print()
    for name, params in modes.items():
        first = int(math.ceil(params.window_s))  # cycles after the first window
        rows = [(e, dt) for e, dt in results[name] if e.stamp_ns >= first * S]
        idx = [int(np.searchsorted(stamps, e.stamp_ns)) for e, _ in rows]
        err_r = np.array([e.w_r for e, _ in rows]) - truth[idx, 0]
        err_c = np.array([e.w_c for e, _ in rows]) - truth[idx, 1]
        times = np.array([dt for _, dt in rows]) * 1e3
        print(
            f'{name:>6}: window {params.window_s:.1f} s, orders N_r={params.n_r} N_c={params.n_c} '
            f'N_h={params.n_h}, cycles t_b >= {first} s: {len(rows)}'
        )
        print(
            f'        w_r RMS error {np.sqrt(np.mean(err_r**2)):.4f} rad/s (max {np.abs(err_r).max():.4f}), '
            f'w_c RMS error {np.sqrt(np.mean(err_c**2)):.4f} rad/s (max {np.abs(err_c).max():.4f})'
        )
        print(
            f'        fit time per cycle: median {np.median(times):.2f} ms, p90 {np.percentile(times, 90):.2f} ms, '
            f'max {times.max():.2f} ms'
        )
    return 0


if __name__ == '__main__':
    sys.exit(main())
