"""``robot_sim``: the simulated PHANToM 1.5 and, in lockstep mode, the graph's time master.

Lockstep (default; docs/architecture.md "Time"): after start-up (enough matched subscribers on
``/joint_states``, ``/clock``, ``/robot/tip`` and a publisher on ``/effort_controller/commands``)
the node publishes, for k = 0 .. K-1 (K = round(duration * control_rate); duration 0 = forever),

    /clock = t_k,  /joint_states (t_k),  /robot/tip = p(theta_k) (t_k)

and integrates [t_k, t_{k+1}] only once the command stamped t_k has arrived, with the same
``PhantomPlant`` call sequence as the offline loop, so the trajectory is the same floats whatever
the machine's load.  Commands of the wrong length, with non-finite values, or stamped for another
step are rejected, logged (throttled) and counted; they are never integrated.  No valid command
within ``stall_timeout`` wall seconds: the node reports what it waits for and who publishes,
and exits 3.  After step K-1 it logs a summary, writes ``stats_file`` and exits 0.

Wall clock (``lockstep: false``): a timer at ``control_rate`` steps the plant with the latest
command; a command older than ``command_timeout`` (or none yet) is replaced by the watchdog
hold (gravity compensation plus joint damping), which is logged and counted.

Exit codes: 0 done (or SIGINT), 2 invalid configuration, 3 stalled graph (lockstep), 4 integration
failure.  The hot path takes the command serialized and publishes serialized messages
(``serialized_messages``): no Python message objects, no per-step logging.
"""

from __future__ import annotations

import math
import sys
import time

from geometry_msgs.msg import PointStamped
import numpy as np
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
import rclpy
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from tracking_common_pkg import topics
from tracking_common_pkg.node_main import run_node
from tracking_common_pkg.stats import NodeStats

from .core.kinematics import forward_kinematics
from .core.phantom_plant import PhantomPlant, PlantParams, watchdog_hold_torque
from .phantom_parameters import declare_phantom_parameters
from .serialized_messages import StateMessageTemplates, parse_command

NODE_NAME = 'robot_sim'
NS_PER_S = 1_000_000_000
EXIT_STALLED = 3
EXIT_INTEGRATION_FAILED = 4
#: Rejected commands of each kind logged one by one before logging every 1000th.
LOGGED_REJECTIONS = 10
#: Wall clock: most steps one tick integrates to catch up with the wall clock (0.1 s at 1 kHz).
MAX_CATCH_UP_STEPS = 100


def _float_range(low: float, high: float) -> list[FloatingPointRange]:
    return [FloatingPointRange(from_value=low, to_value=high, step=0.0)]


def _int_range(low: int, high: int) -> list[IntegerRange]:
    return [IntegerRange(from_value=low, to_value=high, step=1)]


def _vector3_parameter(name: str, value) -> np.ndarray:
    array = np.asarray(value, dtype=float).reshape(-1)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise ValueError(f"parameter '{name}' must be three finite numbers, got {list(value)}")
    return array


class RobotSim(Node):
    """The PHANToM plant on ROS topics (see the module docstring)."""

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        try:
            self._declare_parameters()
        except ParameterException as exc:
            raise ValueError(f'{NODE_NAME}: {exc}') from None
        self.plant = PhantomPlant(
            self.phantom, self.plant_params, self.initial_position, self.initial_velocity
        )
        self.total_steps = (
            int(round(self.duration * self.plant_params.control_rate)) if self.duration > 0 else 0
        )
        if self.duration > 0 and self.total_steps == 0:
            raise ValueError(
                f"{NODE_NAME}: parameter 'duration' = {self.duration!r} s is less than half a step at "
                f'{self.plant_params.control_rate:g} Hz (K = round(duration * control_rate) = 0); use 0 to run forever'
            )
        self.exit_code = 0
        #: Done when the simulation has ended (result: the exit code); ``main`` spins until then.
        self.finished = Future()
        self.stats = NodeStats(NODE_NAME)
        self.counters: dict[str, int] = {
            'rejected_wrong_length': 0,
            'rejected_nonfinite': 0,
            'rejected_past': 0,
            'rejected_future': 0,
            'rejected_not_running': 0,
            'rejected_malformed': 0,
            'unstamped_commands': 0,
            'watchdog_steps': 0,
            'watchdog_trips': 0,
            'wall_catch_up_steps': 0,
            'wall_steps_skipped': 0,
        }
        self._n_clock = self._n_joint_states = self._n_tip = self._n_commands = 0
        self._finished = False
        self._running = False
        self._stats_written = False

        self._clock_pub = self.create_publisher(Clock, topics.CLOCK, topics.STREAM_QOS)
        self._joint_pub = self.create_publisher(JointState, topics.JOINT_STATES, topics.STREAM_QOS)
        self._tip_pub = self.create_publisher(PointStamped, topics.ROBOT_TIP, topics.STREAM_QOS)
        # Raw (serialized) command subscription and state publications: the hot path builds no
        # Python message objects (serialized_messages.py; ~18 us per step less).
        self._command_sub = self.create_subscription(
            Float64MultiArray, topics.EFFORT_COMMANDS, self._on_command, topics.STREAM_QOS, raw=True
        )
        self._templates = StateMessageTemplates(topics.BASE_FRAME, topics.JOINT_NAMES)

        self._wall_start = time.monotonic()
        self._last_progress = self._wall_start
        self._latest_command: np.ndarray | None = None
        self._latest_command_time = 0.0
        self._holding = False
        self._wall_origin: float | None = None
        self._wall_origin_ns = 0
        if self.lockstep:
            self._housekeeping = self.create_timer(0.02, self._on_lockstep_housekeeping)
        else:
            self._running = True
            self._wall_timer = self.create_timer(1.0 / self.plant_params.control_rate, self._on_wall_tick)
        self.get_logger().info(
            f'{"lockstep" if self.lockstep else "wall-clock"} PHANToM at {self.plant_params.control_rate:g} Hz '
            f'({self.plant_params.substeps} RK4 substeps), '
            f'{f"{self.total_steps} steps ({self.duration:g} s)" if self.total_steps else "running until stopped"}, '
            f'theta0 = {self.initial_position.tolist()} rad, tip at {forward_kinematics(self.initial_position, self.phantom).tolist()} m'
        )

    # -- parameters -------------------------------------------------------------------------
    def _declare(self, name: str, default, description: str, **ranges):
        descriptor = ParameterDescriptor(description=description, read_only=True, **ranges)
        return self.declare_parameter(name, default, descriptor).value

    def _declare_parameters(self) -> None:
        self.lockstep = self._declare(
            'lockstep', True, 'Lockstep (deterministic, publishes /clock) or wall-clock mode.'
        )
        rate = self._declare(
            'control_rate',
            1000.0,
            'Control rate f [Hz]; one step lasts 1/f s.',
            floating_point_range=_float_range(1.0, 20000.0),
        )
        substeps = self._declare(
            'substeps', 2, 'RK4 substeps per control period.', integer_range=_int_range(1, 1000)
        )
        saturate = self._declare('saturate_at_peak', True, 'Clip joint torques at phantom.torque_peak [N m].')
        self.duration = self._declare(
            'duration',
            0.0,
            'Simulated duration [s]: K = round(duration * f) steps; 0 = forever.',
            floating_point_range=_float_range(0.0, 1e7),
        )
        self.initial_position = _vector3_parameter(
            'initial_position',
            self._declare(
                'initial_position',
                [0.0, 0.0, 0.0],
                'Initial joint angles theta(0) [rad], the operating point where the tip waits for the heart '
                '(default 0: the well-conditioned home pose, p(0) = 0).',
            ),
        )
        self.initial_velocity = _vector3_parameter(
            'initial_velocity',
            self._declare('initial_velocity', [0.0, 0.0, 0.0], 'Initial joint velocities [rad/s].'),
        )
        self.min_joint_state_subscribers = self._declare(
            'min_joint_state_subscribers',
            1,
            'Lockstep: matched /joint_states subscriptions to wait for.',
            integer_range=_int_range(0, 64),
        )
        self.min_clock_subscribers = self._declare(
            'min_clock_subscribers',
            0,
            'Lockstep: matched /clock subscriptions to wait for.',
            integer_range=_int_range(0, 64),
        )
        self.min_tip_subscribers = self._declare(
            'min_tip_subscribers',
            0,
            'Lockstep: matched /robot/tip subscriptions to wait for.',
            integer_range=_int_range(0, 64),
        )
        self.min_command_publishers = self._declare(
            'min_command_publishers',
            1,
            'Lockstep: publishers on /effort_controller/commands to wait for.',
            integer_range=_int_range(1, 64),
        )
        self.stall_timeout = self._declare(
            'stall_timeout',
            10.0,
            'Lockstep: wall seconds without the awaited command before exiting as stalled.',
            floating_point_range=_float_range(0.01, 1e6),
        )
        self.startup_timeout = self._declare(
            'startup_timeout',
            60.0,
            'Lockstep: wall seconds to wait for subscribers/publishers at start; 0 = forever.',
            floating_point_range=_float_range(0.0, 1e6),
        )
        self.command_timeout = self._declare(
            'command_timeout',
            0.05,
            'Wall clock: a command older than this [s] trips the watchdog hold.',
            floating_point_range=_float_range(1e-4, 1e3),
        )
        self.watchdog_damping = self._declare(
            'watchdog_damping',
            0.05,
            'Wall clock: joint damping of the watchdog hold [N m s/rad].',
            floating_point_range=_float_range(0.0, 100.0),
        )
        self.stats_file = self._declare(
            'stats_file', '', 'If set, write JSON message counters here at the end.'
        )
        if self.get_parameter('use_sim_time').value:
            raise ValueError(
                f"{NODE_NAME}: parameter 'use_sim_time' must be false: robot_sim is the time master "
                '(it publishes /clock in lockstep and runs on the wall clock otherwise)'
            )
        self.phantom = declare_phantom_parameters(self)
        try:
            self.plant_params = PlantParams(control_rate=rate, substeps=substeps, saturate_at_peak=saturate)
        except ValueError as exc:
            raise ValueError(f'{NODE_NAME}: {exc}') from None

    # -- publishing -------------------------------------------------------------------------
    def _publish_state(self, stamp_ns: int, with_clock: bool) -> None:
        sec, nanosec = divmod(stamp_ns, NS_PER_S)
        x = self.plant.state_tuple
        templates = self._templates
        if with_clock:
            self._clock_pub.publish(templates.clock(sec, nanosec))
            self._n_clock += 1
        self._joint_pub.publish(
            templates.joint_state(sec, nanosec, x[:3], x[3:], self.plant.last_applied.tolist())
        )
        self._n_joint_states += 1
        self._tip_pub.publish(templates.tip(sec, nanosec, forward_kinematics(x[:3], self.phantom).tolist()))
        self._n_tip += 1

    # -- commands ---------------------------------------------------------------------------
    def _reject(self, counter: str, why: str) -> None:
        """Count a rejected command; log the first few of each kind, then every 1000th."""
        n = self.counters[counter] = self.counters[counter] + 1
        if n <= LOGGED_REJECTIONS or n % 1000 == 0:
            more = ' (further ones logged every 1000th)' if n == LOGGED_REJECTIONS else ''
            self.get_logger().warning(
                f'{topics.EFFORT_COMMANDS}: rejected command ({why}); {counter} = {n}{more}'
            )

    def _on_command(self, raw: bytes) -> None:
        self._n_commands += 1
        try:
            tau, stamp_ns = parse_command(raw)
        except Exception as exc:  # not a Float64MultiArray: rclpy raises its own error types
            self._reject('rejected_malformed', f'cannot deserialize ({exc})')
            return
        if not self._running or self._finished:
            self._reject('rejected_not_running', 'the simulation is not stepping (start-up or finished)')
            return
        if tau.shape != (3,):
            self._reject('rejected_wrong_length', f'{tau.size} values, expected 3 joint torques')
            return
        if not (math.isfinite(tau[0]) and math.isfinite(tau[1]) and math.isfinite(tau[2])):
            self._reject('rejected_nonfinite', f'non-finite torque {tau.tolist()}')
            return
        if not self.lockstep:
            self._latest_command = tau
            self._latest_command_time = time.monotonic()
            return
        pending_ns = self.plant.time_ns
        if stamp_ns is None:
            self.counters['unstamped_commands'] += 1
        elif stamp_ns < pending_ns:
            self._reject(
                'rejected_past', f'stamped {stamp_ns} ns, before the pending step t_k = {pending_ns} ns'
            )
            return
        elif stamp_ns > pending_ns:
            self._reject(
                'rejected_future', f'stamped {stamp_ns} ns, after the pending step t_k = {pending_ns} ns'
            )
            return
        if not self._integrate(tau):
            return
        self._last_progress = time.monotonic()
        if self.total_steps and self.plant.step_index >= self.total_steps:
            self._finish()
            return
        self._publish_state(self.plant.time_ns, True)

    def _integrate(self, tau: np.ndarray) -> bool:
        try:
            self.plant.step(tau)
        except FloatingPointError as exc:
            self.get_logger().fatal(f'{exc}; stopping')
            self._finish(EXIT_INTEGRATION_FAILED)
            return False
        return True

    # -- lockstep start-up and stall detection ----------------------------------------------
    def _startup_missing(self) -> list[str]:
        missing = []
        for topic, pub, need in (
            (topics.JOINT_STATES, self._joint_pub, self.min_joint_state_subscribers),
            (topics.CLOCK, self._clock_pub, self.min_clock_subscribers),
            (topics.ROBOT_TIP, self._tip_pub, self.min_tip_subscribers),
        ):
            have = pub.get_subscription_count()
            if have < need:
                missing.append(f'{need} matched subscription(s) on {topic} (have {have})')
        # Matched to our subscription (stricter than count_publishers, which only sees the graph):
        # the first command cannot be lost to a late match.
        have = self._command_sub.get_publisher_count()
        if have < self.min_command_publishers:
            missing.append(
                f'{self.min_command_publishers} matched publisher(s) on {topics.EFFORT_COMMANDS} (have {have})'
            )
        return missing

    def _endpoints(self, topic: str, publishers: bool) -> str:
        infos = (
            self.get_publishers_info_by_topic(topic)
            if publishers
            else self.get_subscriptions_info_by_topic(topic)
        )
        names = sorted(f'{i.node_namespace.rstrip("/")}/{i.node_name}' for i in infos)
        return '[' + ', '.join(names) + ']' if names else 'none'

    def _on_lockstep_housekeeping(self) -> None:
        if self._finished:
            return
        now = time.monotonic()
        if not self._running:
            missing = self._startup_missing()
            if not missing:
                self._running = True
                self._wall_start = self._last_progress = now
                self.get_logger().info('graph ready: stepping')
                self._publish_state(self.plant.time_ns, True)
            elif self.startup_timeout > 0.0 and now - self._wall_start > self.startup_timeout:
                self.get_logger().fatal(
                    f'stalled at start-up after {self.startup_timeout:g} s: waiting for {"; ".join(missing)}; '
                    f'publishers on {topics.EFFORT_COMMANDS}: {self._endpoints(topics.EFFORT_COMMANDS, True)}; '
                    f'subscribers on {topics.JOINT_STATES}: {self._endpoints(topics.JOINT_STATES, False)}'
                )
                self._finish(EXIT_STALLED)
            return
        if now - self._last_progress > self.stall_timeout:
            k = self.plant.step_index
            self.get_logger().fatal(
                f'stalled at step {k} (t_k = {self.plant.time_ns} ns): no valid command stamped t_k on '
                f'{topics.EFFORT_COMMANDS} for {now - self._last_progress:.3g} s (stall_timeout {self.stall_timeout:g} s); '
                f'publishers on {topics.EFFORT_COMMANDS}: {self._endpoints(topics.EFFORT_COMMANDS, True)}; '
                f'subscribers on {topics.JOINT_STATES}: {self._endpoints(topics.JOINT_STATES, False)}, '
                f'on {topics.CLOCK}: {self._endpoints(topics.CLOCK, False)}; '
                f'commands received {self._n_commands}, rejected {self._rejected_total()}'
            )
            self._finish(EXIT_STALLED)

    # -- wall clock -------------------------------------------------------------------------
    def _on_wall_tick(self) -> None:
        """Keep the plant's time locked to the wall clock, in fixed steps of dt.

        A tick integrates every step whose start time the wall clock has passed (normally one;
        several after the process was starved, at most ``MAX_CATCH_UP_STEPS``), each with the
        command held at that moment, and publishes each step's state stamped with the plant's
        own time on the wall clock. So stamps and physics agree even when ticks come late, as
        for a real robot, which keeps moving while its computer stalls.
        """
        if self._finished:
            return
        now = time.monotonic()
        if self._wall_origin is None:
            self._wall_origin = now
            self._wall_origin_ns = self.get_clock().now().nanoseconds - self.plant.time_ns
        behind = int((now - self._wall_origin) * self.plant_params.control_rate) + 1 - self.plant.step_index
        if behind > MAX_CATCH_UP_STEPS:
            # Starved for longer than we replay: drop the excess wall time, say so by the counter.
            skipped = behind - MAX_CATCH_UP_STEPS
            self.counters['wall_steps_skipped'] += skipped
            self._wall_origin += skipped / self.plant_params.control_rate
            self._wall_origin_ns += round(skipped * NS_PER_S / self.plant_params.control_rate)
            behind = MAX_CATCH_UP_STEPS
        if behind > 1:
            self.counters['wall_catch_up_steps'] += behind - 1
        for _ in range(behind):
            if not self._integrate(self._wall_torque(now)):
                return
            self._publish_state(self._wall_origin_ns + self.plant.time_ns, False)
            if self.total_steps and self.plant.step_index >= self.total_steps:
                self._finish()
                return

    def _wall_torque(self, now: float) -> np.ndarray:
        """The latest command, or the watchdog's hold when it is missing or stale."""
        tau = self._latest_command
        if tau is not None and now - self._latest_command_time <= self.command_timeout:
            if self._holding:
                self._holding = False
                self.get_logger().info(
                    f'watchdog: commands on {topics.EFFORT_COMMANDS} resumed after '
                    f'{self.counters["watchdog_steps"]} held step(s) in total'
                )
            return tau
        if not self._holding:
            self._holding = True
            if tau is None:
                self.get_logger().warning(
                    f'watchdog: no command on {topics.EFFORT_COMMANDS} yet: holding with gravity compensation'
                )
            else:
                self.counters['watchdog_trips'] += 1
                self.get_logger().warning(
                    f'watchdog: last command on {topics.EFFORT_COMMANDS} is {now - self._latest_command_time:.3f} s '
                    f'old (command_timeout {self.command_timeout:g} s): holding with gravity compensation '
                    f'(watchdog_trips = {self.counters["watchdog_trips"]})'
                )
        self.counters['watchdog_steps'] += 1
        theta, dtheta = self.plant.state
        return watchdog_hold_torque(theta, dtheta, self.phantom, self.watchdog_damping)

    # -- end --------------------------------------------------------------------------------
    def _rejected_total(self) -> int:
        return sum(v for k, v in self.counters.items() if k.startswith('rejected_'))

    def all_counters(self) -> dict[str, int]:
        return {**{f'plant_{k}': v for k, v in self.plant.counters.items()}, **self.counters}

    def _write_stats(self) -> None:
        if self._stats_written:
            return
        self._stats_written = True
        self.stats.published.update(
            {
                topics.CLOCK: self._n_clock,
                topics.JOINT_STATES: self._n_joint_states,
                topics.ROBOT_TIP: self._n_tip,
            }
        )
        self.stats.received[topics.EFFORT_COMMANDS] = self._n_commands
        if self.stats_file:
            try:
                self.stats.write(self.stats_file, self.all_counters())
            except OSError as exc:
                self.get_logger().error(f"cannot write stats_file '{self.stats_file}': {exc}")

    def _finish(self, exit_code: int = 0) -> None:
        if self._finished:
            return
        self._finished = True
        self.exit_code = exit_code
        wall = time.monotonic() - self._wall_start
        sim = self.plant.step_index * self.plant.dt
        summary = (
            f'{self.plant.step_index} steps ({sim:.6g} s simulated) in {wall:.3f} s wall '
            f'(real-time factor {sim / wall if wall > 0 else math.inf:.3g}); published /clock {self._n_clock}, '
            f'/joint_states {self._n_joint_states}, /robot/tip {self._n_tip}; received commands {self._n_commands}; '
            f'counters {self.all_counters()}'
        )
        self._write_stats()
        # Added by the bringup (issue 6): let every subscriber -- the recorder too -- acknowledge
        # the last step before the writers go, or a lagging reader loses it (seen: 29999 of 30000).
        for pub in (self._clock_pub, self._joint_pub, self._tip_pub):
            pub.wait_for_all_acked(rclpy.duration.Duration(seconds=2.0))
        if exit_code == 0:
            self.get_logger().info(f'done: {summary}')
        else:
            self.get_logger().error(f'exiting with code {exit_code}: {summary}')
        self.finished.set_result(exit_code)

    def destroy_node(self) -> None:
        if not self.finished.done():
            print(f'[{NODE_NAME}] interrupted at step {self.plant.step_index}', file=sys.stderr)
        self._write_stats()
        super().destroy_node()


def main(args=None) -> int:
    return run_node(RobotSim, args)


if __name__ == '__main__':
    raise SystemExit(main())
