#!/usr/bin/env python3
"""Benchmark the robot side: plant step cost and the lockstep step rate with a trivial commander.

    . scripts/env.sh && python benchmarks/bench_robot_sim.py            # both parts
    python benchmarks/bench_robot_sim.py --plant-only                   # no ROS processes

1. Plant step cost: ``PhantomPlant.step`` (saturation + RK4 substeps), median [us] over
   ``--plant-steps`` steps with random torques, for 1, 2 (default) and 4 substeps.
2. Lockstep step rate: ``robot_sim`` as a process (lockstep, ``--seconds`` simulated) and, in this
   process, a trivial commander that answers every /joint_states with the gravity torque stamped
   t_k (EventsExecutor).  Steps/s and the real-time factor (steps/s / control_rate) between the
   first and the last /joint_states, at 1 kHz and 257 Hz; once with only /joint_states
   subscribed, once with /clock and /robot/tip subscribed too (as in the graph, where those
   messages are really delivered).  This is the ceiling the full graph (heart source,
   estimator, controller, recorder on top) can reach.  The machine's load matters: ``uptime``
   is printed with the figures.

DDS stays on loopback with a leased ROS_DOMAIN_ID (tracking_common_pkg.ros_env).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import statistics
import sys
import tempfile
import time

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def bench_plant(steps: int, seed: int) -> dict[int, float]:
    from robot_sim_pkg.core.phantom_model import PhantomParams
    from robot_sim_pkg.core.phantom_plant import PhantomPlant, PlantParams

    rng = np.random.default_rng(seed)
    torques = rng.uniform(-0.05, 0.05, size=(steps, 3)) + np.array([0.0, 0.0162, 0.0])
    result = {}
    for substeps in (1, 2, 4):
        plant = PhantomPlant(PhantomParams(), PlantParams(substeps=substeps))
        samples = np.empty(steps)
        clock = time.perf_counter
        for k in range(steps):
            t0 = clock()
            plant.step(torques[k])
            samples[k] = clock() - t0
        result[substeps] = float(np.median(samples) * 1e6)
    return result


def bench_lockstep(rate: float, seconds: float, timeout: float, all_topics: bool) -> dict[str, float]:
    import rclpy
    from rclpy.task import Future
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from robot_sim_pkg.core.phantom_model import PhantomParams, gravity_vector
    from tracking_common_pkg import topics
    from tracking_common_pkg.conversions import command_to_msg
    from tracking_common_pkg.ros_env import ProcessGroup, lease_domain_id, loopback_env

    lease = lease_domain_id()
    log_dir = Path(tempfile.mkdtemp(prefix='bench_robot_sim_'))
    env = loopback_env(lease.domain_id, log_dir)
    os.environ.update({k: env[k] for k in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_LOG_DIR')})
    phantom = PhantomParams()
    context = rclpy.Context()
    rclpy.init(context=context, args=[])
    node = rclpy.create_node('trivial_commander', context=context)
    publisher = node.create_publisher(Float64MultiArray, topics.EFFORT_COMMANDS, topics.STREAM_QOS)
    command = command_to_msg(gravity_vector(np.zeros(3), phantom), 0)
    label = command.layout.dim[0]
    received: list[float] = []

    def on_joint_state(msg: JointState) -> None:
        received.append(time.perf_counter())
        label.label = f'effort@{msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec}'
        publisher.publish(command)

    node.create_subscription(JointState, topics.JOINT_STATES, on_joint_state, topics.STREAM_QOS)
    gating = {}
    if all_topics:  # as in the graph: heart_source takes /clock, the recorder /robot/tip
        from geometry_msgs.msg import PointStamped
        from rosgraph_msgs.msg import Clock

        node.create_subscription(Clock, topics.CLOCK, lambda msg: None, topics.STREAM_QOS)
        node.create_subscription(PointStamped, topics.ROBOT_TIP, lambda msg: None, topics.STREAM_QOS)
        gating = {'min_clock_subscribers': 1, 'min_tip_subscribers': 1}
    executor = make_executor_for(context)
    executor.add_node(node)
    group = ProcessGroup(env, log_dir)
    try:
        proc = group.start_node(
            'robot_sim_pkg',
            'robot_sim',
            params={
                'control_rate': rate,
                'duration': seconds,
                'stall_timeout': 10.0,
                'stats_file': str(log_dir / 'stats.json'),
                'safety.enabled': False,  # no heart source: the plant and the DDS round trip alone
                **gating,
            },
            params_files=[ROOT / 'config' / 'phantom.yaml'],
        )
        never = Future()
        deadline = time.monotonic() + timeout
        while proc.poll() is None and time.monotonic() < deadline:
            executor.spin_until_future_complete(never, timeout_sec=0.2)
        code = proc.poll()
        if code != 0:
            raise RuntimeError(f'robot_sim exited with {code} at {rate:g} Hz:\n{proc.log_tail()}')
    finally:
        group.stop_all()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        lease.release()
    steps = len(received)
    elapsed = received[-1] - received[0]
    gaps = np.diff(received) * 1e6
    steps_per_s = (steps - 1) / elapsed
    return {
        'steps': steps,
        'steps_per_s': steps_per_s,
        'real_time_factor': steps_per_s / rate,
        'round_trip_median_us': float(statistics.median(gaps)),
    }


def make_executor_for(context):
    """The project's executor choice (EventsExecutor, else SingleThreadedExecutor) on ``context``."""
    try:
        from rclpy.experimental.events_executor import EventsExecutor

        return EventsExecutor(context=context)
    except Exception:
        from rclpy.executors import SingleThreadedExecutor

        return SingleThreadedExecutor(context=context)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--plant-steps', type=int, default=20000, help='plant steps timed per substep count')
    parser.add_argument('--seconds', type=float, default=5.0, help='simulated seconds per lockstep run')
    parser.add_argument('--rates', type=float, nargs='+', default=[1000.0, 257.0], help='control rates [Hz]')
    parser.add_argument('--plant-only', action='store_true', help='skip the lockstep runs (no ROS processes)')
    parser.add_argument('--seed', type=int, default=1)
    args = parser.parse_args(argv)
    os.environ.setdefault('OMP_NUM_THREADS', '1')

    print(f'load average: {" ".join(f"{v:.2f}" for v in os.getloadavg())} on {os.cpu_count()} cores')
    costs = bench_plant(args.plant_steps, args.seed)
    print(f'plant step cost (PhantomPlant.step, median of {args.plant_steps} steps at 1 kHz):')
    for substeps, us in costs.items():
        print(f'  substeps={substeps}: {us:7.2f} us/step{"   (default)" if substeps == 2 else ""}')
    if args.plant_only:
        return 0
    print(f'lockstep robot_sim + trivial commander ({args.seconds:g} s simulated per run):')
    for all_topics in (False, True):
        what = '/joint_states + /clock + /robot/tip taken' if all_topics else 'only /joint_states taken'
        for rate in args.rates:
            result = bench_lockstep(rate, args.seconds, max(60.0, 20.0 * args.seconds), all_topics)
            print(
                f'  {rate:7.1f} Hz, {what}: {result["steps"]} steps, {result["steps_per_s"]:7.1f} steps/s, '
                f'real-time factor {result["real_time_factor"]:.2f}, '
                f'step period median {result["round_trip_median_us"]:.0f} us'
            )
    return 0


if __name__ == '__main__':
    sys.exit(main())
