"""The PHANToM parameter set (``PhantomParams``) as ROS parameters ``phantom.*`` and from YAML.

``config/phantom.yaml`` holds one parameter set under the wildcard node key, so every node that
is given the file (robot_sim, the controllers) reads the same robot::

    /**:
      ros__parameters:
        phantom:
          l1: 0.215
          inertia: [28.328e-4, ...]

A model-mismatch experiment passes different ``phantom.*`` values to the controller node only
(``-p phantom.inertia:=[...]`` after the file), so the plant and the controller's model differ.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import fields
import os
from pathlib import Path
import re
from typing import Any

from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.node import Node
import yaml

from .core.phantom_model import GRAVITY_FORMS, PhantomParams

#: Description of each ``PhantomParams`` field as a ROS parameter (units included).
PHANTOM_PARAMETER_DESCRIPTIONS = {
    'l1': 'Link 1 length l1 [m] (kinematics eq. 9; PHANToM 1.5: 0.215).',
    'l2': 'Link 2 length l2 [m] (PHANToM 1.5: 0.170).',
    'inertia': 'Inertia parameters (I0, I1, I2, I3, I4, I5) of Table 2 [kg m^2]; must keep M(theta) '
    'positive definite.',
    'gravity': 'Gravity coefficients (T0, T1) of Table 2 [N m].',
    'gravity_form': f'Gravity vector form, one of {GRAVITY_FORMS}: kinematic N3 = T1 sin t3 '
    '(consistent with the y-up kinematics), paper_table N3 = T1 cos t3 (Table 1 as printed).',
    'torque_continuous': 'Continuous joint torque limits [N m] (Maxon RE25 through the capstans).',
    'torque_peak': 'Peak joint torque limits [N m]; the plant saturates here.',
    'joint_lower': 'Lower joint limits [rad] (counted by the plant, not enforced).',
    'joint_upper': 'Upper joint limits [rad] (counted by the plant, not enforced).',
}

_FIELD_IN_MESSAGE = re.compile(r'PhantomParams\.(\w+)')


def _descriptor(name: str) -> ParameterDescriptor:
    descriptor = ParameterDescriptor(description=PHANTOM_PARAMETER_DESCRIPTIONS[name], read_only=True)
    if name in ('l1', 'l2'):
        descriptor.floating_point_range = [FloatingPointRange(from_value=1e-3, to_value=10.0, step=0.0)]
    return descriptor


def _renamed_error(exc: ValueError, prefix: str, origin: str) -> ValueError:
    """The dataclass's message, with the field named as the parameter the user set."""
    message = str(exc)
    match = _FIELD_IN_MESSAGE.search(message)
    name = f'{prefix}{match.group(1)}' if match else f'{prefix}*'
    return ValueError(f"{origin}: parameter '{name}' is invalid: {message}")


def declare_phantom_parameters(node: Node, prefix: str = 'phantom.') -> PhantomParams:
    """Declare every ``PhantomParams`` field as parameter ``<prefix><field>`` and build the set.

    Defaults are the PHANToM 1.5 values of Table 2 (``PhantomParams()``); parameters are read-only.

    Raises:
        ValueError: the values do not form a valid set (e.g. M indefinite); the message names the
            node and the parameter, e.g. ``parameter 'phantom.inertia' is invalid: ...``.
    """
    defaults = PhantomParams()
    values: dict[str, Any] = {}
    for f in fields(PhantomParams):
        default = getattr(defaults, f.name)
        if isinstance(default, tuple):
            default = [float(v) for v in default]
        values[f.name] = node.declare_parameter(prefix + f.name, default, _descriptor(f.name)).value
    try:
        return PhantomParams.from_mapping(values)
    except ValueError as exc:
        raise _renamed_error(exc, prefix, f'node {node.get_name()}') from None


def phantom_section(document: Mapping[str, Any]) -> Mapping[str, Any]:
    """The ``phantom`` mapping in a parameters document (``<node or /**>: ros__parameters: phantom:``).

    A mapping without ``ros__parameters`` is taken as the section itself (``{'phantom': {...}}``
    or the field mapping directly).
    """
    for key, value in document.items():
        if isinstance(value, Mapping) and 'ros__parameters' in value:
            params = value['ros__parameters'] or {}
            if 'phantom' in params:
                return params['phantom']
            raise ValueError(f"no 'phantom' section under '{key}: ros__parameters'")
    if 'phantom' in document:
        return document['phantom']
    return document


def load_phantom_params(path_or_mapping: str | os.PathLike | Mapping[str, Any]) -> PhantomParams:
    """Read a PHANToM parameter set offline, e.g. from ``config/phantom.yaml``.

    Accepts a path to a ROS parameters file, a parsed document, or the field mapping itself.

    Raises:
        ValueError: unreadable file, missing section, unknown field or invalid values (the
            message names the file and the ``phantom.<field>`` parameter).
    """
    origin = 'mapping'
    if isinstance(path_or_mapping, (str, os.PathLike)):
        path = Path(path_or_mapping)
        origin = str(path)
        try:
            document = yaml.safe_load(path.read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise ValueError(f'{origin}: cannot read the PHANToM parameters: {exc}') from None
        if not isinstance(document, Mapping):
            raise ValueError(f'{origin}: expected a YAML mapping, got {type(document).__name__}')
    else:
        document = path_or_mapping
    try:
        section = phantom_section(document)
        return PhantomParams.from_mapping(dict(section))
    except ValueError as exc:
        raise _renamed_error(exc, 'phantom.', origin) from None


__all__ = [
    'PHANTOM_PARAMETER_DESCRIPTIONS',
    'declare_phantom_parameters',
    'load_phantom_params',
    'phantom_section',
]
