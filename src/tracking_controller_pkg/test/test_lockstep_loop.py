"""The one lockstep loop: estimate order, the safe-command policy, scripted estimates."""

import numpy as np
import pytest

from robot_sim_pkg.core.phantom_model import PhantomParams, gravity_hold_torque
from tracking_common_pkg.core.types import ControlOutput, FrequencyEstimate
from tracking_controller_pkg.controller_harness import harness_plant, scripted_heart
from tracking_controller_pkg.core.lockstep_loop import (
    ConstantFrequencies,
    LoopConfig,
    ScriptedEstimates,
    run_lockstep,
)

ROBOT = PhantomParams()


class Recorder:
    """A controller core that records what it is handed and fails on request; ``push`` [N m] on
    top of the gravity hold moves the arm (so a safe command at theta = 0 would differ)."""

    def __init__(self, fail_at=(), push=0.0):
        self.inputs, self.fail_at, self.counters = [], set(fail_at), {'steps': 0}
        self.push = push

    def step(self, inputs):
        self.inputs.append(inputs)
        self.counters['steps'] += 1
        if len(self.inputs) - 1 in self.fail_at:
            raise RuntimeError('deliberate')
        return ControlOutput(gravity_hold_torque(inputs.theta, ROBOT) + self.push, np.zeros(3))


def test_inputs_are_canonical_and_failures_get_the_safe_command():
    stamps, positions = scripted_heart(2.5)
    core = Recorder(fail_at={5}, push=0.01)
    result = run_lockstep(
        stamps,
        positions,
        core,
        harness_plant(100.0),
        ConstantFrequencies(2.0, 12.0),
        LoopConfig(100.0),
        ROBOT,
    )
    assert len(core.inputs) == result.stamps_ns.size == 250
    handed = np.concatenate([i.heart.stamps_ns for i in core.inputs])
    np.testing.assert_array_equal(handed, stamps[stamps <= result.stamps_ns[-1]])
    for i in core.inputs:
        assert np.all(i.heart.stamps_ns <= i.stamp_ns)
    applied_at = {e.stamp_ns: i.stamp_ns for i in core.inputs for e in i.estimates}
    assert applied_at == {1_000_000_000: 1_010_000_000, 2_000_000_000: 2_010_000_000}
    assert [e.stamp_ns for e in result.estimates] == [1_000_000_000, 2_000_000_000]
    assert result.counters['safe_commands'] == 1
    assert np.all(result.theta[5] != 0.0)  # the push moved the arm: the safe command is at theta_5
    np.testing.assert_array_equal(result.tau[5], gravity_hold_torque(result.theta[5], ROBOT))
    assert not np.array_equal(result.tau[5], gravity_hold_torque(np.zeros(3), ROBOT))


def test_scripted_estimates_must_cover_every_boundary():
    stamps, positions = scripted_heart(2.5)
    only_first = ScriptedEstimates(
        [FrequencyEstimate(1_000_000_000, 2.0, 12.0, 0.0, 'ok', 'fitted', 'fitted')]
    )
    with pytest.raises(ValueError, match='no estimate for boundary t_b=2000000000 ns'):
        run_lockstep(
            stamps, positions, Recorder(), harness_plant(100.0), only_first, LoopConfig(100.0), ROBOT
        )


def _pd_run(supervisor):
    from tracking_controller_pkg.core.computed_torque_pd import ComputedTorquePd, ComputedTorquePdParams

    stamps, positions = scripted_heart(1.5)
    return run_lockstep(
        stamps,
        positions,
        ComputedTorquePd(ComputedTorquePdParams(), ROBOT),
        harness_plant(1000.0),
        ConstantFrequencies(2.0, 12.0),
        LoopConfig(1000.0),
        ROBOT,
        supervisor=supervisor,
    )


def test_a_supervisor_that_never_acts_changes_nothing_and_a_failure_goes_through_it():
    from robot_sim_pkg.core.safety_supervisor import SafetySupervisor, SafetySupervisorParams

    plain = _pd_run(None)
    supervised = _pd_run(SafetySupervisor(SafetySupervisorParams(), ROBOT, 1000.0))
    assert supervised.counters['safety_events'] == 0 and set(supervised.safety_states) == {'tracking'}
    assert np.array_equal(plain.theta, supervised.theta) and np.array_equal(plain.applied, supervised.applied)
    assert np.array_equal(supervised.supervised, supervised.tau)
    # A core that raises: the loop's safe command is flagged as the controller's failure.
    sup = SafetySupervisor(SafetySupervisorParams(), ROBOT, 100.0)
    stamps, positions = scripted_heart(1.0)
    result = run_lockstep(
        stamps,
        positions,
        Recorder(fail_at={5}),
        harness_plant(100.0),
        ConstantFrequencies(2.0, 12.0),
        LoopConfig(100.0),
        ROBOT,
        supervisor=sup,
    )
    assert result.safety_states[4] == 'tracking' and result.safety_states[5] == 'safe_state'
    assert result.counters['safety_cause_controller_failure'] == 1


class ArrayPlant:
    """Only the ``Plant`` protocol (``state``, ``step``) of a PhantomPlant: the loop's generic path."""

    def __init__(self, plant):
        self._plant = plant

    @property
    def state(self):
        return self._plant.state

    def step(self, tau):
        return self._plant.step(tau)


def test_generic_plant_path_gives_the_phantom_plants_fast_path_bits():
    """run_lockstep on a plant with only ``state``/``step`` equals its float path (``state_tuple``,
    ``step_values``) bit for bit, with the supervisor in the loop and a failing step."""
    from robot_sim_pkg.core.safety_supervisor import SafetySupervisor, SafetySupervisorParams

    stamps, positions = scripted_heart(1.2)
    runs = []
    for wrap in (lambda p: p, ArrayPlant):
        runs.append(
            run_lockstep(
                stamps,
                positions,
                Recorder(fail_at={300}),
                wrap(harness_plant(1000.0)),
                ConstantFrequencies(2.0, 12.0),
                LoopConfig(1000.0),
                ROBOT,
                supervisor=SafetySupervisor(SafetySupervisorParams(), ROBOT, 1000.0),
            )
        )
    fast, generic = runs
    for name in ('stamps_ns', 'theta', 'dtheta', 'tau', 'applied', 'supervised'):
        assert np.array_equal(getattr(fast, name), getattr(generic, name)), name
    assert fast.safety_states == generic.safety_states and fast.counters == generic.counters
    assert fast.counters['safety_cause_controller_failure'] == 1
