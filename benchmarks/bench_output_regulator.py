"""Benchmark of the output regulator (issue 4): closed-loop accuracy and compute time per step.

Closed loop without ROS (``tracking_controller_pkg.core.lockstep_loop.run_lockstep``: the same cores
in the same order as the lockstep graph) on the benchmark heart bag: frequency estimator ->
output regulator -> PhantomPlant. Scored as the 3-D RMS of p(theta) - y_true at the heart sample
times after the 2 s transient (``heart_tracking_bringup.core.metrics.tracking_score``).

Prints:
  default     default regulator + default (varpro) estimator
  oracle      default regulator with the true instantaneous frequencies at each boundary
  paper       paper mode: 7 harmonics (N_r, N_c, N_h = 2, 3, 1) + the paper's 1 s LM fit
  exact       a synthetic heart holding only the modelled harmonics, exact constant frequencies,
              no noise: the regulation property (error at the numerical floor)
  linearised  default with the linearised joint-space internal model
and the peak |tau| after the transient against the continuous limits, and the controller's
compute time per step (CPU time: median / mean / p99, and the wall-clock median; target 100 us
median).

The realistic suite (issue 9, ``suite_runs.py``): ``--suite`` runs the default regulator and the
tuned MPC (both with the frequency estimator core, 1 kHz control) on every suite bag and on the
recorded phantom and prints per scenario: regulator RMS / peak after the 2 s transient, dynamic
torque RMS, MPC RMS and effort, the ratio, and whether either diverged (non-finite, peak error
beyond the POI's own extent, or a safe command / internal-model failure). ``--oracle`` feeds the
true frequencies instead (the regulator's own accuracy, without the estimator's errors).
``--ablation`` runs the design variants of docs/architecture.md on the suite.

Usage (from the workspace root, env sourced):
    OMP_NUM_THREADS=1 python benchmarks/bench_output_regulator.py [--duration 30] [--only default,exact]
    OMP_NUM_THREADS=1 python benchmarks/bench_output_regulator.py --sweep   # model orders / speeds
    OMP_NUM_THREADS=1 python benchmarks/bench_output_regulator.py --suite [--oracle] [--set field=value ...]
    OMP_NUM_THREADS=1 python benchmarks/bench_output_regulator.py --ablation [--oracle] [--scenarios a,b]
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import math
from pathlib import Path
import sys
import time

import numpy as np

from heart_motion_pkg.core.frequency_estimator import FrequencyEstimator
from heart_motion_pkg.core.frequency_estimator_params import preset_params as estimator_preset
from heart_motion_pkg.core.synthesizer import sample_stamps_ns
from heart_motion_pkg.heart_bag import read_heart_bag
from heart_tracking_bringup.core.metrics import MetricsParams, tracking_score
from regulator_pkg.core.exosystem import ExosystemParams, harmonic_frequencies
from regulator_pkg.core.output_regulator import OutputRegulator
from regulator_pkg.core.regulator_modes import preset_params
from regulator_pkg.core.regulator_params import ORDER_FIELDS, RegulatorParams
from robot_sim_pkg.core.phantom_model import PhantomParams
from robot_sim_pkg.core.phantom_plant import PhantomPlant, PlantParams
from tracking_common_pkg.core.timing import EstimateSchedule
from tracking_common_pkg.core.types import FrequencyEstimate
from tracking_controller_pkg.core.lockstep_loop import LoopConfig, ScriptedEstimates, run_lockstep

sys.path.insert(0, str(Path(__file__).resolve().parent))
import suite_runs

ROOT = Path(__file__).resolve().parents[1]
BAG = ROOT / 'bags' / 'benchmark_heart'
CONTROL_RATE = 1000.0
PAPER_RMS_MM = 0.2837


class TimedController:
    """Wraps a controller core and records every ``step``'s wall time and CPU time [s] (the CPU
    time is what the step costs; the wall time also counts waiting for a core on a loaded machine)."""

    def __init__(self, core) -> None:
        self.core = core
        self.wall: list[float] = []
        self.cpu: list[float] = []

    @property
    def counters(self):
        return self.core.counters

    def step(self, inputs):
        wall, cpu = time.perf_counter(), time.thread_time()
        out = self.core.step(inputs)
        self.cpu.append(time.thread_time() - cpu)
        self.wall.append(time.perf_counter() - wall)
        return out


def oracle_estimates(stamps_ns: np.ndarray, frequencies: np.ndarray, schedule: EstimateSchedule) -> list:
    """The true instantaneous (w_r, w_c) at each boundary, as estimates."""
    out = []
    last = schedule.last_boundary_at_or_before(int(stamps_ns[-1]))
    for n in range(1, last + 1):
        b_ns = schedule.boundary_ns(n)
        i = int(np.searchsorted(stamps_ns, b_ns, side='right')) - 1
        out.append(
            FrequencyEstimate(
                b_ns, float(frequencies[i, 0]), float(frequencies[i, 1]), 0.0, 'ok', 'fitted', 'fitted'
            )
        )
    return out


def run_case(
    stamps_ns,
    measured,
    truth,
    regulator_params: RegulatorParams,
    *,
    estimator=None,
    oracle=None,
    duration_s: float,
    phantom: PhantomParams | None = None,
    late_s: float = 10.0,
) -> dict:
    phantom = phantom if phantom is not None else PhantomParams()
    core = TimedController(OutputRegulator(regulator_params, phantom))
    plant = PhantomPlant(phantom, PlantParams(control_rate=CONTROL_RATE, substeps=2))
    config = LoopConfig(control_rate=CONTROL_RATE, duration_s=duration_s)
    if oracle is not None:
        estimator = ScriptedEstimates(oracle)
    result = run_lockstep(stamps_ns, measured, core, plant, estimator, config, phantom)
    t = result.stamps_ns * 1e-9
    score = tracking_score(
        t, result.theta, result.dtheta, stamps_ns * 1e-9, truth, MetricsParams(robot=phantom)
    )
    late = tracking_score(
        t,
        result.theta,
        result.dtheta,
        stamps_ns * 1e-9,
        truth,
        MetricsParams(transient_s=late_s, robot=phantom),
    )
    after = t >= 2.0
    peak_tau = np.max(np.abs(result.applied[after]), axis=0)
    wall = np.array(core.wall) * 1e6
    cpu = np.array(core.cpu) * 1e6
    return {
        'rms_after_mm': score.rms_after_mm,
        'peak_after_mm': score.peak_after_mm,
        'peak_tau': peak_tau,
        'late_s': late_s,
        'rms_late_mm': late.rms_after_mm,
        'within_continuous': bool(np.all(peak_tau <= np.array(phantom.torque_continuous))),
        'median_us': float(np.median(wall)),
        'cpu_median_us': float(np.median(cpu)),
        'cpu_mean_us': float(np.mean(cpu)),
        'cpu_p99_us': float(np.percentile(cpu, 99)),
        'counters': dict(core.counters),
    }


def exact_structure_heart(duration_s: float, exo: ExosystemParams, w_r: float, w_c: float, seed: int = 7):
    """A heart made only of the modelled harmonics at constant frequencies, no noise (257 Hz)."""
    rng = np.random.default_rng(seed)
    omegas = harmonic_frequencies(w_r, w_c, exo)
    amplitudes = (
        rng.uniform(0.05e-3, 1.5e-3, size=(omegas.size, 3)) / np.arange(1, omegas.size + 1)[:, None] ** 0.5
    )
    phases = rng.uniform(0.0, 2.0 * math.pi, size=(omegas.size, 3))
    stamps = sample_stamps_ns(int(duration_s * 257.0) + 1, 257.0)
    t = stamps * 1e-9
    y = np.array([0.4e-3, -0.8e-3, 0.3e-3]) + np.einsum(
        'nk,tnk->tk', amplitudes, np.sin(omegas[None, :, None] * t[:, None, None] + phases[None])
    )
    return stamps, y


def describe(name: str, r: dict, limits) -> str:
    tau = ', '.join(f'{v:.3f}' for v in r['peak_tau'])
    lim = '/'.join(f'{v:.2f}' for v in limits)
    within = 'within' if r['within_continuous'] else 'EXCEEDS'
    return (
        f'{name:<11} RMS after 2 s {r["rms_after_mm"]:.4f} mm (peak {r["peak_after_mm"]:.3f} mm, '
        f'after {r["late_s"]:g} s {r["rms_late_mm"]:.4f} mm); '
        f'peak |tau| after 2 s [{tau}] N m {within} continuous {lim}; '
        f'step CPU {r["cpu_median_us"]:.0f} us median / {r["cpu_mean_us"]:.0f} mean / {r["cpu_p99_us"]:.0f} p99 '
        f'(wall median {r["median_us"]:.0f} us)'
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument('--bag', type=Path, default=BAG, help='heart bag (default bags/benchmark_heart)')
    parser.add_argument(
        '--duration', type=float, default=None, help='simulated seconds (default: the whole bag)'
    )
    parser.add_argument(
        '--only', default='default,oracle,paper,exact,linearised', help='comma-separated cases to run'
    )
    parser.add_argument('--sweep', action='store_true', help='sweep model orders and observer speed (oracle)')
    parser.add_argument('--suite', action='store_true', help='regulator vs MPC on the realistic suite')
    parser.add_argument('--ablation', action='store_true', help='design variants on the realistic suite')
    parser.add_argument('--oracle', action='store_true', help='suite: true frequencies, not the estimator')
    parser.add_argument('--scenarios', default=','.join(suite_runs.SUITE), help='suite: comma-separated bags')
    parser.add_argument('--variants', default='', help='ablation: comma-separated row numbers (default all)')
    parser.add_argument(
        '--set', action='append', default=[], metavar='FIELD=VALUE', help='suite: regulator field override'
    )
    args = parser.parse_args(argv)
    if args.suite or args.ablation:
        return suite_main(args)
    rec = read_heart_bag(args.bag)
    if rec.truth_positions is None or rec.truth_frequencies is None:
        print(f'{args.bag}: the bag carries no truth; cannot score', file=sys.stderr)
        return 2
    duration = args.duration if args.duration is not None else rec.stamps_ns[-1] * 1e-9
    stamps, measured, truth = rec.stamps_ns, rec.positions, rec.truth_positions
    schedule = EstimateSchedule()
    phantom = PhantomParams()
    default = preset_params('default')
    oracle = oracle_estimates(stamps, rec.truth_frequencies, schedule)
    print(
        f'benchmark heart {args.bag} ({len(rec)} samples, {rec.sample_rate_hz:.1f} Hz), {duration:.1f} s closed '
        f'loop at {CONTROL_RATE:g} Hz; default model N_r, N_c, N_h = {default.exosystem.n_respiratory}, '
        f'{default.exosystem.n_cardiac}, {default.exosystem.n_coupled} '
        f'({default.exosystem.n_harmonics} harmonics), observer decay {default.observer_initial_decay_rate:g} -> '
        f'{default.observer_decay_rate:g} 1/s over {default.observer_settling_time:g} s, '
        f'feedback omega_n {default.feedback_natural_frequency:g} rad/s'
    )
    if args.sweep:
        for orders in ((2, 3, 1), (3, 5, 2), (4, 6, 2), (4, 6, 3), (5, 6, 3), (5, 7, 4)):
            for final in (0.7, 1.0, 2.0):
                params = replace(default, **dict(zip(ORDER_FIELDS, orders)), observer_decay_rate=final)
                r = run_case(stamps, measured, truth, params, oracle=oracle, duration_s=duration)
                label = (
                    f'sweep orders {orders} decay {default.observer_initial_decay_rate:g} -> {final:g} 1/s'
                )
                print(f'{label}: {describe("oracle", r, phantom.torque_continuous)}', flush=True)
        return 0
    cases = [c.strip() for c in args.only.split(',') if c.strip()]
    for case in cases:
        if case == 'default':
            r = run_case(
                stamps, measured, truth, default, estimator=FrequencyEstimator(), duration_s=duration
            )
        elif case == 'oracle':
            r = run_case(stamps, measured, truth, default, oracle=oracle, duration_s=duration)
        elif case == 'paper':
            params = preset_params('paper')
            r = run_case(
                stamps,
                measured,
                truth,
                params,
                estimator=FrequencyEstimator(estimator_preset('paper')),
                duration_s=duration,
            )
        elif case == 'linearised':
            params = replace(default, internal_model='linearised')
            r = run_case(stamps, measured, truth, params, estimator=FrequencyEstimator(), duration_s=duration)
        elif case == 'exact':
            exo = default.exosystem
            exact_s = min(duration, 16.0)
            s_ex, y_ex = exact_structure_heart(exact_s, exo, 2.146, 12.591)
            const = [
                FrequencyEstimate(schedule.boundary_ns(n), 2.146, 12.591, 0.0, 'ok', 'fitted', 'fitted')
                for n in range(1, schedule.last_boundary_at_or_before(int(s_ex[-1])) + 1)
            ]
            r = run_case(s_ex, y_ex, y_ex, default, oracle=const, duration_s=exact_s, late_s=exact_s / 2)
        else:
            print(f'unknown case {case!r}', file=sys.stderr)
            return 2
        line = describe(case, r, phantom.torque_continuous)
        if case == 'paper':
            line += f'  [paper reports {PAPER_RMS_MM} mm]'
        if case == 'exact':
            line += '  [floor target < 0.01 mm once converged]'
        print(line, flush=True)
        bad = {
            k: v
            for k, v in r['counters'].items()
            if v and k not in ('steps', 'heart_samples_used', 'estimates_applied')
        }
        if bad:
            print(f'{"":<11} counters: {bad}')
    return 0


def _value(text: str):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return text


#: --ablation: (label, overrides of the default preset). Observer speed (Kalman bandwidth), model
#: order, the bandwidth growing with the harmonic's frequency, engagement on the configured
#: frequencies (no data gating) and the pre-issue-9 modal design.
ABLATION = (
    ('kalman d=3', {'observer_decay_rate': 3.0, 'observer_initial_decay_rate': 3.0}),
    ('kalman d=5 (default)', {}),
    ('kalman d=8', {'observer_decay_rate': 8.0, 'observer_initial_decay_rate': 8.0}),
    ('kalman d=20', {'observer_decay_rate': 20.0, 'observer_initial_decay_rate': 20.0}),
    ('d=5, 24 harmonics (6/10/4)', {'n_respiratory': 6, 'n_cardiac': 10, 'n_coupled': 4}),
    (
        'd=3, bandwidth ~ Omega (p=1)',
        {'observer_decay_rate': 3.0, 'observer_initial_decay_rate': 3.0, 'observer_frequency_exponent': 1.0},
    ),
    ('d=5, engaged on the hint', {'engagement': 'initial'}),
    (
        'modal 2.5->1 1/s (before)',
        {
            'observer_design': 'modal',
            'engagement': 'initial',
            'observer_decay_rate': 1.0,
            'observer_initial_decay_rate': 2.5,
            'observer_settling_time': 6.0,
        },
    ),
)


def suite_main(args) -> int:
    scenarios = [name for name in args.scenarios.split(',') if name]
    overrides = {}
    for item in args.set:
        field, _, value = item.partition('=')
        overrides[field] = _value(value)
    source = 'true frequencies (oracle)' if args.oracle else 'frequency estimator core'
    print(
        f'realistic suite, 1 kHz lockstep, {source}; RMS / peak after {suite_runs.TRANSIENT_S:g} s [mm], dynamic torque RMS [N m]'
    )
    if args.ablation:
        print(f'{"variant":<32}' + ''.join(f'{name[:14]:>15}' for name in scenarios))
        rows = [int(i) for i in args.variants.split(',') if i] or range(len(ABLATION))
        for label, variant in (ABLATION[i] for i in rows):
            params = preset_params('default', **{**variant, **overrides})
            cells = []
            for name in scenarios:
                rec = suite_runs.load(name)
                if args.oracle and rec.truth_frequencies is None:
                    cells.append(f'{"-":>15}')
                    continue
                r = suite_runs.run_regulator(rec, params, oracle=args.oracle)
                cells.append(f'{r.rms_mm:>9.3f}{"!" if r.diverged else " "}{r.dynamic_rms:>5.3f}')
            print(f'{label:<32}' + ''.join(cells), flush=True)
        print('cells: RMS [mm] (! = diverged) and dynamic torque RMS [N m]')
        return 0
    params = preset_params('default', **overrides)
    print(
        f'{"scenario":<24}{"Hz":>5} {"reg RMS":>8} {"peak":>6} {"torque":>7}  {"MPC RMS":>8} {"torque":>7}  '
        f'{"ratio":>6}  {"diverged":>9}  scored against'
    )
    for name in scenarios:
        rec = suite_runs.load(name)
        oracle = args.oracle and rec.truth_frequencies is not None
        reg = suite_runs.run_regulator(rec, params, oracle=oracle)
        mpc = suite_runs.run_mpc(rec, oracle=oracle)
        diverged = f'{"yes" if reg.diverged else "no"}/{"yes" if mpc.diverged else "no"}'
        print(
            f'{name:<24}{rec.sample_rate_hz:>5.0f} {reg.rms_mm:>8.3f} {reg.peak_mm:>6.2f} {reg.dynamic_rms:>7.4f}  '
            f'{mpc.rms_mm:>8.3f} {mpc.dynamic_rms:>7.4f}  {reg.rms_mm / mpc.rms_mm:>6.2f}  {diverged:>9}  '
            f'{suite_runs.scored_against(rec)}{"" if oracle or not args.oracle else " (estimator: no truth)"}',
            flush=True,
        )
        notable = {
            k: v
            for k, v in reg.counters.items()
            if v
            and k
            in (
                'nyquist_exclusions',
                'observer_design_fallbacks',
                'observer_resets',
                'internal_model_failures',
                'safe_commands',
            )
        }
        if notable:
            print(f'{"":<24}regulator counters: {notable}')
    print('ratio = regulator RMS / MPC RMS; diverged = regulator/MPC')
    return 0


if __name__ == '__main__':
    sys.exit(main())
