"""Declare ROS parameters: from a core dataclass's fields (the one way), or one at a time.

Every node declares its parameters from frozen dataclasses whose fields carry
``tracking_common_pkg.core.parameter_fields.parameter`` metadata (description, units, range,
choices): the core's own parameter set, and a node-level dataclass for the ROS-only settings
(start-up gates, stats file, ...). Defaults therefore live in exactly one place, the dataclass,
and are never copied by hand into a node.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import MISSING, fields, is_dataclass
import re
from typing import Any, TypeVar

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.node import Node

from .core.parameter_fields import parameter_fields

T = TypeVar('T')


def declare(
    node: Node,
    name: str,
    default: Any,
    description: str,
    *,
    low: float | None = None,
    high: float | None = None,
    read_only: bool = True,
) -> Any:
    """Declare ``name`` with a description (and a range for numbers); return its value.

    Parameters are read-only by default: the nodes read them once at start-up, so changing one
    at run time would silently do nothing.

    Raises:
        ValueError: the given value is outside the range or of the wrong type (names the node
            and the parameter), so ``run_node`` reports it as a configuration error.
    """
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if low is not None or high is not None:
        if isinstance(default, bool):
            pass
        elif isinstance(default, int):
            descriptor.integer_range = [
                IntegerRange(
                    from_value=int(low if low is not None else -(2**31)),
                    to_value=int(high if high is not None else 2**31 - 1),
                    step=0,
                )
            ]
        elif isinstance(default, float):
            descriptor.floating_point_range = [
                FloatingPointRange(
                    from_value=float(low if low is not None else -1e300),
                    to_value=float(high if high is not None else 1e300),
                    step=0.0,
                )
            ]
    try:
        return node.declare_parameter(name, default, descriptor).value
    except (InvalidParameterValueException, InvalidParameterTypeException) as exc:
        raise ValueError(f"node {node.get_name()}: parameter '{name}' is invalid: {exc}") from None


def _to_ros(value: Any) -> Any:
    """A dataclass default as a ROS parameter value (tuples become lists)."""
    if isinstance(value, tuple):
        numeric = value and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        if numeric and any(isinstance(v, float) for v in value):
            return [float(v) for v in value]
        return list(value)
    return value


def from_parameter_value(value: Any, default: Any) -> Any:
    """A declared ROS parameter's value in the dataclass field's type (lists back to tuples)."""
    if isinstance(default, tuple):
        return tuple(value)
    return value


def field_default(cls: type, name: str, defaults: Any) -> Any:
    """Field ``name``'s default: from ``defaults`` (an instance or a mapping) if it has it, else the dataclass's."""
    if defaults is not None:
        if isinstance(defaults, Mapping):
            if name in defaults:
                return defaults[name]
        elif hasattr(defaults, name):
            return getattr(defaults, name)
    f = next(f for f in fields(cls) if f.name == name)
    if f.default is not MISSING:
        return f.default
    if f.default_factory is not MISSING:
        return f.default_factory()
    raise ValueError(f'{cls.__name__}.{name} has no default; pass it in defaults=')


def declare_fields(
    node: Node, cls: type, *, prefix: str = '', defaults: Any = None, skip: tuple[str, ...] = ()
) -> dict[str, Any]:
    """Declare every parameter field of dataclass ``cls`` as ``<prefix><field>``; return the values.

    ``defaults`` (an instance of ``cls`` or a mapping) overrides the dataclass's own defaults, e.g.
    with a mode preset; fields named in ``skip`` are not declared.
    """
    values: dict[str, Any] = {}
    for f, info in parameter_fields(cls):
        if f.name in skip:
            continue
        default = field_default(cls, f.name, defaults)
        value = declare(
            node,
            prefix + f.name,
            _to_ros(default),
            info.full_description,
            low=info.low,
            high=info.high,
        )
        values[f.name] = from_parameter_value(value, default)
    return values


_FIELD_IN_MESSAGE = re.compile(r'\b(\w+)\.(\w+)\b')


def parameter_error(exc: ValueError, cls: type, node_name: str, prefix: str = '') -> ValueError:
    """``exc`` from building ``cls`` as a message naming the node and the ROS parameter."""
    message = str(exc)
    names = {f.name for f, _ in parameter_fields(cls)}
    for owner, name in _FIELD_IN_MESSAGE.findall(message):
        if owner == cls.__name__ and name in names:
            return ValueError(f"node {node_name}: parameter '{prefix}{name}' is invalid: {message}")
    return ValueError(f'node {node_name}: invalid {cls.__name__} parameters: {message}')


def declare_dataclass(
    node: Node,
    cls: type[T],
    *,
    prefix: str = '',
    defaults: Any = None,
    fixed: Mapping[str, Any] | None = None,
) -> T:
    """Declare ``cls``'s parameter fields (``declare_fields``) and build the validated instance.

    ``fixed`` supplies the fields that are not ROS parameters (or that the node sets itself, such
    as a control rate shared with other parameter sets); they are not declared.

    Raises:
        ValueError: the values do not form a valid ``cls``; the message names the node and the
            parameter (``node robot_sim: parameter 'control_rate' is invalid: ...``).
    """
    if not is_dataclass(cls):
        raise TypeError(f'{cls!r} is not a dataclass')
    fixed = dict(fixed or {})
    values = declare_fields(node, cls, prefix=prefix, defaults=defaults, skip=tuple(fixed))
    try:
        return cls(**values, **fixed)
    except ValueError as exc:
        raise parameter_error(exc, cls, node.get_name(), prefix) from None


def declare_with_presets(
    node: Node,
    cls: type[T],
    presets: Mapping[str, Any],
    *,
    preset_fields: tuple[str, ...],
    default_mode: str,
    mode_parameter: str = 'mode',
    fixed: Mapping[str, Any] | None = None,
    defaults: Any = None,
) -> tuple[str, T]:
    """Declare a preset selector and one block of parameters per preset; build ``cls``.

    The ROS layout (as in ``config/output_regulator.yaml``)::

        mode: 'default'            # selects the block below
        default: {observer_decay_rate: 1.0, ...}
        paper:   {observer_decay_rate: 6.0, ...}
        shared_field: ...

    ``presets`` maps each mode name to its values (an instance of ``cls`` or a mapping holding at
    least ``preset_fields``); ``<mode>.<field>`` is declared for every mode and field of
    ``preset_fields`` (so a user can tune either block), the other parameter fields of ``cls`` once
    at the top level (defaults from ``defaults`` or the dataclass), and the instance is built from
    the selected block plus the shared values plus ``fixed``; a parameter field of ``cls`` named
    like the selector (``mode``) takes the selected mode unless ``fixed`` sets it. No sentinel
    values: every value the node uses is a declared parameter with its real default.

    Returns:
        (mode, instance).

    Raises:
        ValueError: an unknown mode, or values that do not form a valid ``cls`` (the message names
            the node and the parameter, e.g. ``parameter 'paper.observer_decay_rate'``).
    """
    modes = tuple(presets)
    if default_mode not in modes:
        raise ValueError(f'declare_with_presets: default_mode {default_mode!r} is not one of {modes}')
    mode = declare(
        node,
        mode_parameter,
        default_mode,
        f'Preset: selects the block <{mode_parameter}>.*; one of {", ".join(modes)}.',
    )
    if mode not in modes:
        raise ValueError(
            f"node {node.get_name()}: parameter '{mode_parameter}' must be one of {modes}, got {mode!r}"
        )
    infos = dict(parameter_fields(cls))
    by_name = {f.name: info for f, info in infos.items()}
    unknown = [name for name in preset_fields if name not in by_name]
    if unknown:
        raise ValueError(f'declare_with_presets: {unknown} are not parameter fields of {cls.__name__}')
    blocks: dict[str, dict[str, Any]] = {}
    for m in modes:
        blocks[m] = {}
        for name in preset_fields:
            info = by_name[name]
            default = field_default(cls, name, presets[m])
            value = declare(
                node, f'{m}.{name}', _to_ros(default), info.full_description, low=info.low, high=info.high
            )
            blocks[m][name] = from_parameter_value(value, default)
    fixed = dict(fixed or {})
    if mode_parameter in by_name and mode_parameter not in fixed:
        fixed[mode_parameter] = mode  # the selector is also the dataclass field of that name
    shared = declare_fields(node, cls, defaults=defaults, skip=tuple(preset_fields) + tuple(fixed))
    try:
        return mode, cls(**shared, **blocks[mode], **fixed)
    except ValueError as exc:
        error = parameter_error(exc, cls, node.get_name())
        for name in preset_fields:
            text = str(error).replace(f"parameter '{name}'", f"parameter '{mode}.{name}'")
            if text != str(error):
                return_error = ValueError(text)
                raise return_error from None
        raise error from None


__all__ = [
    'declare',
    'declare_dataclass',
    'declare_fields',
    'declare_with_presets',
    'field_default',
    'from_parameter_value',
    'parameter_error',
]
