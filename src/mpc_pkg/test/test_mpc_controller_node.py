"""The mpc_controller node over DDS: a real node process in lockstep against a test-side robot and
heart source; its commands must equal the core's, fed the same canonical inputs, to the bit."""

from pathlib import Path
import time

import numpy as np
import pytest

from mpc_pkg.core.mpc_params import preset_params
from mpc_pkg.core.receding_horizon_mpc import RecedingHorizonMpc
from robot_sim_pkg.core.phantom_model import PhantomParams
from tracking_common_pkg import topics
from tracking_common_pkg.conversions import (
    command_from_msg,
    ns_to_time,
    point_msg,
)
from tracking_common_pkg.core.types import FrequencyEstimate
from tracking_common_pkg.testing import assert_config_error
from tracking_controller_pkg.controller_harness import (
    assert_errors_equal,
    core_loop_in_lockstep,
    run_node_in_lockstep,
    scripted_heart,
)

REPO = Path(__file__).resolve().parents[3]
RATE = 257.0
DURATION_S = 1.6


def heart_samples():
    stamps, positions = scripted_heart(DURATION_S)
    return stamps, positions


ESTIMATE = FrequencyEstimate(1_000_000_000, 2.146, 12.591, 1e-5, 'ok', 'fitted', 'fitted')


def offline_loop(n_steps):
    """The core alone, fed exactly what the node's synchroniser hands it."""
    stamps, positions = heart_samples()
    controller = RecedingHorizonMpc(PhantomParams(), preset_params('tuned', RATE))
    return core_loop_in_lockstep(controller, stamps, positions, [ESTIMATE], RATE, n_steps)


@pytest.mark.ros
def test_node_closes_the_loop_and_matches_the_core(ros_processes, tmp_path):
    proc = ros_processes.start_node(
        'mpc_pkg',
        'mpc_controller',
        params={
            'control_rate': RATE,
            'lockstep': True,
            'min_command_subscribers': 1,
            'stats_file': str(tmp_path / 'stats.json'),
        },
        params_files=[REPO / 'config' / 'phantom.yaml', REPO / 'config' / 'mpc_controller.yaml'],
    )
    stamps, positions = heart_samples()
    n_steps = int(round(DURATION_S * RATE))
    run = run_node_in_lockstep(proc, stamps, positions, [ESTIMATE], RATE, n_steps)
    sent, errors = run.commands, run.errors
    assert proc.poll() is None, 'mpc_controller exited early\n' + proc.log_tail()
    log = proc.log_tail(200)
    assert 'MPC mode tuned' in log
    offline = offline_loop(n_steps)
    np.testing.assert_array_equal(sent, offline.tau)
    # /tracking/error for every step with a heart sample visible (all of them: a sample is at t = 0).
    assert len(errors) == n_steps
    assert_errors_equal(errors, offline)  # /tracking/error = p(theta_k) - reference_k of the core's
    final = np.array([[e.vector.x, e.vector.y, e.vector.z] for e in errors[-100:]])
    assert np.all(np.abs(final) < 5e-5)  # measured 0.017 mm at most in the last 100 steps


@pytest.mark.ros
def test_invalid_mode_exits_with_a_clear_error(ros_processes):
    proc = ros_processes.start_node('mpc_pkg', 'mpc_controller', params={'mode': 'fast'})
    assert_config_error(
        proc, 'mpc_controller', "parameter 'mode' must be one of ('tuned', 'paper'), got 'fast'"
    )


@pytest.mark.ros
def test_wall_clock_mode_answers_paced_joint_states_and_skips_a_backlog_to_the_newest(ros_processes):
    """Paced at the control rate, once the node answers, most states are answered, in order (60
    counted after the first answer: the node's gate opens when it sees our subscription, which DDS
    may bring seconds after we see its publisher); a burst of 300 states (a
    controller that fell behind) is not answered state by state: its /joint_states reader keeps
    the newest only (topics.LATEST_QOS), so the newest is answered and most of the rest skipped."""
    from geometry_msgs.msg import PointStamped
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    proc = ros_processes.start_node(
        'mpc_pkg',
        'mpc_controller',
        params={'control_rate': RATE, 'lockstep': False, 'min_command_subscribers': 1},
    )
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('mpc_wall_clock_harness', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        commands = []
        node.create_subscription(
            Float64MultiArray,
            topics.EFFORT_COMMANDS,
            lambda m: commands.append(command_from_msg(m)),
            topics.STREAM_QOS,
        )
        joint_pub = node.create_publisher(JointState, topics.JOINT_STATES, topics.STREAM_QOS)
        poi_pub = node.create_publisher(PointStamped, topics.HEART_POI, topics.STREAM_QOS)
        deadline = time.monotonic() + 30.0
        while not (joint_pub.get_subscription_count() and node.count_publishers(topics.EFFORT_COMMANDS)):
            assert proc.poll() is None and time.monotonic() < deadline, proc.log_tail()
            executor.spin_once(timeout_sec=0.05)
        _, positions = heart_samples()
        n_steps = 60

        def paced_state(k: int) -> None:
            t_ns = int(round(k * 1e9 / RATE))
            poi_pub.publish(point_msg(t_ns, positions[k % len(positions)]))  # a sample per state
            msg = JointState()
            msg.header.stamp = ns_to_time(t_ns)
            msg.name = list(topics.JOINT_NAMES)
            msg.position, msg.velocity = [0.0] * 3, [0.0] * 3
            joint_pub.publish(msg)
            end = time.monotonic() + 1.0 / RATE
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.001)

        # Until the node answers: its gate opens once it sees our command subscription, which DDS
        # discovery may bring a while after we see its publisher (a loaded machine: seconds).
        k = 0
        while not commands:
            assert proc.poll() is None and time.monotonic() < deadline, proc.log_tail()
            paced_state(k)
            k += 1
        first = k
        for k in range(first, first + n_steps):
            paced_state(k)
        end = time.monotonic() + 3.0
        paced_stamps = {int(round(k * 1e9 / RATE)) for k in range(first, first + n_steps)}
        while sum(stamp in paced_stamps for _, stamp in commands) < n_steps and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        answered_before_burst = len(commands)
        paced = sum(stamp in paced_stamps for _, stamp in commands)
        burst = [int(round(k * 1e9 / RATE)) for k in range(first + n_steps, first + n_steps + 300)]
        for t_ns in burst:
            msg = JointState()
            msg.header.stamp = ns_to_time(t_ns)
            msg.name = list(topics.JOINT_NAMES)
            msg.position, msg.velocity = [0.0] * 3, [0.0] * 3
            joint_pub.publish(msg)
        end = time.monotonic() + 3.0
        while (not commands or commands[-1][1] != burst[-1]) and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    assert proc.poll() is None, proc.log_tail()
    # Stale joint states may be dropped in wall-clock mode; most steps must be answered, in order.
    assert paced >= n_steps // 2, proc.log_tail()
    answered_burst = [stamp for _, stamp in commands[answered_before_burst:]]
    assert answered_burst and answered_burst[-1] == burst[-1], 'the newest state is answered'
    # measured: 12-47 of the 300 answered with the keep-last reader, all 300 with a keep-all one
    assert len(answered_burst) < 150, f'{len(answered_burst)} of 300 burst states answered one by one'
    assert set(answered_burst) <= set(burst)
    taus = np.array([tau for tau, _ in commands])
    assert np.all(np.isfinite(taus)) and np.all(np.abs(taus) <= np.array(PhantomParams().torque_peak))
    stamps_out = [stamp for _, stamp in commands]
    assert stamps_out == sorted(stamps_out)
