"""A node started alone (`ros2 run PKG NODE`) says what it waits for and how to change it."""

import importlib

import pytest
import rclpy

CASES = {
    'output_regulator': (
        'regulator_pkg.output_regulator',
        'OutputRegulatorNode',
        ['steps on each /joint_states from robot_sim', '(min_command_subscribers)', '-p lockstep:=false'],
    ),
    'frequency_estimator': (
        'heart_motion_pkg.frequency_estimator',
        'FrequencyEstimatorNode',
        ['waiting for samples on /heart/poi'],
    ),
    'robot_sim': (
        'robot_sim_pkg.robot_sim',
        'RobotSim',
        [
            'before the first step it waits (startup_timeout 60 s) for: 1 matched subscription(s) on /joint_states'
        ],
    ),
}


@pytest.mark.parametrize('node', sorted(CASES))
def test_node_alone_says_what_it_waits_for(node, capfd):
    module, name, fragments = CASES[node]
    context = rclpy.Context()
    rclpy.init(context=context, args=[])
    try:
        instance = getattr(importlib.import_module(module), name)(context=context)
        instance.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    err = capfd.readouterr().err
    for fragment in fragments:
        assert fragment in err, err
