"""Parameter metadata on the cores' frozen dataclasses: one source for defaults, ranges and units.

A core parameter dataclass declares each tunable field with :func:`parameter`::

    @dataclass(frozen=True)
    class ObserverParams:
        decay_rate: float = parameter(1.0, 'Observer decay rate', units='1/s', low=0.01, high=100.0)
        mode: str = parameter('default', 'Preset', choices=('default', 'paper'))

        def __post_init__(self) -> None:
            check_parameters(self)          # ranges and choices from the metadata, once

The metadata is plain data (no rclpy): ``tracking_common_pkg.parameters.declare_dataclass`` turns
every such field into a ROS parameter with its description, units and range (as
generate_parameter_library does for C++ nodes), and offline code builds the same dataclass
directly. Fields declared without :func:`parameter` are not ROS parameters (derived values, nested
parameter sets the node builds itself).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import MISSING, Field, dataclass, field, fields, is_dataclass
import math
from typing import Any

#: Key of :class:`ParameterInfo` in a dataclass field's metadata.
PARAMETER_METADATA_KEY = 'ros_parameter'


@dataclass(frozen=True)
class ParameterInfo:
    """What a ROS parameter needs beyond its name and default.

    Attributes:
        description: one sentence, what the value means (units are appended from ``units``).
        units: SI units of the value ('' for dimensionless, 'rad/s', 'N m', ...).
        low, high: inclusive numeric range, or None for unbounded (also applied to every entry of
            a numeric array).
        choices: the allowed values of a string parameter, or None.
    """

    description: str
    units: str = ''
    low: float | None = None
    high: float | None = None
    choices: tuple[str, ...] | None = None

    @property
    def full_description(self) -> str:
        """Description with units and choices, as shown by ``ros2 param describe``."""
        text = self.description.rstrip()
        if self.units and f'[{self.units}]' not in text:
            text = f'{text.rstrip(".")} [{self.units}].'
        if self.choices:
            text = f'{text} One of {", ".join(self.choices)}.'
        return text


def parameter(
    default: Any = MISSING,
    description: str = '',
    *,
    units: str = '',
    low: float | None = None,
    high: float | None = None,
    choices: tuple[str, ...] | None = None,
    default_factory: Any = MISSING,
) -> Any:
    """A dataclass field that is also a ROS parameter (see the module docstring)."""
    if not description:
        raise ValueError('parameter(): a description is required')
    info = ParameterInfo(
        description=description,
        units=units,
        low=low,
        high=high,
        choices=tuple(choices) if choices is not None else None,
    )
    metadata = {PARAMETER_METADATA_KEY: info}
    if default_factory is not MISSING:
        return field(default_factory=default_factory, metadata=metadata)
    return field(default=default, metadata=metadata)


def parameter_info(f: Field) -> ParameterInfo | None:
    """The field's :class:`ParameterInfo`, or None if it is not a ROS parameter."""
    return f.metadata.get(PARAMETER_METADATA_KEY)


def parameter_fields(cls_or_instance: Any) -> Iterator[tuple[Field, ParameterInfo]]:
    """The fields of a dataclass that are ROS parameters, in declaration order."""
    if not is_dataclass(cls_or_instance):
        raise TypeError(f'{cls_or_instance!r} is not a dataclass')
    for f in fields(cls_or_instance):
        info = parameter_info(f)
        if info is not None:
            yield f, info


def check_value(owner: str, name: str, value: Any, info: ParameterInfo) -> None:
    """Raise ``ValueError`` naming ``owner.name`` if ``value`` breaks ``info``'s range or choices."""
    if info.choices is not None:
        if value not in info.choices:
            raise ValueError(f'{owner}.{name} must be one of {info.choices}, got {value!r}')
        return
    if isinstance(value, str) or (info.low is None and info.high is None):
        return
    values = value if isinstance(value, (tuple, list)) else (value,)
    for v in values:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            continue
        if (
            not math.isfinite(v)
            or (info.low is not None and v < info.low)
            or (info.high is not None and v > info.high)
        ):
            low = '-inf' if info.low is None else f'{info.low:g}'
            high = 'inf' if info.high is None else f'{info.high:g}'
            units = f' {info.units}' if info.units else ''
            raise ValueError(f'{owner}.{name} must be in [{low}, {high}]{units}, got {value!r}')


def check_parameters(instance: Any) -> None:
    """Check every parameter field of a dataclass instance against its metadata (once, in
    ``__post_init__``); raise ``ValueError`` naming the class, the field and the value."""
    owner = type(instance).__name__
    for f, info in parameter_fields(instance):
        check_value(owner, f.name, getattr(instance, f.name), info)


__all__ = [
    'PARAMETER_METADATA_KEY',
    'ParameterInfo',
    'check_parameters',
    'check_value',
    'parameter',
    'parameter_fields',
    'parameter_info',
]
