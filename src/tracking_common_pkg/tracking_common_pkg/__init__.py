"""Shared contract of the heart tracking graph and the helpers every node uses.

``core/`` (ROS-free): the data types exchanged between the cores, the lockstep time base, the
controller input synchroniser and the parameter metadata of the cores' dataclasses. Node side:
topic names and QoS, message conversions, the one CDR codec of the hot path (``cdr_codec``), parameter declaration
from dataclass fields, per-node stats files, the ``main()`` pattern (``run_node``), process
management on loopback and the pytest fixtures for ROS processes. The controller node base is
not here: it lives in ``tracking_controller_pkg``.
"""
