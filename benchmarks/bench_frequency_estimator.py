"""Benchmark of the once-per-cycle frequency estimator (issues 2 and 9).

Default (``--suite``): every bundled bag with truth (the realistic suite and the paper-like
benchmark) and the recorded phantom, from auto-initialisation (no configured frequencies), one
row per bag:

- w_c and w_r RMS error after the first window, against two references: the truth averaged over
  each frequency's fit window with the fit's weights (``window``: the mean phase speed over the
  data the fit saw, what a windowed fit can know; the target is judged on it) and the instantaneous truth at t_b (``t_b``: 2 pi / length of the current
  beat, which is not causal: a 4 % beat-to-beat variation or an ectopic beat moves it by
  0.3-3 rad/s within one beat), and ``regular``: the window reference over the cycles whose
  w_c window holds no beat 15 % off the window's median rate (no ectopic beat). w_c is scored from its first fitted cycle, w_r from its first
  claim; cycles without a usable value after that are counted (``gaps``), not scored;
- ``LS floor``: what an ideal fit of a constant frequency would score against the window
  reference on the same cycles and windows: the slope of the least-squares line through the exact
  (unwarped) cardiac phase, the integral of the truth, over each w_c window. The window reference
  is the phase advance over the window divided by its length; a fit of a constant frequency
  weights the phase like a regression line instead, and the two part when the window holds a beat
  whose length is off the others: an ectopic beat and its compensatory pause (0.15-0.6 rad/s), or
  heart-rate variability (0.02-0.08 rad/s). Where the floor exceeds the target, the target is out
  of reach of any once-per-cycle windowed fit on that scenario, whatever the estimator;
- when w_r is first claimed, and for apnoea when ``absent`` is first reported after breathing
  stops (and whether any w_r is claimed later, while the truth is 0);
- fit time per cycle (wall clock, median and p90, and process CPU time, median), OMP_NUM_THREADS=1;
- the phantom (no truth): w_c against a reference computed offline from the whole recording
  (harmonic-sum maximum of its spectrum refined by a cardiac-only fit of all 30 s, and the
  autocorrelation peak, both printed), and how many cycles report w_r absent.

    . scripts/env.sh && OMP_NUM_THREADS=1 python benchmarks/bench_frequency_estimator.py [--suite]
    . scripts/env.sh && OMP_NUM_THREADS=1 python benchmarks/bench_frequency_estimator.py --bag bags/benchmark_heart

``--bag PATH`` prints per cycle the default and the paper mode on one bag with truth (issue 2's
table). Targets (issue 9): w_c within 0.05 rad/s and w_r within 0.1 rad/s RMS (window reference)
on every synthetic scenario, ``absent`` within 10 s of breathing stopping, median fit <= 10 ms.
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
from heart_motion_pkg.core.frequency_estimator_params import FrequencyEstimatorParams, preset_params
from heart_motion_pkg.core.frequency_fits import FitModel, varpro_fit
from heart_motion_pkg.core.spectral_start import fundamental
from heart_motion_pkg.heart_bag import read_heart_bag

BAGS = Path(__file__).resolve().parents[1] / 'bags'
DEFAULT_BAG = BAGS / 'benchmark_heart'
SUITE = ('benchmark_heart', 'human_rest', 'pig_ventilated', 'tachycardia', 'apnoea', 'video_rate_25hz')
PHANTOM = 'phantom_heart_p0_25hz'
S = 1_000_000_000


def run_mode(stamps, positions, params, repeats=1):
    """[(estimate, wall s, cpu s)] per boundary; times are the minimum over ``repeats`` runs."""
    results = None
    for _ in range(repeats):
        est = FrequencyEstimator(params)
        est.add_samples(stamps, positions)
        out = []
        for n in range(1, int(stamps[-1] // S) + 1):
            t0, c0 = time.perf_counter(), time.process_time()
            e = est.estimate(n * S)
            out.append((e, time.perf_counter() - t0, time.process_time() - c0))
        if results is None:
            results = out
        else:
            results = [(a[0], min(a[1], b[1]), min(a[2], b[2])) for a, b in zip(results, out, strict=True)]
    return results


def _mean(stamps, truth_column, end_ns: int, length_s: float, power: float) -> float:
    if not math.isfinite(length_s):
        return math.nan
    length_ns = int(round(length_s * S))
    m = (stamps >= end_ns - length_ns - 1) & (stamps <= end_ns)
    if not np.any(m):
        return math.nan
    t = stamps[m]
    w = ((t - t[0]) / max(t[-1] - t[0], 1)) ** power
    return float(w @ truth_column[m] / w.sum())


def window_reference(stamps, truth, e, params: FrequencyEstimatorParams) -> tuple[float, float]:
    """Truth (w_r, w_c) averaged over each frequency's fit window, with the fit's weights: w_c over
    ``window_s`` (uniform), w_r over ``w_r_window_s`` (u^recent_weight_power when the estimate
    says the fit was weighted, else uniform)."""
    power = params.recent_weight_power if 'weight_centroid_s' in e.extra else 0.0
    w_r = _mean(stamps, truth[:, 0], e.stamp_ns, e.extra.get('w_r_window_s', math.nan), power)
    return w_r, _mean(stamps, truth[:, 1], e.stamp_ns, e.extra['window_s'], 0.0)


def irregular_beat(stamps, w_c_truth, e, tolerance: float = 0.15) -> bool:
    """True if the w_c window holds a beat more than ``tolerance`` off the window's median rate
    (an ectopic beat or its compensatory pause)."""
    m = (stamps >= e.stamp_ns - int(round(e.extra['window_s'] * S)) - 1) & (stamps <= e.stamp_ns)
    rates = w_c_truth[m]
    return bool(rates.size and np.max(np.abs(rates / np.median(rates) - 1.0)) > tolerance)


def ls_slope(stamps, phase, e) -> float:
    """Slope [rad/s] of the least-squares line through ``phase`` over the w_c window of ``e``."""
    m = (stamps >= e.stamp_ns - int(round(e.extra['window_s'] * S)) - 1) & (stamps <= e.stamp_ns)
    return float(np.polyfit(stamps[m] * 1e-9, phase[m], 1)[0])


def rms(values) -> float:
    return float(np.sqrt(np.mean(np.square(values)))) if len(values) else math.nan


def score_bag(name: str, repeats: int) -> dict:
    rec = read_heart_bag(BAGS / name)
    stamps = rec.stamps_ns - rec.stamps_ns[0]
    params = preset_params('varpro')
    rows = run_mode(stamps, rec.positions, params, repeats)
    truth = rec.truth_frequencies
    out = {'name': name, 'rate': rec.sample_rate_hz, 'duration': rec.duration_s}
    out['wall'] = np.array([r[1] for r in rows]) * 1e3
    out['cpu'] = np.array([r[2] for r in rows]) * 1e3
    est = [r[0] for r in rows]
    out['initial'] = sum(e.w_r_status == 'initial' or e.w_c_status == 'initial' for e in est)
    if truth is None:
        out['estimates'] = est
        return out
    first_c = next((i for i, e in enumerate(est) if e.w_c_status == 'fitted'), None)
    first_r = next((i for i, e in enumerate(est) if e.w_r_status == 'fitted'), None)
    err = {'c_win': [], 'c_tb': [], 'c_reg': [], 'c_floor': [], 'r_win': [], 'r_tb': []}
    phase = np.concatenate([[0.0], np.cumsum(0.5 * (truth[1:, 1] + truth[:-1, 1]) * np.diff(stamps) * 1e-9)])
    gaps = {'c': 0, 'r': 0}
    for i, e in enumerate(est):
        j = min(int(np.searchsorted(stamps, e.stamp_ns)), len(stamps) - 1)
        ref_r, ref_c = window_reference(stamps, truth, e, params)
        if first_c is not None and i >= first_c:
            if math.isfinite(e.w_c):
                err['c_win'].append(e.w_c - ref_c)
                err['c_tb'].append(e.w_c - truth[j, 1])
                err['c_floor'].append(ls_slope(stamps, phase, e) - ref_c)
                if not irregular_beat(stamps, truth[:, 1], e):
                    err['c_reg'].append(e.w_c - ref_c)
            else:
                gaps['c'] += 1
        if first_r is not None and i >= first_r and truth[j, 0] > 0.0:
            if e.breathing:
                err['r_win'].append(e.w_r - ref_r)
                err['r_tb'].append(e.w_r - truth[j, 0])
            else:
                gaps['r'] += 1
    out.update({k: rms(v) for k, v in err.items()})
    out['gaps'] = gaps
    out['first_c'] = est[first_c].stamp if first_c is not None else math.nan
    out['first_r'] = est[first_r].stamp if first_r is not None else math.nan
    stopped = np.flatnonzero(truth[:, 0] == 0.0)
    if stopped.size:
        t_stop = stamps[stopped[0]] * 1e-9
        absent = [e.stamp for e in est if e.w_r_status == 'absent' and e.stamp >= t_stop]
        out['stop'] = t_stop
        out['absent_after'] = absent[0] - t_stop if absent else math.nan
        late = [e.stamp for e in est if e.breathing and e.stamp >= (absent[0] if absent else t_stop)]
        out['claimed_after_absent'] = len(late)
    return out


def phantom_reference(rec) -> tuple[float, float]:
    """(harmonic-sum + whole-recording cardiac-only fit, autocorrelation) w_c [rad/s] of a
    recording, computed offline from all of it."""
    t = (rec.stamps_ns - rec.stamps_ns[0]) * 1e-9
    tc = t - t.mean()
    Y = rec.positions
    w_max = 0.8 * math.pi * rec.sample_rate_hz
    w0 = fundamental(tc, Y, (5.0, 20.0), 6, w_max)
    model = FitModel(0, 6, 0)
    fit = varpro_fit(tc, Y, (1.0, w0), model, (False, True), 50)
    Z = Y - Y.mean(axis=0)
    acf = sum(np.correlate(Z[:, k], Z[:, k], mode='full')[len(t) - 1 :] for k in range(3))
    lag0 = int(round(2 * math.pi / fit.w_c * rec.sample_rate_hz))
    k = lag0 - 3 + int(np.argmax(acf[lag0 - 3 : lag0 + 4]))
    a, b, c = acf[k - 1 : k + 2]
    lag = k + 0.5 * (a - c) / (a - 2 * b + c)
    return fit.w_c, 2 * math.pi * rec.sample_rate_hz / lag


def suite(repeats: int) -> int:
    print('varpro (default) from auto-initialisation; RMS after the first window [rad/s]:')
    print('  win = truth averaged over the fit window with its weights; regular = the same over cycles whose')
    print(
        '  w_c window holds no beat 15 % off its median (no ectopic beat); t_b = instantaneous truth at t_b;'
    )
    print('  LS floor = an ideal constant-frequency fit of the exact phase, same windows, against win')
    header = (
        f'{"bag":<22} {"Hz":>5} | {"w_c win":>7} {"regular":>7} {"w_c t_b":>7} {"LS floor":>8} {"from":>5} | '
        f'{"w_r win":>7} {"w_r t_b":>7} '
        f'{"claim":>5} {"gaps":>5} | {"ms med":>6} {"p90":>6} {"cpu":>5} | notes'
    )
    print(header)
    print('-' * len(header))
    for name in SUITE:
        r = score_bag(name, repeats)
        notes = []
        if 'stop' in r:
            notes.append(
                f'breathing stops {r["stop"]:.2f} s, absent {r["absent_after"]:.1f} s later, '
                f'w_r claimed after that: {r["claimed_after_absent"]}'
            )
        if r['initial']:
            notes.append(f'{r["initial"]} initial')
        print(
            f'{name:<22} {r["rate"]:5.0f} | {r["c_win"]:7.4f} {r["c_reg"]:7.4f} {r["c_tb"]:7.4f} {r["c_floor"]:8.4f} '
            f'{r["first_c"]:5.0f} | '
            f'{r["r_win"]:7.4f} {r["r_tb"]:7.4f} {r["first_r"]:5.0f} {r["gaps"]["c"]:>2}/{r["gaps"]["r"]:<2} | '
            f'{np.median(r["wall"]):6.2f} {np.percentile(r["wall"], 90):6.2f} {np.median(r["cpu"]):5.2f} | '
            + '; '.join(notes)
        )
    rec = read_heart_bag(BAGS / PHANTOM)
    w_ref, w_acf = phantom_reference(rec)
    r = score_bag(PHANTOM, repeats)
    est = r['estimates']
    first = next((i for i, e in enumerate(est) if e.w_c_status == 'fitted'), len(est))
    err = [e.w_c - w_ref for e in est[first:] if math.isfinite(e.w_c)]
    absent = [e for e in est if e.w_r_status == 'absent']
    claimed = sum(e.breathing for e in est)
    print(
        f'{PHANTOM:<22} {r["rate"]:5.0f} | {rms(err):7.4f} {"-":>7} {"-":>7} {"-":>8} {est[first].stamp:5.0f} | '
        f'{"absent":>7} {"-":>7} {"-":>5} {len(est) - first - len(err):>2}/-  | '
        f'{np.median(r["wall"]):6.2f} {np.percentile(r["wall"], 90):6.2f} {np.median(r["cpu"]):5.2f} | '
        f'w_c against the offline reference {w_ref:.4f} rad/s (harmonic sum + cardiac-only fit of all '
        f'{rec.duration_s:.0f} s; autocorrelation {w_acf:.4f}); w_r absent on {len(absent)} of {len(est)} '
        f'cycles (from {absent[0].stamp if absent else math.nan:.0f} s), claimed on {claimed}'
    )
    print(f'\nmax |w_c - reference| on the phantom: {np.max(np.abs(err)):.4f} rad/s')
    return 0


def single_bag(path: str, repeats: int) -> int:
    rec = read_heart_bag(path)
    if rec.truth_frequencies is None:
        print(f'{path}: no /heart/frequencies_truth; cannot score', file=sys.stderr)
        return 1
    stamps = rec.stamps_ns - rec.stamps_ns[0]
    truth = rec.truth_frequencies
    modes = {mode: preset_params(mode) for mode in ('varpro', 'paper')}
    results = {
        name: run_mode(stamps, rec.positions, p, repeats if name == 'varpro' else 1)
        for name, p in modes.items()
    }
    print(f'bag {path}: {len(rec)} samples, {rec.duration_s:.3f} s, {rec.sample_rate_hz:.3f} Hz')
    print(
        f'{"t_b":>5} {"w_r":>8} {"w_c":>8} | {"varpro":>11} {"dw_r":>8} {"dw_c":>8} {"ms":>6} | '
        f'{"paper":>8} {"dw_r":>8} {"dw_c":>8} {"ms":>6}'
    )
    for (ev, tv, _), (ep, tp, _) in zip(results['varpro'], results['paper'], strict=True):
        j = min(int(np.searchsorted(stamps, ev.stamp_ns)), len(stamps) - 1)
        w_r, w_c = truth[j]
        print(
            f'{ev.stamp:5.1f} {w_r:8.4f} {w_c:8.4f} | {ev.status:>11} {ev.w_r - w_r:+8.4f} {ev.w_c - w_c:+8.4f} '
            f'{tv * 1e3:6.2f} | {ep.status:>8} {ep.w_r - w_r:+8.4f} {ep.w_c - w_c:+8.4f} {tp * 1e3:6.1f}'
        )
    print()
    for name, params in modes.items():
        first = int(math.ceil(params.window_s))
        rows = [(e, dt) for e, dt, _ in results[name] if e.stamp_ns >= first * S and e.usable]
        idx = [min(int(np.searchsorted(stamps, e.stamp_ns)), len(stamps) - 1) for e, _ in rows]
        err_r = np.array([e.w_r for e, _ in rows]) - truth[idx, 0]
        err_c = np.array([e.w_c for e, _ in rows]) - truth[idx, 1]
        times = np.array([dt for _, dt in rows]) * 1e3
        print(
            f'{name:>6}: orders N_r={params.n_r} N_c={params.n_c} N_h={params.n_h}, usable cycles '
            f't_b >= {first} s: {len(rows)}'
        )
        print(
            f'        w_r RMS error {rms(err_r):.4f} rad/s (max {np.abs(err_r).max():.4f}), '
            f'w_c RMS error {rms(err_c):.4f} rad/s (max {np.abs(err_c).max():.4f})'
        )
        print(
            f'        fit time per cycle: median {np.median(times):.2f} ms, p90 {np.percentile(times, 90):.2f} ms, '
            f'max {times.max():.2f} ms'
        )
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--suite', action='store_true', help='every bundled bag (the default)')
    parser.add_argument('--bag', help='one bag with truth: per-cycle table, varpro and paper mode')
    parser.add_argument('--repeats', type=int, default=3, help='timing: minimum of this many runs per cycle')
    args = parser.parse_args(argv)
    if os.environ.get('OMP_NUM_THREADS') != '1':
        print('note: OMP_NUM_THREADS is not 1; timings are not comparable to the target', file=sys.stderr)
    if args.bag:
        return single_bag(args.bag, args.repeats)
    return suite(args.repeats)


if __name__ == '__main__':
    sys.exit(main())
