"""Declare ROS parameters with descriptions and ranges in one line each."""

from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.node import Node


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
    return node.declare_parameter(name, default, descriptor).value
