"""Faults of a topic relay between two nodes (numpy only; used by the ``fault_relay`` node).

The relay stands between a publisher whose topic was remapped (``--ros-args -r``) and the
subscribers of the real topic; each message is forwarded in order, at the time
``RelaySchedule.release_s`` returns, possibly changed. A message is faulty when its stamp lies
in [start_s, start_s + length_s) counted from the first message's stamp (with ``origin_topic``:
from the later of that and the first stamp on that topic, ``/joint_states`` = robot_sim's first
step: in wall-clock mode the heart and the robot start seconds apart, in either order). Kinds:

* ``none``: forwarded at once, unchanged;
* ``delay``: each faulty message held a uniform random delay in [delay_min_s, delay_max_s]
  (seeded), never released before the one before it (order kept);
* ``burst``: faulty messages held and released together at the next multiple of
  ``burst_period_s`` of the relay's clock (a starved link that delivers in bursts);
* ``nan_values``: faulty messages forwarded at once with every value NaN (a NaN burst of the sensor or
  of the controller);
* ``stamp_jump``: faulty messages forwarded at once with ``stamp_jump_s`` added to their stamp
  (the publisher's clock jumped).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

from tracking_common_pkg.core.parameter_fields import check_parameters, parameter

RELAY_FAULTS = ('none', 'delay', 'burst', 'nan_values', 'stamp_jump')
MESSAGE_TYPES = ('point', 'command')


@dataclass(frozen=True)
class RelayFaultParams:
    """Parameters of the ``fault_relay`` node (module docstring)."""

    message_type: str = parameter(
        'command',
        'point: geometry_msgs/PointStamped; command: std_msgs/Float64MultiArray.',
        choices=MESSAGE_TYPES,
    )
    input_topic: str = parameter(
        '/effort_controller/commands_raw', 'Topic the relay reads (the remapped one).'
    )
    output_topic: str = parameter('/effort_controller/commands', 'Topic the relay publishes (the real one).')
    kind: str = parameter('none', 'Fault applied (module docstring).', choices=RELAY_FAULTS)
    start_s: float = parameter(
        0.0, 'Start of the fault window (message stamps)', units='s', low=0.0, high=1e6
    )
    length_s: float = parameter(1e6, 'Length of the fault window', units='s', low=0.0, high=1e6)
    delay_min_s: float = parameter(0.005, 'Kind delay: shortest delay', units='s', low=0.0, high=10.0)
    delay_max_s: float = parameter(0.05, 'Kind delay: longest delay', units='s', low=0.0, high=10.0)
    burst_period_s: float = parameter(0.1, 'Kind burst: release period', units='s', low=1e-3, high=10.0)
    stamp_jump_s: float = parameter(
        0.2, 'Kind stamp_jump: added to the stamps', units='s', low=-1e3, high=1e3
    )
    seed: int = parameter(1, 'Seed of the random delays.', low=0, high=2**31 - 1)
    min_output_subscribers: int = parameter(
        1, 'Forward nothing until the output topic has this many matched subscriptions.', low=0, high=64
    )
    origin_topic: str = parameter(
        '',
        "Count the window from the first sensor_msgs/JointState stamp on this topic ('' = from the "
        'first relayed message)',
    )
    stats_file: str = parameter('', 'If set, JSON counters are written there at shutdown.')

    def __post_init__(self) -> None:
        check_parameters(self)
        if self.delay_max_s < self.delay_min_s:
            raise ValueError(
                f'RelayFaultParams.delay_max_s={self.delay_max_s!r} must be >= delay_min_s={self.delay_min_s!r}'
            )


class RelaySchedule:
    """Decides, message by message, whether it is faulty and when it is released."""

    def __init__(self, params: RelayFaultParams) -> None:
        self.params = params
        self._rng = np.random.default_rng(params.seed)
        self._first_ns: int | None = None  # the window's origin
        self._first_message_ns: int | None = None
        self._origin_ns: int | None = None
        self._last_release = -math.inf

    def origin(self, stamp_ns: int) -> None:
        """The first ``origin_topic`` stamp [ns] (later ones are ignored)."""
        if self._origin_ns is None:
            self._origin_ns = stamp_ns

    def faulty(self, stamp_ns: int) -> bool:
        if self._first_message_ns is None:
            self._first_message_ns = stamp_ns
        if self._first_ns is None:
            if self.params.origin_topic:
                if self._origin_ns is None:  # the robot has not started: before the window
                    return False
                self._first_ns = max(self._origin_ns, self._first_message_ns)
            else:
                self._first_ns = stamp_ns
        t = (stamp_ns - self._first_ns) * 1e-9
        p = self.params
        return p.kind != 'none' and p.start_s <= t < p.start_s + p.length_s

    def release_s(self, receive_s: float, faulty: bool) -> float:
        """Release time [s, the relay's clock] of a message received at ``receive_s``."""
        p = self.params
        release = receive_s
        if faulty and p.kind == 'delay':
            release = receive_s + float(self._rng.uniform(p.delay_min_s, p.delay_max_s))
        elif faulty and p.kind == 'burst':
            release = math.ceil(receive_s / p.burst_period_s) * p.burst_period_s
        release = max(release, self._last_release)
        self._last_release = release
        return release
