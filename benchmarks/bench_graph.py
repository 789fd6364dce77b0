"""Speed of the experiment: lockstep graph and offline core loop real-time factors, wall-clock latency.

    python benchmarks/bench_graph.py                 # everything, 10 s of bags/benchmark_heart per case
    python benchmarks/bench_graph.py --duration 30   # the whole bag
    python benchmarks/bench_graph.py --only offline  # one part: lockstep | offline | wallclock

Prints:
* real-time factor (simulated s / wall s, from the first step to robot_sim's exit) of the
  lockstep graph -- five processes over DDS, recorder included, exactly what ``cardiac run``
  starts -- at 1 kHz and 257 Hz with each controller (target 2.5x at 1 kHz);
* real-time factor of the offline core loop (``tracking_controller_pkg.core.lockstep_loop``, same
  cores, no ROS) with each controller at 1 kHz (target 20x);
* wall-clock mode (the wall_clock preset's gains): heart-sample-to-torque latency p50 / p99 -- from a sample's stamp (its publish
  time on the wall clock) to the recorder's receipt of the first command after the recorder
  received that sample -- and missed control deadlines: steps whose command (stamped with the
  step's joint-state stamp) was not received within one control period of that stamp. A run
  the safety supervisor stopped is said (FAILED), still measured, and makes the exit status 1.
Run it on an otherwise idle machine for figures worth quoting; the machine's load is printed.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
import math
import os
from pathlib import Path
import re
import sys
import tempfile
import time

import numpy as np

WORKSPACE = Path(__file__).resolve().parents[1]
BAG = WORKSPACE / 'bags' / 'benchmark_heart'
CONTROLLERS = ('output_regulator', 'mpc_controller')


def stepping_rtf(log: Path) -> float:
    """robot_sim's own real-time factor (first step to last step, its 'done' log line)."""
    match = re.search(r'real-time factor ([0-9.]+|inf)', log.read_text(errors='replace'))
    return float(match.group(1)) if match else math.nan


def lockstep_rtf(
    duration: float, rates=(1000.0, 257.0), safety=(True,)
) -> list[tuple[str, float, bool, float]]:
    from heart_tracking_bringup.experiment import load_preset
    from heart_tracking_bringup.runner import GraphRunner

    rows = []
    for rate in rates:
        for controller in CONTROLLERS:
            for supervised in safety:
                exp = replace(
                    load_preset('benchmark'),
                    bag=BAG,
                    controller=controller,
                    duration=duration,
                    control_rate=rate,
                )
                if not supervised:
                    exp = replace(
                        exp,
                        parameters={
                            **exp.parameters,
                            'robot_sim': {**exp.parameters.get('robot_sim', {}), 'safety.enabled': False},
                        },
                    )
                with tempfile.TemporaryDirectory(prefix='bench_graph_') as tmp:
                    result = GraphRunner(exp, Path(tmp) / 'run').run()
                    stepping = stepping_rtf(Path(tmp) / 'run' / 'logs' / 'robot_sim.log')
                if result.exit_code != 0:
                    raise SystemExit(f'{controller} at {rate:g} Hz failed: {result.message}')
                rows.append((controller, rate, supervised, result.real_time_factor))
                print(
                    f'lockstep graph  {controller:17s} {rate:6.0f} Hz  RTF {result.real_time_factor:5.2f}x  '
                    f'({duration:g} s in {result.wall_time_s:.1f} s, start-up detection and the final drain '
                    f'included; robot_sim first to last step {stepping:5.2f}x)  supervisor '
                    f'{"on" if supervised else "off"}  load {os.getloadavg()[0]:.2f}',
                    flush=True,
                )
    return rows


def offline_rtf(duration: float) -> None:
    from heart_motion_pkg.core.frequency_estimator import FrequencyEstimator
    from heart_motion_pkg.heart_bag import read_heart_bag
    from robot_sim_pkg.core.phantom_model import PhantomParams
    from robot_sim_pkg.core.phantom_plant import PhantomPlant, PlantParams
    from robot_sim_pkg.core.safety_supervisor import SafetySupervisor, SafetySupervisorParams
    from tracking_controller_pkg.core.lockstep_loop import LoopConfig, run_lockstep

    rec = read_heart_bag(BAG)
    stamps = rec.stamps_ns - rec.stamps_ns[0]
    phantom = PhantomParams()
    for controller in CONTROLLERS:
        for supervised in (True, False):
            core = make_controller_core(controller, phantom)
            plant = PhantomPlant(phantom, PlantParams(control_rate=1000.0, substeps=2))
            supervisor = SafetySupervisor(SafetySupervisorParams(), phantom, 1000.0) if supervised else None
            start = time.perf_counter()
            run_lockstep(
                stamps,
                rec.positions,
                core,
                plant,
                FrequencyEstimator(),
                LoopConfig(control_rate=1000.0, duration_s=duration),
                phantom,
                supervisor=supervisor,
            )
            wall = time.perf_counter() - start
            print(
                f'offline loop    {controller:17s}   1000 Hz  RTF {duration / wall:5.2f}x  ({duration:g} s in '
                f'{wall:.1f} s)  supervisor {"on" if supervised else "off"}',
                flush=True,
            )


def make_controller_core(controller: str, phantom):
    if controller == 'output_regulator':
        from regulator_pkg.core.output_regulator import OutputRegulator
        from regulator_pkg.core.regulator_params import RegulatorParams

        return OutputRegulator(RegulatorParams(control_rate=1000.0), phantom)
    from mpc_pkg.core.mpc_params import preset_params
    from mpc_pkg.core.receding_horizon_mpc import RecedingHorizonMpc

    return RecedingHorizonMpc(phantom, preset_params('tuned', 1000.0))


def wallclock_latency(duration: float) -> int:
    """The wall-clock part (config/experiments/wall_clock.yaml: its gains tolerate the DDS loop's
    latency); a run the safety supervisor had to stop is said, still measured, and counted: the
    number of such runs is returned (main exits 1 when there was one)."""
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    from heart_tracking_bringup.experiment import load_preset
    from heart_tracking_bringup.run_bag import command_stamp_ns
    from heart_tracking_bringup.runner import GraphRunner
    from tracking_common_pkg.stats import read_stats

    typestore = get_typestore(Stores.ROS2_JAZZY)
    failed = 0
    for controller in CONTROLLERS:
        exp = replace(load_preset('wall_clock'), bag=BAG, controller=controller, duration=duration)
        with tempfile.TemporaryDirectory(prefix='bench_graph_wc_') as tmp:
            result = GraphRunner(exp, Path(tmp) / 'run').run()
            if result.exit_code != 0:
                failed += 1
                print(
                    f'wall clock      {controller:17s}   FAILED (exit {result.exit_code}): {result.message}',
                    flush=True,
                )
                if not result.bag.exists() or not (Path(tmp) / 'run' / 'stats' / 'robot_sim.json').exists():
                    continue
            sim_stats = read_stats(Path(tmp) / 'run' / 'stats' / 'robot_sim.json')
            heart_stamp, heart_recv, cmd_stamp, cmd_recv, joint_stamp = [], [], [], [], []
            with Reader(result.bag) as reader:
                for conn, log_time, raw in reader.messages():
                    if conn.topic == '/heart/poi':
                        msg = typestore.deserialize_cdr(raw, conn.msgtype)
                        heart_stamp.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
                        heart_recv.append(log_time)
                    elif conn.topic == '/effort_controller/commands':
                        cmd_stamp.append(command_stamp_ns(typestore.deserialize_cdr(raw, conn.msgtype)))
                        cmd_recv.append(log_time)
                    elif conn.topic == '/joint_states':
                        msg = typestore.deserialize_cdr(raw, conn.msgtype)
                        joint_stamp.append(msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec)
        heart_stamp, heart_recv = np.array(heart_stamp), np.array(heart_recv)
        cmd_recv_in_order = list(cmd_recv)
        cmd_recv = np.sort(np.array(cmd_recv))
        j = np.searchsorted(cmd_recv, heart_recv, side='right')
        ok = j < cmd_recv.size
        latency_ms = (cmd_recv[j[ok]] - heart_stamp[ok]) * 1e-6
        period_ns = 1e9 / exp.control_rate
        arrival = {}
        for stamp, recv in zip(cmd_stamp, cmd_recv_in_order, strict=True):
            if stamp is not None:
                arrival.setdefault(stamp, recv)
        missed = sum(1 for s in joint_stamp if s not in arrival or arrival[s] - s > period_ns)
        print(
            f'wall clock      {controller:17s}   1000 Hz  heart-sample-to-torque latency p50 '
            f'{np.percentile(latency_ms, 50):.2f} ms, p99 {np.percentile(latency_ms, 99):.2f} ms; missed '
            f'deadlines {missed} of {len(joint_stamp)} steps ({100.0 * missed / max(len(joint_stamp), 1):.1f} %)',
            flush=True,
        )
        steps = sim_stats['counters'].get('plant_steps', len(joint_stamp))
        print(
            f'                robot_sim: {sim_stats["received"].get("/effort_controller/commands", 0)} commands '
            f'received for {steps} steps, {sim_stats["counters"].get("watchdog_steps", 0)} steps held by the '
            f'stale-command watchdog',
            flush=True,
        )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=10.0, help='simulated seconds per case')
    parser.add_argument('--only', choices=('lockstep', 'offline', 'wallclock'))
    parser.add_argument(
        '--supervisor-off-too',
        action='store_true',
        help="lockstep: each case also with robot_sim.safety.enabled false (the supervisor's cost)",
    )
    args = parser.parse_args(argv)
    os.environ.setdefault('OMP_NUM_THREADS', '1')
    print(
        f'machine: {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f} (1 min); '
        f'bag {BAG.name}, {args.duration:g} s per case',
        flush=True,
    )
    if args.only in (None, 'offline'):
        offline_rtf(args.duration)
    if args.only in (None, 'lockstep'):
        lockstep_rtf(args.duration, safety=(True, False) if args.supervisor_off_too else (True,))
    if args.only in (None, 'wallclock') and wallclock_latency(args.duration):
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
