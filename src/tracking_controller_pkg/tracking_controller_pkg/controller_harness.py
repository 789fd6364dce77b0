"""Test harness for controller nodes (TrackingControllerNode subclasses): close the loop in lockstep.

``run_node_in_lockstep`` plays robot and heart source against a real controller process over DDS:
it publishes the heart samples, the end-of-data marker and the estimates, then steps a
``PhantomPlant`` on the commands the node answers, one joint state at a time.
``run_core_in_lockstep`` runs the controller core alone in the project's lockstep loop
(``core.lockstep_loop.run_lockstep``: the same ``ControllerInputSync``, the same plant), so the two
command sequences must be equal to the bit.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import time

import numpy as np

from robot_sim_pkg.core.phantom_model import PhantomParams
from robot_sim_pkg.core.phantom_plant import PhantomPlant, PlantParams
from tracking_common_pkg import topics
from tracking_common_pkg.conversions import command_from_msg, estimate_to_msg, ns_to_time, point_msg
from tracking_common_pkg.core.timing import step_stamp_ns
from tracking_common_pkg.core.types import FrequencyEstimate

from .core.controller_protocol import TrackingController
from .core.lockstep_loop import LoopConfig, LoopResult, ScriptedEstimates, run_lockstep

#: The plant the harness integrates (the node tests' robot).
HARNESS_SUBSTEPS = 4


def scripted_heart(duration_s: float, rate_hz: float = 257.0) -> tuple[np.ndarray, np.ndarray]:
    """A few-millimetre cardiac-plus-respiratory POI motion: stamps_ns (n,), positions (n, 3) [m]."""
    stamps = np.round(np.arange(int(duration_s * rate_hz) + 1) * 1e9 / rate_hz).astype(np.int64)
    t = stamps * 1e-9
    positions = np.column_stack(
        [
            3e-3 * np.sin(12.591 * t),
            2e-3 * np.sin(12.591 * t + 1.0) + 1e-3 * np.sin(2.146 * t),
            1.5e-3 * np.sin(25.182 * t + 0.3),
        ]
    )
    return stamps, positions


def harness_plant(rate: float) -> PhantomPlant:
    """The robot both runs close the loop with: the default PHANToM, ``HARNESS_SUBSTEPS`` RK4 substeps."""
    return PhantomPlant(PhantomParams(), PlantParams(control_rate=rate, substeps=HARNESS_SUBSTEPS))


def run_core_in_lockstep(
    controller: TrackingController,
    stamps_ns: np.ndarray,
    positions: np.ndarray,
    estimates: Sequence[FrequencyEstimate],
    rate: float,
    n_steps: int,
) -> np.ndarray:
    """The commands (n_steps, 3) of ``controller`` in ``run_lockstep`` on the harness plant, fed what
    ``run_node_in_lockstep`` publishes (these samples, end of data, these estimates)."""
    return core_loop_in_lockstep(controller, stamps_ns, positions, estimates, rate, n_steps).tau


def core_loop_in_lockstep(
    controller: TrackingController,
    stamps_ns: np.ndarray,
    positions: np.ndarray,
    estimates: Sequence[FrequencyEstimate],
    rate: float,
    n_steps: int,
) -> LoopResult:
    """``run_core_in_lockstep``'s whole ``LoopResult`` (states, commands, references)."""
    return run_lockstep(
        stamps_ns,
        positions,
        controller,
        harness_plant(rate),
        ScriptedEstimates(tuple(estimates)),
        LoopConfig(control_rate=rate, duration_s=n_steps / rate),
        PhantomParams(),
    )


def expected_tracking_errors(
    result: LoopResult, phantom: PhantomParams | None = None
) -> dict[int, np.ndarray]:
    """The /tracking/error a controller node publishes for ``result``'s steps, by stamp [ns]:
    p(theta_k) - reference_k [m] where the reference is finite (the node publishes none otherwise)."""
    from robot_sim_pkg.core.kinematics import forward_kinematics

    robot = PhantomParams() if phantom is None else phantom  # the nodes' default robot model
    return {
        int(stamp): forward_kinematics(theta, robot) - reference
        for stamp, theta, reference in zip(result.stamps_ns, result.theta, result.reference, strict=True)
        if np.all(np.isfinite(reference))
    }


def assert_errors_equal(errors: list, result: LoopResult) -> None:
    """The node's /tracking/error messages (``errors``) are the core's p(theta_k) - reference_k of
    ``result`` (``expected_tracking_errors``), step by step, to 1e-15 m."""
    got, expected = published_errors(errors), expected_tracking_errors(result)
    assert sorted(got) == sorted(expected), (len(got), len(expected))
    for stamp, error in expected.items():
        np.testing.assert_allclose(got[stamp], error, atol=1e-15, rtol=0.0, err_msg=f'step {stamp} ns')


def published_errors(errors: list) -> dict[int, np.ndarray]:
    """The /tracking/error messages ``run_node_in_lockstep`` received, by stamp [ns]."""
    return {
        int(e.header.stamp.sec) * 1_000_000_000 + int(e.header.stamp.nanosec): np.array(
            [e.vector.x, e.vector.y, e.vector.z]
        )
        for e in errors
    }


@dataclass
class NodeRun:
    """What the node answered: ``commands`` (n_steps, 3) and the /tracking/error messages."""

    commands: np.ndarray
    errors: list


def run_node_in_lockstep(
    proc,
    stamps_ns: np.ndarray,
    positions: np.ndarray,
    estimates: Sequence[FrequencyEstimate],
    rate: float,
    n_steps: int,
    *,
    match_timeout_s: float = 30.0,
    step_timeout_s: float = 10.0,
) -> NodeRun:
    """Close the loop with the controller process ``proc`` (a ``ManagedProcess``) over DDS."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped, Vector3Stamped
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray, Header

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('controller_test_harness', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        commands, errors = {}, []

        def on_command(msg):
            tau, stamp_ns = command_from_msg(msg)
            commands[stamp_ns] = tau

        node.create_subscription(Float64MultiArray, topics.EFFORT_COMMANDS, on_command, topics.STREAM_QOS)
        node.create_subscription(Vector3Stamped, topics.TRACKING_ERROR, errors.append, topics.STREAM_QOS)
        joint_pub = node.create_publisher(JointState, topics.JOINT_STATES, topics.STREAM_QOS)
        poi_pub = node.create_publisher(PointStamped, topics.HEART_POI, topics.STREAM_QOS)
        eod_pub = node.create_publisher(Header, topics.HEART_END_OF_DATA, topics.MARKER_QOS)
        freq_pub = node.create_publisher(DiagnosticArray, topics.HEART_FREQUENCIES, topics.LATCHED_QOS)

        deadline = time.monotonic() + match_timeout_s
        while not (
            joint_pub.get_subscription_count()
            and poi_pub.get_subscription_count()
            and freq_pub.get_subscription_count()
            and node.count_publishers(topics.EFFORT_COMMANDS)
        ):
            assert proc.poll() is None, proc.log_tail()
            assert time.monotonic() < deadline, 'the controller never matched\n' + proc.log_tail()
            executor.spin_once(timeout_sec=0.05)
        for s, p in zip(stamps_ns, positions, strict=True):
            poi_pub.publish(point_msg(int(s), p))
        eod_pub.publish(Header(stamp=ns_to_time(int(stamps_ns[-1])), frame_id='test'))
        for estimate in estimates:
            freq_pub.publish(estimate_to_msg(estimate))

        plant = harness_plant(rate)
        sent = []
        msg = JointState()
        msg.name = list(topics.JOINT_NAMES)
        for k in range(n_steps):
            t_ns = step_stamp_ns(k, rate)
            theta, dtheta = plant.state
            msg.header.stamp = ns_to_time(t_ns)
            msg.position = list(map(float, theta))
            msg.velocity = list(map(float, dtheta))
            msg.effort = [0.0] * 3
            joint_pub.publish(msg)
            step_deadline = time.monotonic() + step_timeout_s
            while t_ns not in commands:
                assert time.monotonic() < step_deadline, f'no command for step {k}\n' + proc.log_tail()
                executor.spin_once(timeout_sec=0.01)
            sent.append(commands[t_ns])
            plant.step(commands[t_ns])
        end = time.monotonic() + 2.0
        while len(errors) < n_steps and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    return NodeRun(np.array(sent), errors)
