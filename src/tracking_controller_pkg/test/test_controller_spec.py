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
