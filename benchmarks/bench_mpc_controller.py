#!/usr/bin/env python3
"""Benchmark of the MPC baseline on the benchmark heart: accuracy, torque effort, solve time.

Closed loop without ROS (``tracking_controller_pkg.core.lockstep_loop.run_lockstep``, which equals the
lockstep graph to the bit): heart bag -> frequency estimator core -> MPC core -> PHANToM plant.

Printed per mode: 3-D RMS and peak tracking error after the 2 s transient (scored by
``heart_tracking_bringup.core.metrics`` at the truth sample times), the torque effort (RMS of the
dynamic torque tau - N(theta), peak |tau| per joint), the controller counters, and the solve time
of ``step()`` per control step (median / 95th percentile / max, wall clock of this process).

    . scripts/env.sh
    python benchmarks/bench_mpc_controller.py                 # paper and tuned at 257 Hz
    python benchmarks/bench_mpc_controller.py --rate 1000     # at the graph's default rate
    python benchmarks/bench_mpc_controller.py --sweep         # the tuning sweep behind 'tuned'
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from pathlib import Path
import sys
import time

os.environ.setdefault('OMP_NUM_THREADS', '1')

import numpy as np

from heart_motion_pkg.core.frequency_estimator import FrequencyEstimator
from heart_motion_pkg.heart_bag import read_heart_bag
from heart_tracking_bringup.core.metrics import MetricsParams, effort_score, tracking_score
from mpc_pkg.core.mpc_params import MpcParams, preset_params
from mpc_pkg.core.receding_horizon_mpc import RecedingHorizonMpc
from robot_sim_pkg.core.phantom_model import PhantomParams
from robot_sim_pkg.core.phantom_plant import PhantomPlant, PlantParams
from tracking_controller_pkg.core.lockstep_loop import LoopConfig, run_lockstep

REPO = Path(__file__).resolve().parents[1]
DEFAULT_BAG = REPO / 'bags' / 'benchmark_heart'
#: Also scored from here [s]: the first usable estimate is applied at 3.01 s (the estimator needs a
#: 3 s window), so [2 s, 4 s) still holds the no-period fallback and its settling.
STEADY_S = 4.0


class TimedController:
    """Wraps a controller core and records the wall time of each ``step`` [s]."""

    def __init__(self, core: RecedingHorizonMpc) -> None:
        self.core = core
        self.times: list[float] = []

    @property
    def counters(self):
        return self.core.counters

    def step(self, inputs):
        start = time.perf_counter()
        out = self.core.step(inputs)
        self.times.append(time.perf_counter() - start)
        return out


def run(recording, params: MpcParams, robot: PhantomParams, duration_s: float | None, substeps: int) -> dict:
    controller = TimedController(RecedingHorizonMpc(robot, params))
    plant = PhantomPlant(robot, PlantParams(control_rate=params.control_rate, substeps=substeps))
    result = run_lockstep(
        recording.stamps_ns,
        recording.positions,
        controller,
        plant,
        FrequencyEstimator(),
        LoopConfig(control_rate=params.control_rate, duration_s=duration_s),
        robot,
    )
    t_joint = result.stamps_ns * 1e-9
    truth = recording.truth_positions if recording.truth_positions is not None else recording.positions
    metrics = MetricsParams(transient_s=2.0, robot=robot)
    score = tracking_score(t_joint, result.theta, result.dtheta, recording.stamps_ns * 1e-9, truth, metrics)
    after = t_joint >= metrics.transient_s
    effort = effort_score(result.theta[after], result.tau[after], robot)
    solve_us = np.array(controller.times) * 1e6
    steady = np.linalg.norm(score.error[score.times >= STEADY_S], axis=1) * 1e3
    return {
        'rms_mm': score.rms_after_mm,
        'peak_mm': score.peak_after_mm,
        'rms_steady_mm': float(np.sqrt(np.mean(steady**2))),
        'dynamic_rms': effort.dynamic_rms,
        'peak_tau': effort.peak_per_joint,
        'over_continuous': effort.over_continuous_fraction,
        'solve_median_us': float(np.median(solve_us)),
        'solve_p95_us': float(np.percentile(solve_us, 95)),
        'solve_max_us': float(np.max(solve_us)),
        'steps': len(solve_us),
        'counters': {k: v for k, v in result.counters.items() if v},
    }


def describe(params: MpcParams) -> str:
    p = params.predictor
    return (
        f'horizon {params.horizon_s * 1e3:g} ms ({params.horizon_steps} steps, {params.moves} moves), '
        f'q={params.tracking_weight:g} 1/m^2, r={params.acceleration_weight:g} s^4/m^2, '
        f's={params.jerk_weight:g} s^6/m^2, offset correction {p.offset_correction}, '
        f'smoothing {p.history_smoothing_s * 1e3:g} ms'
    )


def print_row(label: str, row: dict) -> None:
    tau = '/'.join(f'{v:.3f}' for v in row['peak_tau'])
    print(
        f'{label:<28} rms {row["rms_mm"]:.3f} mm (>= {STEADY_S:g} s: {row["rms_steady_mm"]:.3f})  '
        f'peak {row["peak_mm"]:.3f} mm  dyn-RMS {row["dynamic_rms"]:.4f} N m  '
        f'peak|tau| {tau} N m  solve median {row["solve_median_us"]:.0f} us p95 {row["solve_p95_us"]:.0f} us '
        f'max {row["solve_max_us"]:.0f} us',
        flush=True,
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--bag', type=Path, default=DEFAULT_BAG, help='heart bag (rosbag2 MCAP directory)')
    parser.add_argument('--rate', type=float, default=257.0, help='control rate [Hz]')
    parser.add_argument('--duration', type=float, default=None, help='simulated seconds (default: whole bag)')
    parser.add_argument('--substeps', type=int, default=4, help='plant RK4 substeps per control step')
    parser.add_argument('--modes', nargs='+', default=['paper', 'tuned'], choices=['paper', 'tuned'])
    parser.add_argument('--ablation', action='store_true', help='also run tuned without offset correction')
    parser.add_argument('--sweep', action='store_true', help='run the tuning sweep (slow: ~20 runs)')
    args = parser.parse_args(argv)
    try:
        recording = read_heart_bag(args.bag)
    except Exception as exc:  # a clear message, non-zero exit
        print(f'bench_mpc_controller: cannot read heart bag {args.bag}: {exc}', file=sys.stderr)
        return 1
    robot = PhantomParams()
    print(
        f'heart bag {args.bag} ({len(recording)} samples, {recording.duration_s:.1f} s, '
        f'{recording.sample_rate_hz:.0f} Hz, truth {"yes" if recording.truth_positions is not None else "no"}); '
        f'control {args.rate:g} Hz, estimator: FrequencyEstimator defaults; scores after 2 s'
    )
    runs = [(mode, preset_params(mode, args.rate)) for mode in args.modes]
    if args.ablation:
        tuned = preset_params('tuned', args.rate)
        runs.append(
            (
                'tuned, no offset correction',
                dataclasses.replace(tuned, offset_correction=False),
            )
        )
    for label, params in runs:
        row = run(recording, params, robot, args.duration, args.substeps)
        print(f'-- {label}: {describe(params)}')
        print_row(label, row)
        print(f'   counters: {row["counters"]}')
    if args.sweep:
        print('-- sweep (tuned family): r [s^4/m^2] x horizon [s] x smoothing; s = 0')
        fs = recording.sample_rate_hz
        for smoothing in (0.0, 5 / fs, 9 / fs):  # 1, 5, 9 samples of the heart data
            for horizon in (0.04, 0.1):
                for r in (3e-11, 1e-10, 3e-10, 1e-9):
                    params = MpcParams(
                        control_rate=args.rate,
                        horizon_s=horizon,
                        acceleration_weight=r,
                        history_smoothing_s=smoothing,
                    )
                    print_row(
                        f'r={r:g} h={horizon:g} w={smoothing * 1e3:.0f} ms',
                        run(recording, params, robot, args.duration, args.substeps),
                    )
        print('-- sweep (paper family): s [s^6/m^2], r = 0, horizon 40 ms, no smoothing')
        for s in (1.5e-16, 1.5e-15, 1.5e-14):  # s / dt^2 = 1e-11, 1e-10, 1e-9 s^4/m^2 at 257 Hz
            params = MpcParams(control_rate=args.rate, horizon_s=0.04, acceleration_weight=0.0, jerk_weight=s)
            print_row(f's={s:g}', run(recording, params, robot, args.duration, args.substeps))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
