"""Parameter metadata on dataclasses (core, no rclpy) and its declaration on a real node."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from tracking_common_pkg.core.parameter_fields import check_parameters, parameter, parameter_fields


@dataclass(frozen=True)
class _Example:
    rate: float = parameter(100.0, 'Sample rate', units='Hz', low=1.0, high=1000.0)
    mode: str = parameter('a', 'Preset', choices=('a', 'b'))
    gains: tuple[float, float] = parameter((1.0, 2.0), 'Two gains', units='1/s', low=0.0)
    count: int = parameter(3, 'How many', low=1, high=10)
    derived: float = 0.0

    def __post_init__(self) -> None:
        check_parameters(self)


def test_fields_with_metadata_are_parameters_in_order():
    assert [f.name for f, _ in parameter_fields(_Example)] == ['rate', 'mode', 'gains', 'count']
    info = dict((f.name, i) for f, i in parameter_fields(_Example))
    assert info['rate'].full_description == 'Sample rate [Hz].'
    assert info['mode'].full_description == 'Preset One of a, b.'


@pytest.mark.parametrize(
    ('kwargs', 'text'),
    [
        ({'rate': 0.5}, r'_Example.rate must be in \[1, 1000\] Hz, got 0.5'),
        ({'rate': float('nan')}, r'_Example.rate must be in'),
        ({'mode': 'c'}, r"_Example.mode must be one of \('a', 'b'\), got 'c'"),
        ({'gains': (1.0, -1.0)}, r'_Example.gains must be in \[0, inf\] 1/s'),
        ({'count': 11}, r'_Example.count must be in \[1, 10\]'),
    ],
)
def test_check_parameters_names_field_and_value(kwargs, text):
    with pytest.raises(ValueError, match=text):
        _Example(**kwargs)


def test_description_is_required():
    with pytest.raises(ValueError, match='description'):
        parameter(1.0)


@pytest.mark.ros
def test_declare_dataclass_on_a_node_uses_defaults_overrides_and_names_bad_parameter():
    import rclpy
    from rclpy.parameter import Parameter

    from tracking_common_pkg.parameters import declare_dataclass

    rclpy.init()
    try:
        node = rclpy.create_node('param_probe', parameter_overrides=[Parameter('x.rate', value=250.0)])
        params = declare_dataclass(node, _Example, prefix='x.', defaults={'count': 5}, fixed={'derived': 1.5})
        assert params == _Example(rate=250.0, count=5, derived=1.5)
        described = node.describe_parameter('x.rate')
        assert described.description == 'Sample rate [Hz].'
        assert described.read_only
        assert described.floating_point_range[0].from_value == 1.0
        assert node.get_parameter('x.gains').value == [1.0, 2.0]
        assert 'x.derived' not in node._parameters
        node.destroy_node()
        bad = rclpy.create_node(
            'param_probe_bad', parameter_overrides=[Parameter('gains', value=[1.0, -2.0])]
        )
        with pytest.raises(ValueError, match=r"node param_probe_bad: parameter 'gains' is invalid"):
            declare_dataclass(bad, _Example)
        bad.destroy_node()
    finally:
        rclpy.try_shutdown()


@pytest.mark.ros
def test_declare_with_presets_selects_block_and_names_block_parameter():
    import rclpy
    from rclpy.parameter import Parameter

    from tracking_common_pkg.parameters import declare_with_presets

    presets = {'a': {'rate': 100.0, 'count': 2}, 'b': {'rate': 500.0, 'count': 4}}
    rclpy.init()
    try:
        node = rclpy.create_node(
            'preset_probe',
            parameter_overrides=[Parameter('mode', value='b'), Parameter('b.count', value=7)],
        )
        mode, params = declare_with_presets(
            node, _Example, presets, preset_fields=('rate', 'count'), default_mode='a', fixed={'mode': 'b'}
        )
        assert mode == 'b'
        assert params == _Example(rate=500.0, count=7, mode='b')
        assert node.get_parameter('a.rate').value == 100.0
        node.destroy_node()
        bad = rclpy.create_node('preset_probe_bad', parameter_overrides=[Parameter('a.count', value=0)])
        with pytest.raises(ValueError, match=r'preset_probe_bad: parameter .a.count. is invalid'):
            declare_with_presets(
                bad, _Example, presets, preset_fields=('rate', 'count'), default_mode='a', fixed={'mode': 'a'}
            )
        bad.destroy_node()
        wrong = rclpy.create_node('preset_probe_wrong', parameter_overrides=[Parameter('mode', value='z')])
        with pytest.raises(ValueError, match=r"parameter 'mode' must be one of \('a', 'b'\), got 'z'"):
            declare_with_presets(
                wrong, _Example, presets, preset_fields=('rate',), default_mode='a', fixed={'mode': 'a'}
            )
        wrong.destroy_node()
    finally:
        rclpy.try_shutdown()
