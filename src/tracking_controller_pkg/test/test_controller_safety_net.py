"""The controller base's safety net over DDS: a core that raises, or returns a non-finite torque,
is answered with the safe command (gravity_hold_torque at the measured theta), counted and
logged; the steps before and after are the core's own, bit for bit (test-only subclass
faulty_controller_node, its core also run in the lockstep loop)."""

import json
from pathlib import Path
import sys

import numpy as np
import pytest

from robot_sim_pkg.core.phantom_model import PhantomParams, gravity_hold_torque
from tracking_common_pkg.core.types import FrequencyEstimate
from tracking_common_pkg.ros_env import ros_args
from tracking_controller_pkg.controller_harness import (
    harness_plant,
    run_core_in_lockstep,
    run_node_in_lockstep,
    scripted_heart,
)
from tracking_controller_pkg.core.computed_torque_pd import ComputedTorquePd, ComputedTorquePdParams

pytestmark = pytest.mark.ros

REPO = Path(__file__).resolve().parents[3]
SCRIPT = Path(__file__).with_name('faulty_controller_node.py')
RATE = 250.0
N_STEPS = 150
FIRST, COUNT = 60, 15
ESTIMATE = FrequencyEstimate(1_000_000_000, 2.146, 12.591, 1e-5, 'ok', 'fitted', 'fitted')


def _faulty_module():
    """faulty_controller_node.py (a script beside this test, not installed) as a module."""
    import importlib.util

    if 'faulty_controller_node' not in sys.modules:
        spec = importlib.util.spec_from_file_location('faulty_controller_node', SCRIPT)
        assert spec is not None and spec.loader is not None
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module  # before exec: its dataclasses look their module up
        spec.loader.exec_module(module)
    return sys.modules['faulty_controller_node']


@pytest.mark.parametrize(
    ('fault', 'counter', 'log_text'),
    [
        (
            'raise',
            'controller_exceptions',
            "controller core failed at t=240000000 ns: RuntimeError('injected",
        ),
        ('non_finite', 'non_finite_torques', 'controller returned a non-finite torque at t=240000000 ns'),
    ],
)
def test_safety_net_answers_a_failing_core_with_the_safe_command(
    ros_processes, tmp_path, fault, counter, log_text
):
    stats = tmp_path / 'stats.json'
    params = {
        'control_rate': RATE,
        'min_command_subscribers': 1,
        'stats_file': str(stats),
        'fault': fault,
        'first_fault_step': FIRST,
        'fault_steps': COUNT,
    }
    argv = [sys.executable, str(SCRIPT), *ros_args(None, params, [REPO / 'config' / 'phantom.yaml'])]
    proc = ros_processes.start('faulty_controller', argv)
    stamps, positions = scripted_heart(N_STEPS / RATE + 0.1)
    run = run_node_in_lockstep(proc, stamps, positions, [ESTIMATE], RATE, N_STEPS)
    assert proc.poll() is None, proc.log_tail()
    assert ros_processes.stop(proc) == 0
    # The measured theta at each step: replay the plant on the commands the node sent.
    plant, thetas = harness_plant(RATE), []
    for tau in run.commands:
        thetas.append(np.array(plant.state[0]))
        plant.step(tau)
    window = range(FIRST, FIRST + COUNT)
    for k in window:
        np.testing.assert_array_equal(run.commands[k], gravity_hold_torque(thetas[k], PhantomParams()))
    assert np.all(np.isfinite(run.commands))
    # Before and after the window the commands are the core's own, bit for bit: the same broken
    # core in the lockstep loop, whose policy for a failed step is the node's (the safe command).
    wrapped = _faulty_module().FaultyCore(
        _faulty_module().FaultyParams(fault, FIRST, COUNT, RATE),
        ComputedTorquePd(ComputedTorquePdParams(control_rate=RATE), PhantomParams()),
    )
    np.testing.assert_array_equal(
        run.commands, run_core_in_lockstep(wrapped, stamps, positions, [ESTIMATE], RATE, N_STEPS)
    )
    after = run.commands[FIRST + COUNT :]
    held = np.array([gravity_hold_torque(q, PhantomParams()) for q in thetas[FIRST + COUNT :]])
    assert np.all(np.any(after != held, axis=1))  # the core is back in charge
    counters = json.loads(stats.read_text())['counters']
    assert counters[counter] == COUNT
    other = 'non_finite_torques' if counter == 'controller_exceptions' else 'controller_exceptions'
    assert counters.get(other, 0) == 0
    assert log_text in proc.log_path.read_text()
    # A core that raised gives no reference: no /tracking/error for those steps.
    assert len(run.errors) == N_STEPS - (COUNT if fault == 'raise' else 0)
