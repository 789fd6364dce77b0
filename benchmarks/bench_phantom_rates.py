"""The recorded phantom (a real heart, no breathing) at several sensor rates, per point and controller.

    OMP_NUM_THREADS=1 python benchmarks/bench_phantom_rates.py                      # 100 and 250 Hz, points 0-3, 28 s
    OMP_NUM_THREADS=1 python benchmarks/bench_phantom_rates.py --rates 25 --points 1,3
    OMP_NUM_THREADS=1 python benchmarks/bench_phantom_rates.py --set output_regulator.default.n_cardiac_without_breathing=0

The recording (bags/sources/measuresPhantom.mat: four points, 750 samples at the assumed 25 Hz,
mm) is cubic-resampled (``scipy.interpolate.CubicSpline``) to each rate, written as a CSV and
imported as ``cardiac import`` does (``heart_bag_tool.import_to_bag``, centred on the mean), then
run through the offline loop (``offline.run_offline``: the suite preset, the real frequency
estimator from the data alone, robot_sim's safety supervisor; equal to the graph). Printed per case:
RMS after the 2 s transient and per 4 s window against the samples (no truth: the recorded
positions are the reference), dynamic torque RMS over the run (as ``cardiac suite`` reports it),
supervisor events. At 25 Hz the samples are the
recording's own.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import os
from pathlib import Path
import tempfile

WORKSPACE = Path(__file__).resolve().parents[1]
SOURCE = WORKSPACE / 'bags' / 'sources' / 'measuresPhantom.mat'
RECORDED_RATE = 25.0  # [Hz], assumed (bags/sources: the rate is not stated with the data)


def phantom_bag(rate_hz: float, point: int, out_dir: Path) -> Path:
    """Point ``point`` of the recording at ``rate_hz`` (cubic resample) as a heart bag in ``out_dir``."""
    import numpy as np
    from scipy.interpolate import CubicSpline
    import scipy.io

    from heart_motion_pkg.heart_bag_tool import import_to_bag

    measures = scipy.io.loadmat(SOURCE)['measures']
    xyz = measures[3 * point : 3 * point + 3].T  # mm
    t = np.arange(xyz.shape[0]) / RECORDED_RATE
    resampled = CubicSpline(t, xyz)(np.arange(0.0, t[-1] + 1e-9, 1.0 / rate_hz))
    csv = out_dir / f'p{point}_{rate_hz:g}hz.csv'
    np.savetxt(csv, resampled, delimiter=',', header='x,y,z', comments='')
    bag = out_dir / f'phantom_p{point}_{rate_hz:g}hz'
    import_to_bag(csv, bag, units='mm', rate_hz=rate_hz, centre='mean')
    return bag


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rates', default='100,250', help='sensor rates [Hz], comma-separated')
    parser.add_argument('--points', default='0,1,2,3', help='recorded points, comma-separated')
    parser.add_argument('--controllers', default='output_regulator,mpc_controller')
    parser.add_argument('--duration', type=float, default=28.0, help='simulated seconds per case')
    parser.add_argument('--set', action='append', default=[], metavar='NODE.PARAM=VALUE')
    args = parser.parse_args(argv)
    os.environ.setdefault('OMP_NUM_THREADS', '1')
    import numpy as np

    from heart_tracking_bringup.core.metrics import MetricsParams, effort_score, tracking_score
    from heart_tracking_bringup.experiment import load_preset
    from heart_tracking_bringup.offline import run_offline

    print(f'recorded phantom, {args.duration:g} s per case, suite preset (1 kHz, supervisor in the loop)')
    print('rate  point  controller        RMS>2s [mm]  tau_dyn [N m]  events  RMS per 4 s window [mm]')
    with tempfile.TemporaryDirectory() as tmp:
        for rate in (float(r) for r in args.rates.split(',')):
            for point in (int(p) for p in args.points.split(',')):
                bag = phantom_bag(rate, point, Path(tmp))
                for controller in args.controllers.split(','):
                    exp = replace(
                        load_preset('suite'), bag=bag, controller=controller, duration=args.duration
                    )
                    exp = exp.with_overrides(
                        [s for s in args.set if s.split('.', 1)[0] in (controller, 'frequency_estimator')]
                    )
                    run = run_offline(exp)
                    res, stream = run.result, run.stream
                    score = tracking_score(  # as cardiac suite scores a recording: at its samples
                        res.stamps_ns * 1e-9,
                        res.theta,
                        res.dtheta,
                        stream.stamps_ns * 1e-9,
                        stream.positions,
                        MetricsParams(transient_s=exp.transient_s, robot=run.phantom),
                    )
                    t_s, err = score.times, np.linalg.norm(score.error, axis=1) * 1e3
                    windows = [
                        np.sqrt(np.mean(err[(t_s >= lo) & (t_s < min(lo + 4.0, args.duration))] ** 2))
                        for lo in np.arange(0.0, args.duration - 1e-9, 4.0)
                    ]
                    effort = effort_score(res.theta, res.tau, run.phantom).dynamic_rms  # as cardiac suite
                    print(
                        f'{rate:4g}  p{point}     {controller:16s}  {score.rms_after_mm:11.3f}  '
                        f'{effort:13.4f}  {int(res.counters.get("safety_events", 0)):6d}  '
                        + ' '.join(f'{w:.3f}' for w in windows),
                        flush=True,
                    )
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
