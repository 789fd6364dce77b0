"""``robot_sim``: the simulated PHANToM 1.5 and, in lockstep mode, the graph's time master.

The node owns the plant (``PhantomPlant``), its publishers (/clock, /joint_states, /robot/tip)
and the command subscription; a driver decides when the plant steps:

* ``LockstepDriver`` (default; docs/architecture.md "Time"): after start-up (enough matched
  subscribers on ``/joint_states``, ``/clock``, ``/robot/tip`` and a publisher on
  ``/effort_controller/commands``) the node publishes, for k = 0 .. K-1 (K = round(duration *
  control_rate); duration 0 = forever),

      /clock = t_k,  /joint_states (t_k),  /robot/tip = p(theta_k) (t_k)

  and integrates [t_k, t_{k+1}] only once the command stamped t_k has arrived, with the same
  ``PhantomPlant`` call sequence as the offline loop, so the trajectory is the same floats
  whatever the machine's load.  No valid command within ``stall_timeout`` wall seconds: the node
  reports what it waits for and who publishes, and exits 3.  After step K-1 it logs a summary,
  writes ``stats_file`` and exits 0.
* ``WallClockDriver`` (``lockstep: false``): after the same start-up gate, a timer at
  ``control_rate`` steps the plant with the latest command; a command older than ``command_timeout`` (or none yet) is replaced by the
  watchdog hold (gravity compensation plus joint damping), which is logged and counted.

Every command goes through the safety supervisor before the plant (``safety.*`` parameters,
``core.safety_supervisor``, ``safety_channel``: /heart/poi in, /diagnostics and /safety/reset out;
docs/architecture.md "Safety supervisor"); in lockstep step k waits for the heart samples up to
t_k as the controller does.  Commands of the wrong length are rejected here, those stamped for
another step by the lockstep driver; each is logged (throttled) and counted, never integrated.
A non-finite command is counted (``rejected_nonfinite``) and, supervised, answers its step with
the supervisor's safe state (unsupervised: rejected like the others).

Exit codes: 0 done (or SIGINT), 2 invalid configuration, 3 stalled graph (lockstep), 4 integration
failure.  The hot path takes the command serialized and publishes serialized messages
(``tracking_common_pkg.cdr_codec``): no Python message objects, no per-step logging.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import sys
import time

from geometry_msgs.msg import PointStamped
import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from tracking_common_pkg import topics
from tracking_common_pkg.cdr_codec import StateMessageTemplates, command_failed, parse_command
from tracking_common_pkg.core.parameter_fields import check_parameters, parameter
from tracking_common_pkg.core.timing import NS_PER_S
from tracking_common_pkg.node_main import run_node
from tracking_common_pkg.parameters import declare_dataclass
from tracking_common_pkg.stats import NodeStats

from .core.kinematics import forward_kinematics
from .core.phantom_plant import PhantomPlant, PlantParams
from .core.safety_supervisor import SafetySupervisor, SafetySupervisorParams
from .lockstep_driver import HOUSEKEEPING_PERIOD, LockstepDriver
from .phantom_parameters import declare_phantom_parameters
from .plant_driver import DriverContext, PlantDriver
from .safety_channel import SafetyChannel
from .wall_clock_driver import WallClockDriver

NODE_NAME = 'robot_sim'
#: Rejected commands of each kind logged one by one before logging every 1000th.
LOGGED_REJECTIONS = 10
#: At the end, longest wait (all publishers together) for every subscriber to acknowledge the last messages [s].
FINAL_ACK_TIMEOUT_S = 10.0
#: Every counter of the stats file (both modes; the plant's are added as ``plant_<name>``).
COUNTERS = (
    'rejected_wrong_length',
    'rejected_nonfinite',
    'rejected_past',
    'rejected_future',
    'rejected_not_running',
    'rejected_malformed',
    'rejected_duplicate',
    'unstamped_commands',
    'watchdog_steps',
    'watchdog_trips',
    'wall_catch_up_steps',
    'wall_steps_skipped',
)


def _vector3(name: str, value) -> tuple[float, float, float]:
    array = np.asarray(value, dtype=float).reshape(-1)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise ValueError(f"parameter '{name}' must be three finite numbers, got {list(value)}")
    return tuple(array.tolist())


@dataclass(frozen=True)
class RobotSimParams:
    """robot_sim's own ROS parameters (the plant's are ``PlantParams``, the robot's ``phantom.*``)."""

    lockstep: bool = parameter(True, 'Lockstep (deterministic, publishes /clock) or wall-clock mode.')
    duration: float = parameter(
        0.0,
        'Simulated duration [s]: K = round(duration * f) steps; 0 = forever.',
        units='s',
        low=0.0,
        high=1e7,
    )
    initial_position: tuple[float, float, float] = parameter(
        (0.0, 0.0, 0.0),
        'Initial joint angles theta(0) [rad], the operating point where the tip waits for the heart '
        '(default 0: the well-conditioned home pose, p(0) = 0).',
        units='rad',
    )
    initial_velocity: tuple[float, float, float] = parameter(
        (0.0, 0.0, 0.0), 'Initial joint velocities [rad/s].', units='rad/s'
    )
    min_joint_state_subscribers: int = parameter(
        1,
        'Matched /joint_states subscriptions to wait for before the first step (both modes).',
        low=0,
        high=64,
    )
    min_clock_subscribers: int = parameter(
        0,
        'Lockstep: matched /clock subscriptions to wait for (wall clock publishes no /clock).',
        low=0,
        high=64,
    )
    min_tip_subscribers: int = parameter(
        0, 'Matched /robot/tip subscriptions to wait for before the first step (both modes).', low=0, high=64
    )
    min_diagnostics_subscribers: int = parameter(
        0, 'Lockstep: matched /diagnostics subscriptions to wait for.', low=0, high=64
    )
    min_command_publishers: int = parameter(
        1, 'Matched publishers on /effort_controller/commands to wait for (both modes).', low=1, high=64
    )
    stall_timeout: float = parameter(
        10.0,
        'Lockstep: wall seconds without the awaited command before exiting as stalled.',
        low=0.01,
        high=1e6,
    )
    startup_timeout: float = parameter(
        60.0,
        'Wall seconds to wait for subscribers/publishers at start (both modes); 0 = forever.',
        low=0.0,
        high=1e6,
    )
    command_timeout: float = parameter(
        0.05,
        'Wall clock: a command older than this [s] (since it arrived, or since the joint state it answers) trips the watchdog hold.',
        units='s',
        low=1e-4,
        high=1e3,
    )
    watchdog_damping: float = parameter(
        0.05,
        'Wall clock: joint damping of the watchdog hold [N m s/rad].',
        units='N m s/rad',
        low=0.0,
        high=100.0,
    )
    stats_file: str = parameter('', 'If set, write JSON message counters here at the end.')

    def __post_init__(self) -> None:
        object.__setattr__(self, 'initial_position', _vector3('initial_position', self.initial_position))
        object.__setattr__(self, 'initial_velocity', _vector3('initial_velocity', self.initial_velocity))
        check_parameters(self)


class RobotSim(Node):
    """The PHANToM plant on ROS topics (see the module docstring).

    Implements ``plant_driver.DriverIO`` and ``lockstep_driver.LockstepGraph`` for its driver.
    """

    def __init__(self, **kwargs) -> None:
        super().__init__(NODE_NAME, **kwargs)
        self.params = declare_dataclass(self, RobotSimParams)
        if self.get_parameter('use_sim_time').value and self.params.lockstep:
            raise ValueError(
                f"{NODE_NAME}: parameter 'use_sim_time' must be false in lockstep: robot_sim is the time "
                'master (it publishes /clock); in wall-clock mode use_sim_time follows the /clock of a '
                'bag player (ros2 bag play --clock) for its stamps'
            )
        self.plant_params = declare_dataclass(self, PlantParams)
        self.phantom = declare_phantom_parameters(self)
        self.safety_params = declare_dataclass(self, SafetySupervisorParams, prefix='safety.')
        params, rate = self.params, self.plant_params.control_rate
        self.plant = PhantomPlant(
            self.phantom, self.plant_params, params.initial_position, params.initial_velocity
        )
        self.total_steps = int(round(params.duration * rate)) if params.duration > 0 else 0
        if params.duration > 0 and self.total_steps == 0:
            raise ValueError(
                f"{NODE_NAME}: parameter 'duration' = {params.duration!r} s is less than half a step at "
                f'{rate:g} Hz (K = round(duration * control_rate) = 0); use 0 to run forever'
            )
        self.exit_code = 0
        #: Done when the simulation has ended (result: the exit code); ``main`` spins until then.
        self.finished = Future()
        self.stats = NodeStats(NODE_NAME)
        self.stats.published.update({topics.CLOCK: 0, topics.JOINT_STATES: 0, topics.ROBOT_TIP: 0})
        self.stats.received.update({topics.EFFORT_COMMANDS: 0})
        self.stats.counters.update(dict.fromkeys(COUNTERS, 0))
        self._stats_written = False

        self._clock_pub = self.create_publisher(Clock, topics.CLOCK, topics.STREAM_QOS)
        self._joint_pub = self.create_publisher(JointState, topics.JOINT_STATES, topics.STREAM_QOS)
        self._tip_pub = self.create_publisher(PointStamped, topics.ROBOT_TIP, topics.STREAM_QOS)
        # Raw (serialized) command subscription and state publications: the hot path builds no
        # Python message objects (cdr_codec; ~18 us per step less).
        self._command_sub = self.create_subscription(
            Float64MultiArray, topics.EFFORT_COMMANDS, self._on_command, topics.STREAM_QOS, raw=True
        )
        self._templates = StateMessageTemplates(topics.BASE_FRAME, topics.JOINT_NAMES)

        logger = self.get_logger()
        self.safety: SafetyChannel | None = None
        if self.safety_params.enabled:
            supervisor = SafetySupervisor(self.safety_params, self.phantom, rate)
            self.safety = SafetyChannel(
                self, supervisor, self.plant, self.stats, wall_clock=not params.lockstep
            )
        safety = self.safety
        context = DriverContext(
            self.plant,
            self.total_steps,
            self,
            self.stats,
            logger,
            supervise=safety.supervise if safety else None,
            heart_ready=safety.heart_ready if safety and params.lockstep else None,
        )
        self.driver: PlantDriver
        if params.lockstep:
            self.driver = LockstepDriver(
                context,
                self,
                stall_timeout=params.stall_timeout,
                startup_timeout=params.startup_timeout,
            )
            self.create_timer(HOUSEKEEPING_PERIOD, self.driver.on_housekeeping)
        else:
            self.driver = WallClockDriver(
                context,
                self.phantom,
                command_timeout=params.command_timeout,
                watchdog_damping=params.watchdog_damping,
                wall_time_ns=lambda: self.get_clock().now().nanoseconds,
                startup_missing=self.startup_missing,
                startup_timeout=params.startup_timeout,
            )
            self.create_timer(1.0 / rate, self.driver.on_tick)
        if safety is not None:
            safety.on_heart_data = self.driver.on_heart_data
            sp = self.safety_params
            logger.info(
                f'safety supervisor: envelope {sp.envelope * 1e3:g} mm ({sp.acquisition_envelope * 1e3:g} mm '
                f'for the first {sp.acquisition_time:g} s), tip <= {sp.max_tip_speed:g} m/s and '
                f'{sp.max_tip_acceleration:g} m/s^2, heart timeout {sp.heart_timeout:g} s, resumption '
                f'{sp.resumption}; state on {topics.DIAGNOSTICS}, reset {topics.SAFETY_RESET}'
            )
        else:
            logger.warning(
                'safety supervisor disabled (safety.enabled: false): commands go to the plant as they are'
            )
        theta0 = self.plant.state[0]
        logger.info(
            f'{"lockstep" if params.lockstep else "wall-clock"} PHANToM at {rate:g} Hz '
            f'({self.plant_params.substeps} RK4 substeps), '
            f'{f"{self.total_steps} steps ({params.duration:g} s)" if self.total_steps else "running until stopped"}, '
            f'theta0 = {theta0.tolist()} rad, tip at {forward_kinematics(theta0, self.phantom).tolist()} m'
        )
        waits = self.startup_missing()
        if waits:
            logger.info(
                f'before the first step it waits (startup_timeout {params.startup_timeout:g} s) for: '
                + '; '.join(waits)
                + ' (parameters min_*_subscribers, min_command_publishers)'
            )

    # -- DriverIO -----------------------------------------------------------------------------
    def publish_state(self, stamp_ns: int, with_clock: bool) -> None:
        sec, nanosec = divmod(stamp_ns, NS_PER_S)
        x = self.plant.state_tuple
        templates = self._templates
        published = self.stats.published
        if with_clock:
            self._clock_pub.publish(templates.clock(sec, nanosec))
            published[topics.CLOCK] += 1
        self._joint_pub.publish(
            templates.joint_state(sec, nanosec, x[:3], x[3:], self.plant.last_applied.tolist())
        )
        published[topics.JOINT_STATES] += 1
        self._tip_pub.publish(templates.tip(sec, nanosec, forward_kinematics(x[:3], self.phantom).tolist()))
        published[topics.ROBOT_TIP] += 1

    def reject(self, counter: str, why: str) -> None:
        """Count a rejected command; log the first few of each kind, then every 1000th."""
        counters = self.stats.counters
        n = counters[counter] = counters[counter] + 1
        if n <= LOGGED_REJECTIONS or n % 1000 == 0:
            more = ' (further ones logged every 1000th)' if n == LOGGED_REJECTIONS else ''
            self.get_logger().warning(
                f'{topics.EFFORT_COMMANDS}: rejected command ({why}); {counter} = {n}{more}'
            )

    def simulation_finished(self, exit_code: int) -> None:
        self.exit_code = exit_code
        if self.safety is not None:  # the final state, stamped with the last step's time
            self.safety.publish_diagnostics(self.safety.last_step_ns)
        wall = self.driver.clock() - self.driver.wall_start
        sim = self.plant.step_index * self.plant.dt
        published = self.stats.published
        summary = (
            f'{self.plant.step_index} steps ({sim:.6g} s simulated) in {wall:.3f} s wall '
            f'(real-time factor {sim / wall if wall > 0 else math.inf:.3g}); published /clock {published[topics.CLOCK]}, '
            f'/joint_states {published[topics.JOINT_STATES]}, /robot/tip {published[topics.ROBOT_TIP]}; '
            f'received commands {self.stats.received[topics.EFFORT_COMMANDS]}; counters {self._all_counters()}'
        )
        self._write_stats()
        # Added by the bringup (issue 6): let every subscriber -- the recorder too -- acknowledge
        # the last step before the writers go, or a lagging reader loses it (seen: 29999 of 30000).
        # (2 s was not enough for the niced recorder on a 2-core machine at load 10: seen 275 of
        # 5100 /robot/tip lost; a subscriber that does not acknowledge is named.)
        deadline = time.monotonic() + FINAL_ACK_TIMEOUT_S
        pubs = [self._clock_pub, self._joint_pub, self._tip_pub]
        if self.safety is not None:
            pubs.append(self.safety.diagnostics_pub)
        for pub in pubs:
            left = max(deadline - time.monotonic(), 0.0)
            if not pub.wait_for_all_acked(rclpy.duration.Duration(seconds=left)):
                self.get_logger().warning(
                    f'{pub.topic_name}: not every subscriber acknowledged the last messages within '
                    f'{FINAL_ACK_TIMEOUT_S:g} s in all; a lagging one (the recorder?) may lose them'
                )
        if exit_code == 0:
            self.get_logger().info(f'done: {summary}')
        else:
            self.get_logger().error(f'exiting with code {exit_code}: {summary}')
        self.finished.set_result(exit_code)

    # -- LockstepGraph ------------------------------------------------------------------------
    def startup_missing(self) -> list[str]:
        params = self.params
        missing = []
        for topic, pub, need in (
            (topics.JOINT_STATES, self._joint_pub, params.min_joint_state_subscribers),
            # No /clock in wall-clock mode: its gate is a lockstep one.
            (topics.CLOCK, self._clock_pub, params.min_clock_subscribers if params.lockstep else 0),
            (topics.ROBOT_TIP, self._tip_pub, params.min_tip_subscribers),
            *(
                ((topics.DIAGNOSTICS, self.safety.diagnostics_pub, params.min_diagnostics_subscribers),)
                if self.safety is not None
                else ()
            ),
        ):
            have = pub.get_subscription_count()
            if have < need:
                missing.append(f'{need} matched subscription(s) on {topic} (have {have})')
        # Matched to our subscription (stricter than count_publishers, which only sees the graph):
        # the first command cannot be lost to a late match.
        have = self._command_sub.get_publisher_count()
        if have < params.min_command_publishers:
            missing.append(
                f'{params.min_command_publishers} matched publisher(s) on {topics.EFFORT_COMMANDS} (have {have})'
            )
        return missing

    def endpoints(self, topic: str, publishers: bool) -> str:
        infos = (
            self.get_publishers_info_by_topic(topic)
            if publishers
            else self.get_subscriptions_info_by_topic(topic)
        )
        names = sorted(f'{i.node_namespace.rstrip("/")}/{i.node_name}' for i in infos)
        return '[' + ', '.join(names) + ']' if names else 'none'

    # -- commands -----------------------------------------------------------------------------
    def _on_command(self, raw: bytes) -> None:
        self.stats.received[topics.EFFORT_COMMANDS] += 1
        try:
            tau, stamp_ns = parse_command(raw)
        except ValueError as exc:  # not a Float64MultiArray
            self.reject('rejected_malformed', f'cannot deserialize ({exc})')
            return
        if not self.driver.accepting:
            self.reject('rejected_not_running', 'the simulation is not stepping (start-up or finished)')
            return
        if tau.shape != (3,):
            self.reject('rejected_wrong_length', f'{tau.size} values, expected 3 joint torques')
            return
        if not (math.isfinite(tau[0]) and math.isfinite(tau[1]) and math.isfinite(tau[2])):
            self.reject('rejected_nonfinite', f'non-finite torque {tau.tolist()}')
            if self.safety is None:
                return
            # Supervised: the step goes on; the supervisor replaces it (non_finite_command).
        self.driver.on_command(tau, stamp_ns, command_failed(raw))

    # -- end ----------------------------------------------------------------------------------
    def _all_counters(self) -> dict[str, int]:
        counters = {**{f'plant_{k}': v for k, v in self.plant.counters.items()}, **self.stats.counters}
        if self.safety is not None:
            supervisor = self.safety.supervisor
            counters.update(supervisor.counters)
            counters['safety_max_tip_poi_distance_um'] = round(supervisor.max_distance * 1e6)
        return counters

    def _write_stats(self) -> None:
        if self._stats_written:
            return
        self._stats_written = True
        if self.params.stats_file:
            try:
                self.stats.write(self.params.stats_file, self._all_counters())
            except OSError as exc:
                self.get_logger().error(f"cannot write stats_file '{self.params.stats_file}': {exc}")

    def destroy_node(self) -> None:
        if not self.finished.done():
            print(f'[{NODE_NAME}] interrupted at step {self.plant.step_index}', file=sys.stderr)
        self._write_stats()
        super().destroy_node()


def main(args=None) -> int:
    return run_node(RobotSim, args)


if __name__ == '__main__':
    raise SystemExit(main())
