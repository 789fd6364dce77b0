"""The computed_torque_pd node over DDS through the harness: its commands equal the core's in the
lockstep loop to the bit; its parameters are ComputedTorquePdParams' fields; bad ones exit 2."""

import json
from pathlib import Path

import numpy as np
import pytest

from robot_sim_pkg.core.phantom_model import PhantomParams
from tracking_common_pkg.core.parameter_fields import parameter_fields
from tracking_common_pkg.core.types import FrequencyEstimate
from tracking_common_pkg.testing import assert_config_error
from tracking_controller_pkg.controller_harness import (
    assert_errors_equal,
    core_loop_in_lockstep,
    run_node_in_lockstep,
    scripted_heart,
)
from tracking_controller_pkg.controller_node_params import ControllerNodeParams
from tracking_controller_pkg.core.computed_torque_pd import ComputedTorquePd, ComputedTorquePdParams

REPO = Path(__file__).resolve().parents[3]
RATE = 250.0
DURATION_S = 1.6
ESTIMATE = FrequencyEstimate(1_000_000_000, 2.146, 12.591, 1e-5, 'ok', 'fitted', 'fitted')


def heart_samples():
    stamps, positions = scripted_heart(DURATION_S)
    positions[100] = [1.0, 0.0, 0.0]  # outside the workspace: counted, reported and ignored by the core
    return stamps, positions


@pytest.mark.ros
def test_node_closes_the_loop_and_matches_the_core(ros_processes, tmp_path):
    stats = tmp_path / 'stats.json'
    proc = ros_processes.start_node(
        'tracking_controller_pkg',
        'computed_torque_pd',
        params={
            'control_rate': RATE,
            'lockstep': True,
            'min_command_subscribers': 1,
            'stats_file': str(stats),
        },
        params_files=[REPO / 'config' / 'phantom.yaml', REPO / 'config' / 'computed_torque_pd.yaml'],
    )
    stamps, positions = heart_samples()
    n_steps = int(round(DURATION_S * RATE))
    run = run_node_in_lockstep(proc, stamps, positions, [ESTIMATE], RATE, n_steps)
    assert proc.poll() is None, 'computed_torque_pd exited early\n' + proc.log_tail()
    assert ros_processes.stop(proc) == 0
    log = proc.log_tail(200)
    assert 'ComputedTorquePd: feedback_natural_frequency=150.0' in log  # the base's description
    assert 'outside the workspace' in log  # the core's message, logged by the base
    core = ComputedTorquePd(ComputedTorquePdParams(control_rate=RATE), PhantomParams())
    offline = core_loop_in_lockstep(core, stamps, positions, [ESTIMATE], RATE, n_steps)
    np.testing.assert_array_equal(run.commands, offline.tau)
    assert len(run.errors) == n_steps
    assert_errors_equal(run.errors, offline)  # /tracking/error = p(theta_k) - reference_k of the core's
    final = np.array([[e.vector.x, e.vector.y, e.vector.z] for e in run.errors[-50:]])
    assert np.all(np.abs(final) < 6e-4)  # measured 0.27 mm at most in the last 50 steps
    counters = json.loads(stats.read_text())['counters']
    assert counters['unreachable_heart_samples'] == 1 and counters['core_messages'] == 1


@pytest.mark.ros
def test_invalid_parameter_exits_with_a_clear_error(ros_processes):
    proc = ros_processes.start_node(
        'tracking_controller_pkg', 'computed_torque_pd', params={'max_extrapolation': 5.0}
    )
    assert_config_error(proc, 'computed_torque_pd', "parameter 'max_extrapolation' is invalid")


def test_config_file_holds_exactly_the_node_parameters():
    import yaml

    config = yaml.safe_load((REPO / 'config' / 'computed_torque_pd.yaml').read_text())
    params = config['computed_torque_pd']['ros__parameters']
    declared = {f.name: f.default for f, _ in parameter_fields(ComputedTorquePdParams)}
    assert set(params) == set(declared)
    assert params == declared  # the file repeats the defaults
    assert not set(params) & {f.name for f, _ in parameter_fields(ControllerNodeParams)}
