"""Where a controller's tracking error comes from: how well it predicts the heart, or how far the
tip lags its own estimate.

    OMP_NUM_THREADS=1 python benchmarks/bench_reference_split.py                         # apnoea, video, pig
    OMP_NUM_THREADS=1 python benchmarks/bench_reference_split.py --bags benchmark_heart human_rest
    OMP_NUM_THREADS=1 python benchmarks/bench_reference_split.py --previous-cycle 0.5,1

Each bag runs through the offline loop (``offline.run_offline``, the suite preset: equal to the
lockstep graph). Printed per bag and controller, RMS after the transient and per window
(``--window``, 2 s) from ``--from`` (default 6 s), at the sample stamps, where the truth is known:

* ``tip``: |FK(theta) - truth| (theta interpolated at the stamp, as ``cardiac suite`` scores it;
  the truth is the noise-free POI, or the measured one for a recording);
* ``prediction``: |the controller's POI estimate (``LoopResult.reference``) at the last control step
  before the stamp - truth|: its prediction over one sensor interval, before it has the sample.
  The tip at a stamp cannot have reacted to that stamp's sample, so for any causal tracker the
  score is a prediction of this kind (at 25-30 Hz over 33-40 ms);
* ``reference``: the same estimate at the stamp (interpolated): the MPC's previous-cycle estimate is
  anchored at the latest sample, so there it is the new sample itself (sensor noise, ~0.17 mm);
  the regulator's Kalman correction is held over the following interval, so its estimate at the
  stamp is still its prediction;
* ``lag``: |FK(theta) - that estimate| at the stamp.

``--previous-cycle G,...`` (output regulator only) adds, open loop on the recorded run, G x the
regulator's miss at the samples one heart period back (y_s - estimate, linearly interpolated at
t - T, T = 2 pi / w_c of the latest estimate with a w_c, never newer than the latest sample) to
its estimate from ``--correct-from`` (default 8 s, once engaged) on, and prints that estimate's
``prediction`` error: whether a previous-cycle correction of the regulator's prediction would help
(issue 9: docs/architecture.md, "Where the 25-60 Hz error is").
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import math
from pathlib import Path

WORKSPACE = Path(__file__).resolve().parents[1]
TRANSIENT_S = 2.0


def windows(t, err, start: float, width: float) -> list[float]:
    """RMS of ``err`` [mm] per ``width`` [s] window from ``start`` to the end (NaN ignored)."""
    import numpy as np

    out = []
    for a in np.arange(start, t[-1] - 1e-9, width):
        k = (t > a) & (t <= a + width)
        out.append(float(np.sqrt(np.nanmean(err[k] ** 2))) if k.any() else math.nan)
    return out


def rms_after(t, err) -> float:
    import numpy as np

    return float(np.sqrt(np.nanmean(err[t >= TRANSIENT_S] ** 2)))


def previous_cycle_correction(run, reference, gain: float, correct_from_s: float):
    """The regulator's estimate plus ``gain`` x its miss one heart period back (see the module)."""
    import numpy as np

    res, stream = run.result, run.stream
    t = res.stamps_ns * 1e-9
    ts = stream.stamps_ns * 1e-9
    at_step = np.searchsorted(t, ts).clip(0, len(t) - 1)
    miss = stream.positions - reference[at_step]
    ok = np.all(np.isfinite(miss), axis=1)
    stamps = np.array([e.stamp_ns * 1e-9 for e in res.estimates])
    w_c = np.array([e.w_c if math.isfinite(e.w_c) and e.w_c > 0.0 else math.nan for e in res.estimates])
    good = np.isfinite(w_c)
    stamps, w_c = stamps[good], w_c[good]
    latest_estimate = np.searchsorted(stamps, t, side='right') - 1
    period = np.where(latest_estimate >= 0, 2.0 * np.pi / w_c[latest_estimate.clip(0)], math.nan)
    latest_sample = ts[(np.searchsorted(ts, t, side='right') - 1).clip(0)]
    query = np.minimum(t - period, latest_sample)
    corrected = reference.copy()
    use = (t >= correct_from_s) & np.isfinite(query)
    for j in range(3):
        corrected[use, j] += gain * np.interp(query[use], ts[ok], miss[ok, j])
    return corrected


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument('--bags', nargs='+', default=['apnoea', 'video_rate_25hz', 'pig_ventilated'])
    parser.add_argument('--controllers', default='output_regulator,mpc_controller')
    parser.add_argument('--from', dest='start', type=float, default=6.0, help='first window [s]')
    parser.add_argument('--window', type=float, default=2.0, help='window length [s]')
    parser.add_argument('--previous-cycle', default='', help='gains G,... of the open-loop correction')
    parser.add_argument('--correct-from', type=float, default=8.0, help='correction from this time [s]')
    parser.add_argument('--set', action='append', default=[], help='NODE.PARAM=VALUE, every controller')
    args = parser.parse_args()

    import numpy as np

    from heart_tracking_bringup.core.data_faults import interpolate_rows
    from heart_tracking_bringup.core.metrics import MetricsParams, tracking_score
    from heart_tracking_bringup.experiment import load_preset
    from heart_tracking_bringup.offline import run_offline

    gains = [float(g) for g in args.previous_cycle.split(',') if g]
    base = load_preset('suite')
    print(f'RMS after {TRANSIENT_S:g} s [mm] | RMS per {args.window:g} s window from {args.start:g} s [mm]')
    for bag in args.bags:
        for controller in args.controllers.split(','):
            exp = replace(base, bag=WORKSPACE / 'bags' / bag, controller=controller, duration=0.0)
            run = run_offline(exp.with_overrides(args.set))
            res, stream = run.result, run.stream
            truth = stream.truth_positions if stream.truth_positions is not None else stream.positions
            scored = stream.stamps_ns <= res.stamps_ns[-1]
            stamps_ns, truth = stream.stamps_ns[scored], truth[scored]
            ts = stamps_ns * 1e-9
            score = tracking_score(  # the suite's own score of the tip
                res.stamps_ns * 1e-9, res.theta, res.dtheta, ts, truth, MetricsParams(robot=run.phantom)
            )
            assert score.times.size == ts.size, 'every sample stamp inside the run is scored'
            tip = truth + score.error
            before = (np.searchsorted(res.stamps_ns, stamps_ns) - 1).clip(0)
            reference = interpolate_rows(res.stamps_ns, res.reference, stamps_ns)
            rows = {
                'tip': np.linalg.norm(score.error, axis=1) * 1e3,
                'prediction': np.linalg.norm(res.reference[before] - truth, axis=1) * 1e3,
                'reference': np.linalg.norm(reference - truth, axis=1) * 1e3,
                'lag': np.linalg.norm(tip - reference, axis=1) * 1e3,
            }
            if controller == 'output_regulator':
                for g in gains:
                    corrected = previous_cycle_correction(run, res.reference, g, args.correct_from)
                    rows[f'pred+{g:g} prev'] = np.linalg.norm(corrected[before] - truth, axis=1) * 1e3
            for name, err in rows.items():
                figures = ' '.join(f'{w:.2f}' for w in windows(ts, err, args.start, args.window))
                print(f'{bag:18s} {controller:18s} {name:12s} {rms_after(ts, err):.3f} | {figures}')


if __name__ == '__main__':
    main()
