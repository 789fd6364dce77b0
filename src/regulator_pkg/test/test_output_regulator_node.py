"""The output_regulator node over DDS: a real node process in lockstep against a test-side robot
and heart source; its commands must equal the core's, fed the same canonical inputs, to the bit.
(The full graph with heart_source, frequency_estimator and robot_sim is the bringup's system test.)"""

import dataclasses
import json
from pathlib import Path
import time

import numpy as np
import pytest

from regulator_pkg.core.output_regulator import OutputRegulator
from regulator_pkg.core.regulator_modes import preset_params
from robot_sim_pkg.core.phantom_model import PhantomParams
from tracking_common_pkg.core.types import FrequencyEstimate
from tracking_common_pkg.testing import assert_config_error
from tracking_controller_pkg.controller_harness import (
    assert_errors_equal,
    core_loop_in_lockstep,
    run_node_in_lockstep,
    scripted_heart,
)

REPO = Path(__file__).resolve().parents[3]
RATE = 250.0
DURATION_S = 1.6
ESTIMATE = FrequencyEstimate(1_000_000_000, 2.2, 12.5, 1e-5, 'ok', 'fitted', 'fitted')


def heart_samples():
    stamps, positions = scripted_heart(DURATION_S)
    positions[100] = [1.0, 0.0, 0.0]  # outside the workspace: counted and ignored by the core
    return stamps, positions


def offline_loop(n_steps):
    """The core alone (paper mode, as the node is configured), fed what the synchroniser hands it."""
    stamps, positions = heart_samples()
    controller = OutputRegulator(preset_params('paper', control_rate=RATE), PhantomParams())
    result = core_loop_in_lockstep(controller, stamps, positions, [ESTIMATE], RATE, n_steps)
    assert controller.counters['ik_failures'] == 1
    return result


@pytest.mark.ros
def test_node_closes_the_loop_and_matches_the_core(ros_processes, tmp_path):
    stats = tmp_path / 'stats.json'
    proc = ros_processes.start_node(
        'regulator_pkg',
        'output_regulator',
        params={
            'control_rate': RATE,
            'lockstep': True,
            'min_command_subscribers': 1,
            'mode': 'paper',
            'stats_file': str(stats),
        },
        params_files=[REPO / 'config' / 'phantom.yaml'],
    )
    stamps, positions = heart_samples()
    n_steps = int(round(DURATION_S * RATE))
    run = run_node_in_lockstep(proc, stamps, positions, [ESTIMATE], RATE, n_steps)
    sent, errors = run.commands, run.errors
    assert proc.poll() is None, 'output_regulator exited early\n' + proc.log_tail()
    assert ros_processes.stop(proc) == 0
    log = proc.log_tail(200)
    assert 'output regulator (paper mode, exact internal model): N_r, N_c, N_h = 2, 3, 1' in log
    assert 'outside the workspace' in log  # the core's message about sample 100, logged by the node
    offline = offline_loop(n_steps)
    np.testing.assert_array_equal(sent, offline.tau)
    assert len(errors) == n_steps
    assert_errors_equal(errors, offline)  # /tracking/error = p(theta_k) - reference_k of the core's
    final = np.array([[e.vector.x, e.vector.y, e.vector.z] for e in errors[-50:]])
    assert np.all(np.abs(final) < 1e-5)  # measured 0.0031 mm at most in the last 50 steps
    counters = json.loads(stats.read_text())['counters']
    assert counters['ik_failures'] == 1 and counters['estimates_applied'] == 1


@pytest.mark.ros
@pytest.mark.parametrize(
    'params,message',
    [
        ({'mode': 'fast'}, "parameter 'mode' must be one of ('default', 'paper'), got 'fast'"),
        ({'default.n_cardiac': 1, 'default.n_coupled': 2}, 'n_coupled (2) must not exceed n_cardiac (1)'),
        ({'w_c_range': [30.0, 20.0]}, 'w_c_range must be (low, high)'),
    ],
)
def test_invalid_parameters_exit_with_a_clear_error(ros_processes, params, message):
    proc = ros_processes.start_node('regulator_pkg', 'output_regulator', params=params)
    assert_config_error(proc, 'output_regulator', f"parameter '{list(params)[-1]}'", message)


@pytest.mark.ros
def test_config_file_loads_and_the_node_stops_cleanly(ros_processes):
    """config/output_regulator.yaml declares every parameter with a valid value (no unknown keys:
    they would be silently ignored, so compare against the node's log line) and SIGINT exits 0."""
    proc = ros_processes.start_node(
        'regulator_pkg',
        'output_regulator',
        params_files=[REPO / 'config' / 'phantom.yaml', REPO / 'config' / 'output_regulator.yaml'],
    )
    deadline = time.monotonic() + 30.0
    wanted = 'output regulator (default mode, exact internal model): N_r, N_c, N_h = 4, 6, 3 (16 harmonics; 10 cardiac ones without breathing)'
    while wanted not in proc.log_tail() and time.monotonic() < deadline:
        assert proc.poll() is None, proc.log_tail()
        time.sleep(0.1)
    assert wanted in proc.log_tail()
    assert ros_processes.stop(proc) == 0, proc.log_tail()


def test_config_file_holds_exactly_the_node_parameters():
    """Every key of config/output_regulator.yaml is a parameter the node declares (an unknown key
    would be silently ignored), and floats are written as floats."""
    import yaml

    from regulator_pkg.core.regulator_params import RegulatorParams
    from tracking_common_pkg.core.parameter_fields import parameter_fields
    from tracking_controller_pkg.controller_node_params import ControllerNodeParams

    params = yaml.safe_load((REPO / 'config' / 'output_regulator.yaml').read_text())['output_regulator'][
        'ros__parameters'
    ]
    declared = {'mode'} | {
        f.name for cls in (RegulatorParams, ControllerNodeParams) for f, _ in parameter_fields(cls)
    }
    flat = {}
    for key, value in params.items():
        if isinstance(value, dict):
            assert key in ('default', 'paper'), key
            flat.update({f'{key}.{k}': v for k, v in value.items()})
        else:
            flat[key] = value
    block_keys = {k.split('.', 1)[1] for k in flat if '.' in k}
    undeclared = {k for k in flat if k.split('.')[-1] not in declared}
    assert not undeclared, undeclared
    assert block_keys == {
        'n_respiratory',
        'n_cardiac',
        'n_coupled',
        'n_cardiac_without_breathing',
        'observer_design',
        'engagement',
        'max_noise_gain',
        'observer_decay_rate',
        'observer_initial_decay_rate',
        'observer_settling_time',
        'margin_selection_ratio',
        'previous_cycle_weight',
    }
    ints = {f.name for f in dataclasses.fields(RegulatorParams) if f.type in (int, 'int')}
    assert {
        'n_respiratory',
        'n_cardiac',
        'n_coupled',
        'n_cardiac_without_breathing',
        'engagement_blend_min_samples',
    } <= ints
    for key, value in flat.items():
        if key.split('.')[-1] in ints:
            assert isinstance(value, int), key
        elif not isinstance(value, (str, list)):
            assert isinstance(value, float), key
