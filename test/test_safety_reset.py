"""/safety/reset over DDS (std_srvs/Trigger on robot_sim): refused while the fault persists,
accepted once latched, and tracking resumes.

One 2.5 s lockstep run of the real graph (``GraphRunner``, computed-torque PD) on bags/short_heart
with the heart samples removed from 0.5 s to 1.3 s (``fault_data`` dropout), robot_sim's
``safety.healthy_time`` 0.3 s, resumption latched (the default). This test is a ROS node on the
run's domain: it reads /diagnostics and calls the service.

1. heart_data_stopped at about 0.7 s: the test pauses the graph (SIGSTOP to the controller, so
   robot_sim waits for its command: lockstep time stands still while the data is still missing)
   and calls the reset: refused, the reason naming the safe state and its cause;
2. the graph goes on; the data returns at 1.3 s, the PD's commands pass for 0.3 s: ``latched``;
   the reset is accepted and /diagnostics says ``tracking`` again.

Then, read from the bag and robot_sim's stats: the state sequence tracking -> safe_state ->
latched -> tracking; one refused and one accepted reset; from 0.1 s after the reset the applied
torque is the controller's command bit for bit; the run exits 6 naming heart_data_stopped.
"""

from __future__ import annotations

from dataclasses import replace
import os
from pathlib import Path
import signal
import threading
import time

import numpy as np
import pytest

from heart_tracking_bringup.experiment import load_preset
from heart_tracking_bringup.fault_data import DataFault, write_fault_bag
from heart_tracking_bringup.run_bag import read_run_bag
from heart_tracking_bringup.runner import EXIT_SAFETY, GraphRunner
from tracking_common_pkg import topics
from tracking_common_pkg.stats import read_stats

pytestmark = pytest.mark.ros

WORKSPACE = Path(__file__).resolve().parents[1]
CONTROLLER = 'computed_torque_pd'
DATA_BACK_S = 1.3


class ResetClient:
    """A node on the run's domain: the latest supervisor state from /diagnostics, and the reset."""

    def __init__(self) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from std_srvs.srv import Trigger

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('safety_reset_test', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.states: list[tuple[float, str, str]] = []  # (stamp [s], state, cause)
        self.node.create_subscription(
            DiagnosticArray, topics.DIAGNOSTICS, self._on_diagnostics, topics.STREAM_QOS
        )
        self.client = self.node.create_client(Trigger, topics.SAFETY_RESET)
        self._trigger = Trigger

    def _on_diagnostics(self, msg) -> None:
        for status in msg.status:
            if status.name == 'safety_supervisor':
                cause = {kv.key: kv.value for kv in status.values}.get('cause', '')
                t = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                self.states.append((t, status.message, cause))

    def wait_for(self, state: str, timeout_s: float = 90.0) -> tuple[float, str, str]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
            if self.states and self.states[-1][1] == state:
                return self.states[-1]
        raise AssertionError(f'no /diagnostics state {state!r} within {timeout_s} s: {self.states[-5:]}')

    def reset(self, timeout_s: float = 30.0):
        assert self.client.wait_for_service(timeout_sec=timeout_s), 'no /safety/reset service'
        future = self.client.call_async(self._trigger.Request())
        deadline = time.monotonic() + timeout_s
        while not future.done():
            assert time.monotonic() < deadline, 'the reset was not answered'
            self.executor.spin_once(timeout_sec=0.05)
        return future.result()

    def settle(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        import rclpy

        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def test_reset_is_refused_while_the_fault_persists_then_resumes_tracking(ros_env, tmp_path):
    bag = write_fault_bag(
        WORKSPACE / 'bags' / 'short_heart', [DataFault('dropout', 0.5, DATA_BACK_S - 0.5)], tmp_path / 'heart'
    )
    exp = replace(
        load_preset('short'),
        bag=bag,
        controller=CONTROLLER,
        duration=2.5,
        # robot_sim starts once this test's /diagnostics subscription matched too (recorder + test)
        parameters={'robot_sim': {'safety.healthy_time': 0.3, 'min_diagnostics_subscribers': 2}},
    )
    runner = GraphRunner(exp, tmp_path / 'run', domain_id=int(ros_env['ROS_DOMAIN_ID']))
    outcome = {}
    thread = threading.Thread(target=lambda: outcome.setdefault('result', runner.run()), daemon=True)
    thread.start()
    client = ResetClient()  # before the graph: it gates robot_sim's start
    try:
        t_safe, _, cause = client.wait_for('safe_state')
        assert cause == 'heart_data_stopped' and 0.6 < t_safe < 0.8, (t_safe, cause)
        controller = next(p for p in runner.group.processes if p.name == CONTROLLER)
        os.killpg(controller.pid, signal.SIGSTOP)  # lockstep stands still: the data is still missing
        try:
            client.settle(0.5)
            assert client.states[-1][0] < DATA_BACK_S and client.states[-1][1] == 'safe_state'
            refused = client.reset()
        finally:
            os.killpg(controller.pid, signal.SIGCONT)
        assert refused.success is False
        assert 'still in safe_state (heart_data_stopped)' in refused.message, refused.message
        t_latched, _, _ = client.wait_for('latched')
        assert DATA_BACK_S + 0.3 <= t_latched < 2.3, t_latched
        accepted = client.reset()
        assert accepted.success is True and accepted.message == 'reset: tracking again'
        t_reset, _, _ = client.wait_for('tracking')
        assert t_reset >= t_latched
    finally:
        thread.join(timeout=120.0)
        client.close()
    result = outcome['result']
    assert result.exit_code == EXIT_SAFETY, result.message
    assert 'heart_data_stopped' in result.message
    counters = read_stats(tmp_path / 'run' / 'stats' / 'robot_sim.json')['counters']
    assert counters['safety_refused_resets'] == 1 and counters['safety_resets'] == 1
    assert counters['safety_events'] == 1 and counters['safety_cause_heart_data_stopped'] == 1
    # the bag: the state sequence, and the controller back in charge after the reset
    record = read_run_bag(result.bag)
    changes = [s for s, prev in zip(record.safety_state, ['', *record.safety_state]) if s != prev]
    assert changes == ['tracking', 'safe_state', 'latched', 'tracking'], changes
    joint_ns = np.round(record.joint_t * 1e9).astype(np.int64)
    command_ns = np.round(record.command_t * 1e9).astype(np.int64)
    step_ns = 1_000_000
    after = command_ns[(command_ns >= round((t_reset + 0.1) * 1e9)) & (command_ns + step_ns <= joint_ns[-1])]
    assert after.size >= 100, after.size
    applied = record.effort[np.searchsorted(joint_ns, after + step_ns)]  # effort at t_k+1
    commanded = record.tau[np.searchsorted(command_ns, after)]
    np.testing.assert_array_equal(applied, commanded)
