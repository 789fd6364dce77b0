"""ControllerSpec: what a controller node declares about its core is checked when the class is made."""

import pytest

from tracking_controller_pkg.core.computed_torque_pd import ComputedTorquePdParams
from tracking_controller_pkg.tracking_controller_node import ControllerSpec


def test_spec_needs_a_dataclass_and_presets_with_their_fields():
    with pytest.raises(TypeError, match='must be a dataclass'):
        ControllerSpec('x', dict)
    with pytest.raises(ValueError, match='presets and preset_fields together'):
        ControllerSpec('x', ComputedTorquePdParams, presets={'a': {}})
    with pytest.raises(ValueError, match=r"node_fields \['rate'\] are not ControllerNodeParams fields"):
        ControllerSpec('x', ComputedTorquePdParams, node_fields=('rate',))
    assert ControllerSpec('x', ComputedTorquePdParams).node_fields == ('control_rate',)


def test_counters_at_shutdown_are_not_logged_once_the_context_is_invalid(capfd):
    """SIGINT shuts the context down before destroy_node: the last counters go to stderr, not
    through the logger (rosout: 'publisher's context is invalid')."""
    import rclpy

    from tracking_controller_pkg.computed_torque_pd import ComputedTorquePdNode

    context = rclpy.Context()
    rclpy.init(context=context, args=[])
    node = ComputedTorquePdNode(context=context)
    node.sync.counters.non_finite_heart = 3
    rclpy.shutdown(context=context)
    node.destroy_node()
    err = capfd.readouterr().err
    assert '[computed_torque_pd] counters: non_finite_heart=3' in err
    assert 'context is invalid' not in err and 'Failed to publish' not in err
