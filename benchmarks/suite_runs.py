"""The realistic suite in the offline lockstep loop (issue 9): the output regulator and the MPC
baseline on every scenario bag and on the recorded phantom, with the real frequency estimator
(or the true frequencies), scored as ``cardiac compare`` scores a run.

Used by ``bench_output_regulator.py --suite`` / ``--ablation`` (importable: no side effects).
A recording without truth (the phantom) is scored against its measured POI, and says so.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from pathlib import Path
import time

import numpy as np

from heart_motion_pkg.core.frequency_estimator import FrequencyEstimator
from heart_motion_pkg.heart_bag import HeartRecording, read_heart_bag
from heart_tracking_bringup.core.metrics import MetricsParams, effort_score, tracking_score
from mpc_pkg.core.mpc_params import preset_params as mpc_preset
from mpc_pkg.core.receding_horizon_mpc import RecedingHorizonMpc
from regulator_pkg.core.output_regulator import OutputRegulator
from regulator_pkg.core.regulator_params import RegulatorParams
from robot_sim_pkg.core.phantom_model import PhantomParams
from robot_sim_pkg.core.phantom_plant import PhantomPlant, PlantParams
from tracking_common_pkg.core.timing import EstimateSchedule
from tracking_common_pkg.core.types import FREQUENCY_STATUSES, FrequencyEstimate
from tracking_controller_pkg.core.lockstep_loop import LoopConfig, ScriptedEstimates, run_lockstep

ROOT = Path(__file__).resolve().parents[1]
#: The suite (config/scenarios, bags/README.md) and the recorded phantom, in table order.
SUITE = (
    'human_rest',
    'pig_ventilated',
    'tachycardia',
    'apnoea',
    'video_rate_25hz',
    'benchmark_heart',
    'phantom_heart_p0_25hz',
)
CONTROL_RATE = 1000.0
TRANSIENT_S = 2.0


@dataclass(frozen=True)
class RunScore:
    """One controller on one scenario: RMS / peak error after the transient [mm], dynamic torque
    RMS [N m], whether it diverged, the controller's counters and the wall time [s]."""

    rms_mm: float
    peak_mm: float
    dynamic_rms: float
    diverged: bool
    counters: dict
    wall_s: float


def load(name: str) -> HeartRecording:
    return read_heart_bag(ROOT / 'bags' / name)


def oracle_estimates(rec: HeartRecording, schedule: EstimateSchedule) -> list[FrequencyEstimate]:
    """The true instantaneous (w_r, w_c) at each boundary, as fitted estimates; no breathing
    (true w_r = 0) is reported 'absent' where the estimate type knows that status, else as an
    unavailable w_r (NaN)."""
    assert rec.truth_frequencies is not None
    absent = 'absent' in FREQUENCY_STATUSES
    out = []
    for n in range(1, schedule.last_boundary_at_or_before(int(rec.stamps_ns[-1])) + 1):
        b_ns = schedule.boundary_ns(n)
        i = int(np.searchsorted(rec.stamps_ns, b_ns, side='right')) - 1
        w_r, w_c = (float(v) for v in rec.truth_frequencies[i])
        if w_r > 0.0:
            out.append(FrequencyEstimate(b_ns, w_r, w_c, 0.0, 'ok', 'fitted', 'fitted'))
        elif absent:
            out.append(FrequencyEstimate(b_ns, 0.0, w_c, 0.0, 'ok', 'absent', 'fitted'))
        else:
            out.append(FrequencyEstimate(b_ns, math.nan, w_c, 0.0, 'held', 'unavailable', 'fitted'))
    return out


def run(
    rec: HeartRecording, controller, *, oracle: bool = False, duration_s: float | None = None
) -> RunScore:
    """Closed loop at 1 kHz (the graph's default) with the frequency estimator core (or the true
    frequencies), scored against the truth (the measured POI for a recording)."""
    phantom = PhantomParams()
    schedule = EstimateSchedule()
    estimator = ScriptedEstimates(oracle_estimates(rec, schedule)) if oracle else FrequencyEstimator()
    plant = PhantomPlant(phantom, PlantParams(control_rate=CONTROL_RATE, substeps=2))
    start = time.perf_counter()
    result = run_lockstep(
        rec.stamps_ns,
        rec.positions,
        controller,
        plant,
        estimator,
        LoopConfig(control_rate=CONTROL_RATE, duration_s=duration_s, schedule=schedule),
        phantom,
    )
    wall = time.perf_counter() - start
    truth = rec.truth_positions if rec.truth_positions is not None else rec.positions
    t = result.stamps_ns * 1e-9
    score = tracking_score(
        t, result.theta, result.dtheta, rec.stamps_ns * 1e-9, truth, MetricsParams(TRANSIENT_S, phantom)
    )
    after = t >= TRANSIENT_S
    effort = effort_score(result.theta[after], result.tau[after], phantom)
    span = float(np.linalg.norm(np.ptp(truth, axis=0))) * 1e3  # the POI's peak-to-peak extent [mm]
    counters = dict(result.counters)
    diverged = (
        not math.isfinite(score.rms_after_mm)
        or score.peak_after_mm > span
        or counters.get('safe_commands', 0) > 0
        or counters.get('internal_model_failures', 0) > 0
    )
    return RunScore(score.rms_after_mm, score.peak_after_mm, effort.dynamic_rms, diverged, counters, wall)


def run_regulator(rec: HeartRecording, params: RegulatorParams, **kw) -> RunScore:
    return run(rec, OutputRegulator(params, PhantomParams()), **kw)


def run_mpc(rec: HeartRecording, **kw) -> RunScore:
    return run(rec, RecedingHorizonMpc(PhantomParams(), mpc_preset('tuned', CONTROL_RATE)), **kw)


def scored_against(rec: HeartRecording) -> str:
    return 'truth' if rec.truth_positions is not None else 'measured POI (recording, no truth)'


__all__ = [
    'CONTROL_RATE',
    'SUITE',
    'TRANSIENT_S',
    'RunScore',
    'load',
    'oracle_estimates',
    'run',
    'run_mpc',
    'run_regulator',
    'scored_against',
]
