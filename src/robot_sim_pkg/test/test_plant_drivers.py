"""robot_sim's lockstep and wall-clock drivers alone: fake clock, fake node, no rclpy, no DDS.

Which steps are integrated (against an offline ``PhantomPlant`` fed the same torques, exactly),
the stamps published, the start-up gate and stall detection (lockstep), the catch-up, the skip
and the watchdog hold (wall clock), and the exit codes.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from robot_sim_pkg.core.phantom_model import PhantomParams
from robot_sim_pkg.core.phantom_plant import PhantomPlant, PlantParams, watchdog_hold_torque
from robot_sim_pkg.lockstep_driver import LockstepDriver
from robot_sim_pkg.plant_driver import EXIT_INTEGRATION_FAILED, EXIT_STALLED, DriverContext
from robot_sim_pkg.wall_clock_driver import MAX_CATCH_UP_STEPS, WallClockDriver
from tracking_common_pkg.core.timing import step_stamp_ns
from tracking_common_pkg.stats import NodeStats

PHANTOM = PhantomParams()
RATE = 1000.0
DT_NS = 1_000_000


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


class FakeLogger:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def _log(self, level, message):
        self.lines.append((level, message))

    def info(self, message):
        self._log('info', message)

    def warning(self, message):
        self._log('warning', message)

    def error(self, message):
        self._log('error', message)

    def fatal(self, message):
        self._log('fatal', message)

    def text(self, level: str) -> str:
        return '\n'.join(m for lv, m in self.lines if lv == level)


class FakeNode:
    """DriverIO and LockstepGraph: records what the driver publishes, rejects and ends with."""

    def __init__(self, plant: PhantomPlant) -> None:
        self.plant = plant
        self.published: list[tuple[int, bool, tuple[float, ...], tuple[float, ...]]] = []
        self.rejected: list[tuple[str, str]] = []
        self.exit_codes: list[int] = []
        self.missing: list[str] = ['1 matched subscription(s) on /joint_states (have 0)']

    def publish_state(self, stamp_ns, with_clock):
        self.published.append((stamp_ns, with_clock, self.plant.state_tuple, tuple(self.plant.last_applied)))

    def reject(self, counter, why):
        self.rejected.append((counter, why))

    def simulation_finished(self, exit_code):
        self.exit_codes.append(exit_code)

    def startup_missing(self):
        return self.missing

    def endpoints(self, topic, publishers):
        return '[/commander]' if publishers else '[/controller]'


def _plant() -> PhantomPlant:
    return PhantomPlant(PHANTOM, PlantParams(control_rate=RATE))


def _lockstep(total_steps=5, stall_timeout=1.0, startup_timeout=6.0):
    plant, clock, logger, stats = _plant(), FakeClock(), FakeLogger(), NodeStats('robot_sim')
    node = FakeNode(plant)
    driver = LockstepDriver(
        DriverContext(plant, total_steps, node, stats, logger, clock),
        node,
        stall_timeout=stall_timeout,
        startup_timeout=startup_timeout,
    )
    return driver, node, clock, logger, stats


def _torques(n: int) -> np.ndarray:
    return np.random.default_rng(3).uniform(-0.2, 0.2, size=(n, 3))


def test_lockstep_waits_for_the_graph_then_integrates_one_step_per_command_stamped_t_k():
    driver, node, clock, logger, _stats = _lockstep(total_steps=5)
    driver.on_housekeeping()
    assert not driver.accepting and node.published == []
    node.missing = []
    clock.now += 0.5
    driver.on_housekeeping()
    assert driver.accepting and 'graph ready: stepping' in logger.text('info')
    torques = _torques(5)
    offline = _plant()
    for k in range(5):
        stamp, with_clock, state, effort = node.published[k]
        assert (stamp, with_clock) == (step_stamp_ns(k, RATE), True)
        assert state == offline.state_tuple and effort == tuple(offline.last_applied)
        driver.on_command(torques[k], step_stamp_ns(k, RATE))
        offline.step(torques[k])
    assert len(node.published) == 5, 'no state after the last step: the run is over'
    assert driver.plant.state_tuple == offline.state_tuple
    assert node.exit_codes == [0] and driver.finished and not driver.accepting


def test_lockstep_rejects_commands_stamped_for_another_step_and_counts_unstamped_ones():
    driver, node, _clock, _, stats = _lockstep(total_steps=0)
    node.missing = []
    driver.on_housekeeping()
    tau = np.array([0.1, 0.0, -0.1])
    driver.on_command(tau, step_stamp_ns(1, RATE))
    driver.on_command(tau, -1)
    assert [c for c, _ in node.rejected] == ['rejected_future', 'rejected_past']
    assert 'after the pending step t_k = 0 ns' in node.rejected[0][1]
    assert driver.plant.step_index == 0 and len(node.published) == 1
    driver.on_command(tau, None)  # unstamped: the answer to the pending step
    assert stats.counters['unstamped_commands'] == 1 and driver.plant.step_index == 1
    driver.on_command(tau, step_stamp_ns(0, RATE))
    assert node.rejected[-1][0] == 'rejected_past' and driver.plant.step_index == 1
    assert node.exit_codes == []  # total_steps 0: runs until stopped


def test_lockstep_stall_names_the_step_and_the_publishers_and_exits_3():
    driver, node, clock, logger, stats = _lockstep(total_steps=100, stall_timeout=1.0)
    node.missing = []
    driver.on_housekeeping()
    for k in range(5):
        clock.now += 0.3
        driver.on_command(np.zeros(3), step_stamp_ns(k, RATE))
        driver.on_housekeeping()  # progress every 0.3 s: no stall
    assert node.exit_codes == []
    clock.now += 0.9
    driver.on_housekeeping()
    assert node.exit_codes == []
    clock.now += 0.2
    stats.received['/effort_controller/commands'] = 5
    driver.on_housekeeping()
    assert node.exit_codes == [EXIT_STALLED]
    fatal = logger.text('fatal')
    assert 'stalled at step 5 (t_k = 5000000 ns)' in fatal
    assert 'no valid command stamped t_k on /effort_controller/commands for 1.1 s' in fatal
    assert 'publishers on /effort_controller/commands: [/commander]' in fatal
    assert 'commands received 5, rejected 0' in fatal
    driver.on_housekeeping()
    assert node.exit_codes == [EXIT_STALLED], 'finishes once'


def test_lockstep_startup_timeout_names_what_is_missing():
    driver, node, clock, logger, _ = _lockstep(startup_timeout=6.0)
    clock.now += 5.9
    driver.on_housekeeping()
    assert node.exit_codes == []
    clock.now += 0.2
    driver.on_housekeeping()
    assert node.exit_codes == [EXIT_STALLED] and node.published == []
    assert (
        'stalled at start-up after 6 s: waiting for 1 matched subscription(s) on /joint_states (have 0)'
        in logger.text('fatal')
    )


def test_lockstep_never_times_out_at_startup_with_timeout_0():
    driver, node, clock, _, _ = _lockstep(startup_timeout=0.0)
    clock.now += 1e6
    driver.on_housekeeping()
    assert node.exit_codes == [] and not driver.running


def test_integration_failure_exits_4():
    driver, node, _, logger, _ = _lockstep()
    node.missing = []
    driver.on_housekeeping()

    def overflow(tau):
        raise FloatingPointError('PhantomPlant.step: the state became non-finite at step 0')

    driver.plant.step = overflow
    driver.on_command(np.zeros(3), 0)
    assert node.exit_codes == [EXIT_INTEGRATION_FAILED]
    assert 'became non-finite at step 0; stopping' in logger.text('fatal')
    assert len(node.published) == 1


def _wall_clock(total_steps=0, command_timeout=0.05, damping=0.05, ready=True, startup_timeout=60.0):
    plant, clock, logger, stats = _plant(), FakeClock(), FakeLogger(), NodeStats('robot_sim')
    node = FakeNode(plant)
    if ready:
        node.missing = []
    driver = WallClockDriver(
        DriverContext(plant, total_steps, node, stats, logger, clock),
        PHANTOM,
        command_timeout=command_timeout,
        watchdog_damping=damping,
        wall_time_ns=lambda: 7_000_000_000 + round((clock.now - 100.0) * 1e9),
        startup_missing=node.startup_missing,
        startup_timeout=startup_timeout,
    )
    return driver, node, clock, logger, stats


def test_wall_clock_publishes_nothing_until_the_startup_gate_opens():
    """As in lockstep, the recorder (a gated subscriber) misses no state: nothing is integrated or
    published while a gate is missing; the plant's clock starts at the tick the gate opens."""
    driver, node, clock, logger, _ = _wall_clock(ready=False)
    for _ in range(50):
        clock.now += 0.001
        driver.on_tick()
    assert node.published == [] and driver.plant.step_index == 0 and not driver.accepting
    node.missing = []
    clock.now += 0.0005
    driver.on_tick()
    assert driver.accepting and driver.plant.step_index == 1
    assert 'graph ready: stepping on the wall clock' in logger.text('info')
    # Stamps: the wall time at the gate's tick (7 s + 50.5 ms) plus the plant's time.
    assert [p[0] for p in node.published] == [7_050_500_000 + DT_NS]
    clock.now += 0.001
    driver.on_tick()
    assert driver.plant.step_index == 2, 'the wait is not caught up: one step per period'


def test_wall_clock_startup_timeout_names_what_is_missing():
    driver, node, clock, logger, _ = _wall_clock(ready=False, startup_timeout=6.0)
    clock.now += 5.9
    driver.on_tick()
    assert node.exit_codes == []
    clock.now += 0.2
    driver.on_tick()
    assert node.exit_codes == [EXIT_STALLED] and node.published == []
    assert (
        'stalled at start-up after 6 s: waiting for 1 matched subscription(s) on /joint_states (have 0)'
        in logger.text('fatal')
    )


def test_wall_clock_integrates_the_steps_the_wall_clock_has_passed_and_catches_up():
    driver, node, clock, _, stats = _wall_clock()
    command = np.array([0.0, 0.05, 0.02])
    driver.on_command(command, None)
    driver.on_tick()  # the first tick fixes the origin and integrates step 0
    assert driver.plant.step_index == 1
    clock.now += 0.0005  # half a period: nothing is due
    driver.on_tick()
    assert driver.plant.step_index == 1
    clock.now += 0.0047  # t = 5.2 ms after the origin: steps 1..5 are due
    driver.on_command(command, None)
    driver.on_tick()
    assert driver.plant.step_index == 6
    assert stats.counters['wall_catch_up_steps'] == 4 and stats.counters['wall_steps_skipped'] == 0
    stamps = [p[0] for p in node.published]
    assert stamps == [7_000_000_000 + (k + 1) * DT_NS for k in range(6)], 'plant time on the wall clock'
    assert all(not with_clock for _, with_clock, _, _ in node.published)
    offline = _plant()
    for _ in range(6):
        offline.step(command)
    assert driver.plant.state_tuple == offline.state_tuple


def test_wall_clock_drops_wall_time_beyond_the_catch_up_limit():
    driver, node, clock, _, stats = _wall_clock()
    driver.on_command(np.zeros(3), None)
    driver.on_tick()
    clock.now += 0.2505  # starved for 250 steps (ticks mid-period: no float ties)
    driver.on_command(np.zeros(3), None)
    driver.on_tick()
    assert driver.plant.step_index == 1 + MAX_CATCH_UP_STEPS
    assert stats.counters['wall_steps_skipped'] == 250 - MAX_CATCH_UP_STEPS
    stamps = np.diff([p[0] for p in node.published])
    assert list(np.unique(stamps)) == [DT_NS, DT_NS * (250 - MAX_CATCH_UP_STEPS + 1)]
    clock.now += 0.001  # the skipped time is gone: one step per tick again
    driver.on_tick()
    assert driver.plant.step_index == 2 + MAX_CATCH_UP_STEPS


def test_wall_clock_watchdog_holds_with_gravity_compensation_and_reports_trips():
    driver, _node, clock, logger, stats = _wall_clock(command_timeout=0.05, damping=0.05)
    driver.on_tick()  # no command yet: hold
    assert 'no command on /effort_controller/commands yet' in logger.text('warning')
    assert np.array_equal(
        driver.plant.last_applied, watchdog_hold_torque(np.zeros(3), np.zeros(3), PHANTOM, 0.05)
    )
    command = np.array([0.0, 0.07, 0.03])
    clock.now += 0.001
    driver.on_command(command, None)  # at t = 1 ms
    clock.now += 0.0005  # ticks mid-period (t = 1.5, 2.5, ... ms): no float ties
    driver.on_tick()
    assert np.array_equal(driver.plant.last_applied, command)
    assert 'resumed after 1 held step(s)' in logger.text('info')
    for _ in range(60):  # ages 1.5 .. 60.5 ms: stale (> 50 ms) for the last 11 ticks
        clock.now += 0.001
        theta, dtheta = driver.plant.state
        driver.on_tick()
    assert stats.counters['watchdog_trips'] == 1
    assert re.search(
        r'is 0\.05\d s old \(command_timeout 0\.05 s\): holding with gravity compensation',
        logger.text('warning'),
    )
    assert np.array_equal(driver.plant.last_applied, watchdog_hold_torque(theta, dtheta, PHANTOM, 0.05))
    assert stats.counters['watchdog_steps'] == 1 + 11
    assert driver.plant.step_index == 1 + 1 + 60


def test_wall_clock_command_answering_an_old_state_is_stale_even_when_it_has_just_arrived():
    """A command's age is also the age of the joint state it answers (its stamp, on the plant's
    clock): a controller that stalled 60 ms in a step and then answered the state it started on
    is not in control; the same command stamped with a recent state is."""
    driver, node, clock, logger, stats = _wall_clock(command_timeout=0.05)
    command = np.array([0.0, 0.07, 0.03])
    driver.on_command(command, None)
    for _ in range(70):
        clock.now += 0.001
        driver.on_command(command, None)
        driver.on_tick()
    assert driver.plant.step_index == 70 and stats.counters['watchdog_trips'] == 0
    old_state = node.published[9][0]  # the state after step 9, 60 ms ago
    driver.on_command(command, old_state)  # arrives now
    clock.now += 0.001
    theta, dtheta = driver.plant.state
    driver.on_tick()
    assert stats.counters['watchdog_trips'] == 1
    assert np.array_equal(driver.plant.last_applied, watchdog_hold_torque(theta, dtheta, PHANTOM, 0.05))
    assert re.search(r'is 0\.06\d s old \(command_timeout 0\.05 s\)', logger.text('warning'))
    driver.on_command(command, node.published[-1][0])  # the newest state: 1 ms old
    clock.now += 0.001
    driver.on_tick()
    assert np.array_equal(driver.plant.last_applied, command)
    assert stats.counters['watchdog_trips'] == 1


def test_wall_clock_finishes_after_total_steps():
    driver, node, clock, _, _ = _wall_clock(total_steps=3)
    driver.on_command(np.zeros(3), None)
    driver.on_tick()
    clock.now += 0.010
    driver.on_tick()
    assert driver.plant.step_index == 3 and node.exit_codes == [0] and len(node.published) == 3
    clock.now += 0.010
    driver.on_tick()
    assert driver.plant.step_index == 3 and node.exit_codes == [0]


@pytest.mark.parametrize('make', [_lockstep, _wall_clock], ids=['lockstep', 'wall_clock'])
def test_finish_reports_once(make):
    driver, node, *_ = make()
    driver.finish(EXIT_STALLED)
    driver.finish(0)
    assert node.exit_codes == [EXIT_STALLED] and not driver.accepting
