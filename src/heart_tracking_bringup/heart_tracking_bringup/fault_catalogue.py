"""The fault campaign's faults (issue 10, "Fault campaign"): what each injects, and how.

Each ``Fault`` is one mechanism, documented where it lives:

* heart data: a transformed heart bag (``fault_data``), or a NaN burst on the wire
  (``fault_relay`` between heart_source, remapped to /heart/poi_raw, and /heart/poi), or wrong
  initial frequencies (parameters of the regulator);
* estimator: ``estimate_fault_injector`` started in frequency_estimator's place
  (``runner_hooks.NodeLaunch``);
* processes: ``runner_hooks.ProcessAction`` (SIGKILL = crash, SIGSTOP = hang) at a simulated time;
* timing (wall clock): ``fault_relay`` between the controller (remapped to
  /effort_controller/commands_raw) and robot_sim, or on /heart/poi for a clock jump.

``exit_codes`` are the codes a correct graph may end with: 0 (ran to the end), 3 (a node failed
or the graph stalled: the message names it), 6 (the safety supervisor acted).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
import math
import signal

from .experiment import CONTROLLERS, gating_parameters
from .fault_data import DataFault
from .runner_hooks import NodeLaunch, ProcessAction

PKG = 'heart_tracking_bringup'
EXIT_OK, EXIT_FAILED, EXIT_SAFETY = 0, 3, 6
ESTIMATING = ('output_regulator', 'mpc_controller')  # controllers that read /heart/frequencies


@dataclass(frozen=True)
class Fault:
    """One fault of the campaign (module docstring). ``at_s``: when it strikes [s of the run]."""

    name: str
    group: str
    description: str
    at_s: float = math.nan
    data: tuple[DataFault, ...] = ()
    parameters: Mapping[str, Mapping[str, object]] = field(default_factory=dict)
    launches: Mapping[str, NodeLaunch] = field(default_factory=dict)
    extra_nodes: Mapping[str, NodeLaunch] = field(default_factory=dict)
    actions: tuple[ProcessAction, ...] = ()
    wall_clock: bool = False
    controllers: tuple[str, ...] = CONTROLLERS
    exit_codes: tuple[int, ...] = (EXIT_OK, EXIT_SAFETY)
    names: str = ''  # a word the run's message must contain (the cause), '' = any
    hides_heart: bool = False  # the heart moves unseen from at_s (dropout, NaN burst, early end)
    hidden_at_s: float = math.nan  # when it hides the heart, if not at_s (a combined fault)

    @property
    def hidden_s(self) -> float:
        """When the heart is hidden [s] (NaN if never): the safe state is due heart_timeout later."""
        if not self.hides_heart:
            return math.nan
        return self.at_s if math.isnan(self.hidden_at_s) else self.hidden_at_s

    @property
    def kills_recorder(self) -> bool:
        return any(a.node == 'bag_recorder' and a.signal == signal.SIGKILL for a in self.actions)


def _relay(kind: str, message_type: str, at_s: float, length_s: float, min_out: int, **extra) -> NodeLaunch:
    raw = '/heart/poi' if message_type == 'point' else '/effort_controller/commands'
    params = {
        'message_type': message_type,
        'input_topic': raw + '_raw',
        'output_topic': raw,
        'kind': kind,
        'start_s': at_s,
        'length_s': length_s,
        'min_output_subscribers': min_out,
        **extra,
    }
    return NodeLaunch(PKG, 'fault_relay', parameters=params)


def _poi_relay(kind: str, at_s: float, length_s: float, **extra) -> dict:
    """heart_source -> /heart/poi_raw -> fault_relay -> /heart/poi (estimator, controller, recorder)."""
    # the relay waits for every /heart/poi subscriber the source would have waited for
    subscribers = gating_parameters(CONTROLLERS[0])['heart_source']['min_poi_subscribers']
    return {
        'launches': {
            'heart_source': NodeLaunch(
                'heart_motion_pkg', 'heart_source', ('-r', '/heart/poi:=/heart/poi_raw')
            )
        },
        'extra_nodes': {'poi_fault_relay': _relay(kind, 'point', at_s, length_s, subscribers, **extra)},
        # the relay, and the recorder of the truth (else wall clock loses the first truth samples)
        'parameters': {'heart_source': {'min_poi_subscribers': 1, 'min_truth_subscribers': 1}},
    }


def _command_relay(kind: str, at_s: float, length_s: float, controller: str, **extra) -> dict:
    """controller -> /effort_controller/commands_raw -> fault_relay -> robot_sim (+ recorder)."""
    from .experiment import CONTROLLER_PACKAGES

    remap = ('-r', '/effort_controller/commands:=/effort_controller/commands_raw')
    subscribers = gating_parameters(controller)[controller]['min_command_subscribers']
    return {
        'launches': {controller: NodeLaunch(CONTROLLER_PACKAGES[controller], controller, remap)},
        'extra_nodes': {'command_fault_relay': _relay(kind, 'command', at_s, length_s, subscribers, **extra)},
        'parameters': {controller: {'min_command_subscribers': 1}},
    }


def _estimates(kind: str, at_s: float, **extra) -> dict:
    params = {f'fault.{k}': v for k, v in {'kind': kind, 'start_s': at_s, **extra}.items()}
    return {
        'launches': {'frequency_estimator': NodeLaunch(PKG, 'estimate_fault_injector', parameters=params)}
    }


def _initial(factor: float) -> dict:
    """The regulator's initial frequencies (used until its first usable estimate) times ``factor``.

    Only the regulator has them; the estimator's default start searches the data, and its
    ``given`` start refuses initial values outside its plausible bands (it exits 2 at start-up)."""
    return {
        'parameters': {'output_regulator': {'initial_w_r': 2.146 * factor, 'initial_w_c': 12.591 * factor}},
        'controllers': ('output_regulator',),
    }


#: A fault that hides the heart must end in the safe state: exit 6, cause heart_data_stopped.
_HIDDEN: dict = {'exit_codes': (EXIT_SAFETY,), 'names': 'heart_data_stopped'}


def combine(name: str, faults: Sequence[Fault], controllers: tuple[str, ...] | None = None) -> Fault:
    """Several faults in one run (their data faults in order, nodes, parameters and actions
    merged); strikes at the earliest; allows only the exit codes every part allows, and names the
    cause the first part names that does not hide the heart."""
    params: dict = {}
    for f in faults:
        for node, values in f.parameters.items():
            params.setdefault(node, {}).update(values)
    codes = set(faults[0].exit_codes).intersection(*(f.exit_codes for f in faults[1:]))
    return Fault(
        name,
        '+'.join(dict.fromkeys(f.group for f in faults)),
        '; '.join(f.description for f in faults),
        min((f.at_s for f in faults if not math.isnan(f.at_s)), default=math.nan),
        tuple(d for f in faults for d in f.data),
        params,
        {k: v for f in faults for k, v in f.launches.items()},
        {k: v for f in faults for k, v in f.extra_nodes.items()},
        tuple(a for f in faults for a in f.actions),
        any(f.wall_clock for f in faults),
        controllers or faults[0].controllers,
        tuple(sorted(codes)),
        # a hidden heart's cause is not required: with other faults another check may come first
        next((f.names for f in faults if f.names and not f.hides_heart), ''),
        any(f.hides_heart for f in faults),
        min((f.hidden_s for f in faults if f.hides_heart), default=math.nan),
    )


def catalogue(at_s: float, scenario: str, controller: str = 'output_regulator') -> dict[str, Fault]:
    """Every fault, striking at ``at_s``; ``scenario``: synthesis file of the bag (ectopic beat);
    ``controller``: the one whose command topic a timing relay takes over."""
    t = at_s
    kill = signal.SIGKILL
    faults = [
        Fault('none', 'reference', 'no fault (the reference run)'),
        Fault(
            'dropout',
            'heart data',
            f'no heart samples for 0.5 s from {t:g} s',
            t,
            (DataFault('dropout', t, 0.5),),
            hides_heart=True,
            **_HIDDEN,
        ),
        Fault('outlier', 'heart data', f'one sample 10 mm off at {t:g} s', t, (DataFault('outlier', t),)),
        Fault(
            'nan_burst',
            'heart data',
            f'/heart/poi NaN for 0.2 s from {t:g} s',
            t,
            **_poi_relay('nan_values', t, 0.2),
            hides_heart=True,
            **_HIDDEN,
        ),
        Fault(
            'rate_step',
            'heart data',
            f'heart (and breathing) rate +30 % from {t:g} s',
            t,
            (DataFault('rate_step', t),),
        ),
        Fault(
            'ectopic',
            'heart data',
            f'a premature beat at {t:g} s',
            t,
            (DataFault('ectopic', t, scenario=scenario),),
        ),
        Fault(
            'sensor_25hz', 'heart data', 'the sensor at 25 Hz', 0.0, (DataFault('resample', rate_hz=25.0),)
        ),
        Fault('initial_x2', 'heart data', 'initial frequencies x2 (regulator)', 0.0, **_initial(2.0)),
        Fault('initial_x0.5', 'heart data', 'initial frequencies x0.5 (regulator)', 0.0, **_initial(0.5)),
        Fault(
            'ends_early',
            'heart data',
            f'the heart bag ends at {t:g} s',
            t,
            (DataFault('ends_early', t),),
            hides_heart=True,
            **_HIDDEN,
        ),
        Fault(
            'no_estimates',
            'estimator',
            'no estimate at all',
            0.0,
            **_estimates('silent', 0.0),
            controllers=ESTIMATING,
            exit_codes=(EXIT_FAILED, EXIT_SAFETY),
            names='stall',
        ),
        Fault(
            'nan_estimates',
            'estimator',
            'NaN frequencies, status ok',
            0.0,
            **_estimates('nan_values', 0.0),
            controllers=ESTIMATING,
        ),
        Fault(
            'negative_estimates',
            'estimator',
            'negative frequencies',
            0.0,
            **_estimates('negative', 0.0),
            controllers=ESTIMATING,
        ),
        Fault(
            'estimates_10x',
            'estimator',
            'frequencies 10x off',
            0.0,
            **_estimates('scale', 0.0, scale=10.0),
            controllers=ESTIMATING,
        ),
        Fault(
            'estimates_late',
            'estimator',
            'each estimate 0.5 s late (wall)',
            0.0,
            **_estimates('late', 0.0, delay_s=0.5),
            controllers=ESTIMATING,
        ),
    ]
    for node, label in (
        (controller, 'kill_controller'),
        ('robot_sim', 'kill_robot_sim'),
        ('bag_recorder', 'kill_recorder'),
        ('heart_source', 'kill_heart_source'),
    ):
        faults.append(
            Fault(
                label,
                'process',
                f'{node} killed (SIGKILL) at {t:g} s',
                t,
                actions=(ProcessAction(t, node, kill),),
                exit_codes=(EXIT_FAILED, EXIT_SAFETY),
                names=node,
            )
        )
    faults += [
        Fault(
            'hang_controller',
            'process',
            f'{controller} stopped (SIGSTOP, a hang) at {t:g} s',
            t,
            actions=(ProcessAction(t, controller, signal.SIGSTOP),),
            exit_codes=(EXIT_FAILED, EXIT_SAFETY),
            names='stall',
        ),
        Fault(
            'command_delay',
            'timing',
            f'commands delayed 5-50 ms from {t:g} s (wall clock)',
            t,
            **_command_relay('delay', t, 1e6, controller),
            wall_clock=True,
        ),
        Fault(
            'command_bursts',
            'timing',
            f'commands in bursts every 100 ms for 1 s from {t:g} s (wall clock)',
            t,
            **_command_relay('burst', t, 1.0, controller),
            wall_clock=True,
        ),
        Fault(
            'clock_jump',
            'timing',
            f'heart stamps jump +0.2 s at {t:g} s (wall clock)',
            t,
            # the window counts from robot_sim's first step (the heart starts earlier in wall clock)
            **_poi_relay('stamp_jump', t, 1e6, stamp_jump_s=0.2, origin_topic='/joint_states'),
            wall_clock=True,
            hides_heart=True,  # samples from the sensor's future are not valid heart data
            exit_codes=(EXIT_SAFETY,),  # the safe state, whatever check comes first (envelope too)
        ),
    ]
    return {f.name: f for f in faults}
