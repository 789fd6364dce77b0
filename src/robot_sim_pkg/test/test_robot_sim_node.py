"""robot_sim as a real process over DDS (loopback, leased domain), driven by a scripted commander.

* Lockstep: the published trajectory (/joint_states position, velocity, effort; /robot/tip;
  /clock) equals an offline ``PhantomPlant`` fed the same torques EXACTLY (float equality), at
  1 kHz and at 257 Hz; bad commands (wrong length, NaN, inf, stamped in the past or future)
  are rejected, counted and never integrated.
* A silent commander: the stall is reported by name and the process exits 3.
* An indefinite inertia parameter set: a clear message naming ``phantom.inertia``, exit 2.
* Wall clock: the stale-command watchdog engages, says so, and applies the gravity-compensated
  damped hold, recomputed here exactly from the published states.
"""

from __future__ import annotations

from collections.abc import Callable
import json
import math
from pathlib import Path
import time

from geometry_msgs.msg import PointStamped
import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from robot_sim_pkg.core.kinematics import forward_kinematics
from robot_sim_pkg.core.phantom_model import PhantomParams
from robot_sim_pkg.core.phantom_plant import PhantomPlant, PlantParams, watchdog_hold_torque
from tracking_common_pkg import topics
from tracking_common_pkg.conversions import command_to_msg, time_to_ns
from tracking_common_pkg.core.timing import step_stamp_ns
from tracking_common_pkg.testing import assert_config_error

pytestmark = pytest.mark.ros

CONFIG = Path(__file__).resolve().parents[3] / 'config'
PHANTOM = PhantomParams()

#: script(k, stamp_ns) -> the messages to publish in answer to /joint_states number k.
Script = Callable[[int, int], list[Float64MultiArray]]


class ScriptedCommander:
    """An rclpy node in the test process: records what robot_sim publishes, answers by script."""

    def __init__(self, script: Script | None) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context, args=[])
        self.node = rclpy.create_node('scripted_commander', context=self.context)
        self.script = script
        self.joint_states: list[tuple[int, tuple, tuple, tuple, tuple]] = []
        self.tips: list[tuple[int, tuple[float, float, float]]] = []
        self.clocks: list[int] = []
        self.wall_received: list[float] = []
        self.answering = True
        self._pub = self.node.create_publisher(Float64MultiArray, topics.EFFORT_COMMANDS, topics.STREAM_QOS)
        self.node.create_subscription(
            JointState, topics.JOINT_STATES, self._on_joint_state, topics.STREAM_QOS
        )
        self.node.create_subscription(PointStamped, topics.ROBOT_TIP, self._on_tip, topics.STREAM_QOS)
        self.node.create_subscription(Clock, topics.CLOCK, self._on_clock, topics.STREAM_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def _on_joint_state(self, msg: JointState) -> None:
        stamp = time_to_ns(msg.header.stamp)
        k = len(self.joint_states)
        self.joint_states.append(
            (stamp, tuple(msg.name), tuple(msg.position), tuple(msg.velocity), tuple(msg.effort))
        )
        self.wall_received.append(time.monotonic())
        if self.script is not None and self.answering:
            for command in self.script(k, stamp):
                self._pub.publish(command)

    def _on_tip(self, msg: PointStamped) -> None:
        self.tips.append((time_to_ns(msg.header.stamp), (msg.point.x, msg.point.y, msg.point.z)))

    def _on_clock(self, msg: Clock) -> None:
        self.clocks.append(time_to_ns(msg.clock))

    def spin_until_exit(self, proc, timeout: float, on_tick: Callable[[], None] | None = None) -> int:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)
            if on_tick is not None:
                on_tick()
            code = proc.poll()
            if code is not None:
                self.drain()
                return code
        raise AssertionError(f'robot_sim did not exit within {timeout} s; log:\n{proc.log_tail()}')

    def received(self) -> int:
        return len(self.joint_states) + len(self.tips) + len(self.clocks)

    def drain(self, quiet_s: float = 1.0, timeout: float = 60.0) -> None:
        """Take what is still queued (robot_sim waited for our acknowledgement, so it is in our
        reader's history, however far this process lagged under load) until nothing arrived for
        ``quiet_s``."""
        deadline = time.monotonic() + timeout
        last, since = self.received(), time.monotonic()
        while time.monotonic() < deadline and time.monotonic() - since < quiet_s:
            self.executor.spin_once(timeout_sec=0.01)
            if self.received() != last:
                last, since = self.received(), time.monotonic()

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture
def commander_factory():
    made: list[ScriptedCommander] = []

    def make(script: Script | None) -> ScriptedCommander:
        made.append(ScriptedCommander(script))
        return made[-1]

    yield make
    for commander in made:
        commander.close()


def _start_robot_sim(ros_processes, tmp_path, **params):
    stats = tmp_path / 'robot_sim_stats.json'
    params.setdefault('stats_file', str(stats))
    params.setdefault('safety.enabled', False)  # no heart source here: the plant alone
    # The commander reads /clock and /robot/tip too: wait for its match on each, or the first
    # step's message on a late-matched topic is lost on a loaded machine (seen: /clock from step 1).
    params.setdefault('min_clock_subscribers', 1)
    params.setdefault('min_tip_subscribers', 1)
    proc = ros_processes.start_node(
        'robot_sim_pkg',
        'robot_sim',
        params=params,
        params_files=[CONFIG / 'robot_sim.yaml', CONFIG / 'phantom.yaml'],  # own file first: -p then wins
    )
    return proc, stats


def _check_against_offline(
    commander: ScriptedCommander, torques: np.ndarray, rate: float, substeps: int
) -> PhantomPlant:
    """Every published value equals the offline plant's, as floats (no tolerance)."""
    n_steps = torques.shape[0]
    assert len(commander.joint_states) == n_steps
    assert len(commander.tips) == n_steps
    assert commander.clocks == [step_stamp_ns(k, rate) for k in range(n_steps)]
    plant = PhantomPlant(PHANTOM, PlantParams(control_rate=rate, substeps=substeps))
    for k in range(n_steps):
        stamp, names, position, velocity, effort = commander.joint_states[k]
        assert stamp == step_stamp_ns(k, rate)
        assert names == topics.JOINT_NAMES
        state = plant.state_tuple
        assert position == state[:3], k
        assert velocity == state[3:], k
        assert effort == tuple(plant.last_applied.tolist()), k
        tip_stamp, tip = commander.tips[k]
        assert tip_stamp == stamp
        assert tip == tuple(forward_kinematics(state[:3], PHANTOM).tolist()), k
        plant.step(torques[k])
    return plant


@pytest.mark.parametrize(('rate', 'duration'), [(1000.0, 0.4), (257.0, 0.5)])
def test_lockstep_trajectory_equals_offline_plant_exactly(
    ros_processes, tmp_path, commander_factory, rate, duration
):
    n_steps = int(round(duration * rate))
    rng = np.random.default_rng(2024)
    # Large enough to saturate at times (peak 1.72 / 1.44 / 1.44 N m) and to move the arm.
    torques = rng.uniform(-0.2, 0.2, size=(n_steps, 3)) + np.array([0.0, 0.0162, 0.0])
    torques[::37] *= 12.0
    commander = commander_factory(lambda k, stamp: [command_to_msg(torques[k], stamp)])
    proc, stats_path = _start_robot_sim(
        ros_processes,
        tmp_path,
        control_rate=rate,
        duration=duration,
        min_clock_subscribers=1,
        min_tip_subscribers=1,
    )
    code = commander.spin_until_exit(proc, timeout=60.0)
    assert code == 0, proc.log_tail()
    plant = _check_against_offline(commander, torques, rate, substeps=2)
    assert plant.counters['saturated_steps'] > 0
    stats = json.loads(stats_path.read_text())
    assert stats['node'] == 'robot_sim'
    assert stats['published'] == {
        topics.CLOCK: n_steps,
        topics.JOINT_STATES: n_steps,
        topics.ROBOT_TIP: n_steps,
    }
    assert stats['received'] == {topics.EFFORT_COMMANDS: n_steps}
    assert stats['counters']['plant_saturated_steps'] == plant.counters['saturated_steps']
    assert stats['counters']['plant_steps'] == n_steps
    assert 'done: ' in proc.log_tail()


def test_lockstep_rejects_bad_commands_and_never_integrates_them(ros_processes, tmp_path, commander_factory):
    rate, duration = 257.0, 0.2
    n_steps = int(round(duration * rate))
    rng = np.random.default_rng(7)
    torques = rng.uniform(-0.1, 0.1, size=(n_steps, 3))

    def wrong_length(stamp):
        msg = command_to_msg([0.1, 0.2, 0.3], stamp)
        msg.data = [0.1, 0.2]
        return msg

    bad_by_step = {
        3: lambda k, t: [wrong_length(t)],
        5: lambda k, t: [command_to_msg([0.0, math.nan, 0.0], t)],
        7: lambda k, t: [command_to_msg([math.inf, 0.0, 0.0], t)],
        9: lambda k, t: [command_to_msg([0.5, 0.5, 0.5], step_stamp_ns(k - 1, rate))],
        11: lambda k, t: [command_to_msg([0.5, 0.5, 0.5], step_stamp_ns(k + 1, rate))],
        13: lambda k, t: [command_to_msg([0.5, 0.5, 0.5], t + 1)],
    }
    unstamped_step = 20

    def script(k, stamp):
        messages = bad_by_step[k](k, stamp) if k in bad_by_step else []
        if k == unstamped_step:  # accepted as the answer to the pending step, and counted
            msg = command_to_msg(torques[k], None)
            msg.layout.dim = [MultiArrayDimension(label='effort', size=3, stride=3)]
            return [*messages, msg]
        return [*messages, command_to_msg(torques[k], stamp)]

    commander = commander_factory(script)
    proc, stats_path = _start_robot_sim(ros_processes, tmp_path, control_rate=rate, duration=duration)
    code = commander.spin_until_exit(proc, timeout=60.0)
    assert code == 0, proc.log_tail()
    _check_against_offline(commander, torques, rate, substeps=2)
    counters = json.loads(stats_path.read_text())['counters']
    assert counters['rejected_wrong_length'] == 1
    assert counters['rejected_nonfinite'] == 2
    assert counters['rejected_past'] == 1
    assert counters['rejected_future'] == 2
    assert counters['unstamped_commands'] == 1
    assert counters['plant_rejected_torques'] == 0
    log = proc.log_path.read_text()
    assert 'rejected command (2 values, expected 3 joint torques)' in log
    assert 'non-finite torque' in log
    assert f'before the pending step t_k = {step_stamp_ns(9, rate)} ns' in log
    assert f'after the pending step t_k = {step_stamp_ns(11, rate)} ns' in log


def test_stalled_graph_is_reported_by_name_and_exits_nonzero(ros_processes, tmp_path, commander_factory):
    commander = commander_factory(
        lambda k, stamp: [command_to_msg([0.0, 0.0162, 0.0], stamp)] if k < 5 else []
    )
    proc, _ = _start_robot_sim(ros_processes, tmp_path, duration=1.0, stall_timeout=1.0)
    code = commander.spin_until_exit(proc, timeout=30.0)
    assert code == 3
    log = proc.log_path.read_text()
    assert 'stalled at step 5 (t_k = 5000000 ns)' in log
    assert f'no valid command stamped t_k on {topics.EFFORT_COMMANDS}' in log
    assert f'publishers on {topics.EFFORT_COMMANDS}: [/scripted_commander]' in log
    assert len(commander.joint_states) == 6


def test_startup_stall_names_the_missing_subscribers(ros_processes, tmp_path, commander_factory):
    commander = commander_factory(None)
    proc, _ = _start_robot_sim(
        ros_processes, tmp_path, duration=1.0, startup_timeout=6.0, min_joint_state_subscribers=2
    )
    code = commander.spin_until_exit(proc, timeout=30.0)
    assert code == 3
    log = proc.log_path.read_text()
    assert (
        f'stalled at start-up after 6 s: waiting for 2 matched subscription(s) on {topics.JOINT_STATES} (have 1)'
        in log
    )
    assert commander.joint_states == []


def test_indefinite_inertia_parameter_set_exits_with_a_clear_message(ros_processes, tmp_path):
    proc, _ = _start_robot_sim(
        ros_processes, tmp_path, **{'phantom.inertia': [28e-4, 11e-4, -4e-4, 0.01, 24e-4, 9e-4]}
    )
    assert_config_error(
        proc, 'robot_sim', "node robot_sim: parameter 'phantom.inertia' is invalid", 'indefinite'
    )


@pytest.mark.parametrize(
    ('params', 'message'),
    [
        ({'use_sim_time': True}, "parameter 'use_sim_time' must be false"),
        ({'initial_position': [0.0, float('nan'), 0.0]}, "parameter 'initial_position' must be three finite"),
        ({'control_rate': 'fast'}, 'control_rate'),
        ({'control_rate': 0.5}, 'control_rate'),
        ({'phantom.gravity_form': 'upside_down'}, "parameter 'phantom.gravity_form' is invalid"),
        ({'duration': 1e-4}, "parameter 'duration' = 0.0001 s is less than half a step"),
    ],
    ids=['use_sim_time', 'nan_initial_position', 'rate_type', 'rate_range', 'gravity_form', 'zero_steps'],
)
def test_bad_configuration_exits_2_naming_the_parameter(ros_processes, tmp_path, params, message):
    proc, _ = _start_robot_sim(ros_processes, tmp_path, **params)
    assert_config_error(proc, 'robot_sim', message, f"'{next(iter(params))}'")


def test_wall_clock_watchdog_holds_with_gravity_compensation(ros_processes, tmp_path, commander_factory):
    command = np.array([0.0, 0.0162 + 0.05, 0.03])  # pushes joints 2 and 3
    state = {'first': None, 'seen': 0, 'commanded': 0}

    def script(k, stamp):
        return [command_to_msg(command, stamp)]

    commander = commander_factory(script)
    # Wall clock has no start-up gate: 5 s of ticks leave room for DDS discovery on a loaded machine
    # (seen: over 2 s) before the commander's commands and the hold that follows.
    proc, stats_path = _start_robot_sim(
        ros_processes, tmp_path, lockstep=False, duration=5.0, command_timeout=0.05, watchdog_damping=0.05
    )

    def stop_after_a_while():
        # Answer until 100 states show the command applied, 1.5 s at most: on a loaded machine most
        # answers can come later than command_timeout (seen: 27 applied in 0.5 s of answering).
        states = commander.joint_states
        state['commanded'] += sum(np.array_equal(s[4], command) for s in states[state['seen'] :])
        state['seen'] = len(states)
        if commander.wall_received and state['first'] is None:
            state['first'] = time.monotonic()
        if state['first'] is not None and (
            state['commanded'] >= 100 or time.monotonic() - state['first'] > 1.5
        ):
            commander.answering = False

    code = commander.spin_until_exit(proc, timeout=60.0, on_tick=stop_after_a_while)
    assert code == 0, proc.log_tail()
    log = proc.log_path.read_text()
    assert 'holding with gravity compensation' in log
    counters = json.loads(stats_path.read_text())['counters']
    states = commander.joint_states
    efforts = [np.array(s[4]) for s in states]
    applied = np.array([np.array_equal(e, command) for e in efforts])
    commanded = np.flatnonzero(applied)
    assert len(commanded) >= 50, 'the commanded torque was applied'
    # After the last commanded step the watchdog takes over; each held effort is the hold torque of
    # the state published one tick before (the state it was computed from), exactly.
    last = int(commanded[-1])
    held = range(last + 2, len(states))
    assert len(held) > 200
    for j in held:
        expected = watchdog_hold_torque(np.array(states[j - 1][2]), np.array(states[j - 1][3]), PHANTOM, 0.05)
        assert np.array_equal(efforts[j], expected), j
    # The counters say what the states show: every step without a fresh command is a watchdog step
    # (those before the first command too), and each fall from commanded to held is one trip.
    assert counters['watchdog_steps'] == len(states) - len(commanded)
    assert counters['watchdog_trips'] == np.count_nonzero(applied[:-1] & ~applied[1:])
    assert np.max(np.abs(states[-1][3])) < 1e-3, 'the damped hold brought the arm to rest'


def test_wall_clock_plant_time_stays_locked_to_the_wall_clock(ros_processes, tmp_path, commander_factory):
    """Every step is integrated and published once, stamped origin + k dt exactly, even when ticks
    come late (a late tick integrates the steps the wall clock has passed: counted; wall time beyond
    MAX_CATCH_UP_STEPS is dropped, counted, and shows as a whole-step gap in the stamps)."""
    hold = watchdog_hold_torque(np.zeros(3), np.zeros(3), PHANTOM, 0.0)
    commander = commander_factory(lambda k, stamp: [command_to_msg(hold, stamp)])
    proc, stats_path = _start_robot_sim(ros_processes, tmp_path, lockstep=False, duration=3.0)
    code = commander.spin_until_exit(proc, timeout=60.0)
    assert code == 0, proc.log_tail()
    counters = json.loads(stats_path.read_text())['counters']
    assert counters['plant_steps'] == 3000
    published = json.loads(stats_path.read_text())['published']
    assert published['/joint_states'] == 3000
    # The start-up gate waited for our subscription, robot_sim for our acknowledgement of the
    # last one and the drain for our (possibly lagging) callbacks: we hold every step. Each is
    # stamped origin + k dt, plus the wall time a tick later than MAX_CATCH_UP_STEPS dropped
    # (robot_sim starved for > 0.1 s on a loaded machine: counted, whole steps, never negative).
    stamps = np.array([s[0] for s in commander.joint_states], dtype=np.int64)
    assert stamps.size == 3000, f'{stamps.size} of 3000 /joint_states received'
    diffs = np.diff(stamps)
    dropped = diffs - 1_000_000
    assert np.all(dropped >= 0) and np.all(dropped % 1_000_000 == 0), np.unique(diffs)
    assert int(dropped.sum()) == counters['wall_steps_skipped'] * 1_000_000, (
        counters['wall_steps_skipped'],
        np.unique(diffs),
    )
