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
import os
from pathlib import Path
import re
from typing import Any

from rclpy.node import Node
import yaml

from tracking_common_pkg.parameters import declare_dataclass

from .core.phantom_model import PhantomParams

_FIELD_IN_MESSAGE = re.compile(r'PhantomParams\.(\w+)')


def declare_phantom_parameters(node: Node, prefix: str = 'phantom.') -> PhantomParams:
    """Declare every ``PhantomParams`` field as read-only parameter ``<prefix><field>`` (description,
    units and range from the field's metadata) and build the set.

    Defaults are the PHANToM 1.5 values of Table 2 (``PhantomParams()``).

    Raises:
        ValueError: the values do not form a valid set (e.g. M indefinite); the message names the
            node and the parameter, e.g. ``parameter 'phantom.inertia' is invalid: ...``.
    """
    return declare_dataclass(node, PhantomParams, prefix=prefix)


def _renamed_error(exc: ValueError, origin: str) -> ValueError:
    """The dataclass's message, with the field named as the ``phantom.<field>`` parameter."""
    message = str(exc)
    match = _FIELD_IN_MESSAGE.search(message)
    name = f'phantom.{match.group(1)}' if match else 'phantom.*'
    return ValueError(f"{origin}: parameter '{name}' is invalid: {message}")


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
        raise _renamed_error(exc, origin) from None


__all__ = [
    'declare_phantom_parameters',
    'load_phantom_params',
    'phantom_section',
]
