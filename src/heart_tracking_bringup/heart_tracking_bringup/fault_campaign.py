"""``cardiac faults``: each fault of ``fault_catalogue`` through the real graph, and the table.

Every (fault, controller) is one ``GraphRunner`` run over DDS (lockstep unless the fault is a
wall-clock timing fault) on a short stretch of a heart bag, in ``<out>/<fault>/<controller>/``
(the faulty heart bag, if any, in ``heart_bag/``, the run in ``run/``). The evidence comes from
the recorded bag (``fault_analysis``) and the runner's result; the invariants each row must hold:

* ``envelope``: the largest distance from the tip to the latest valid measured POI after the
  settle time, less the heart's largest speed times that sample's age (the supervisor's
  sample-age-aware envelope, ``envelope_judge.envelope_distances_mm``; the raw distance and the
  distance to the real heart are reported too) is at most ``envelope_mm + margin_mm`` (checked
  once the safety supervisor publishes /diagnostics; for 0.1 s after its acquisition ends the
  tip is held to the acquisition envelope, which shrinks then); for a fault that hides the heart the safe
  state must come within ``heart_timeout_s`` + 50 ms of the last valid sample the robot had (plus,
  in wall clock, the longest time robot_sim's process recorded no step meanwhile: a starved
  process's supervisor cannot act; on a real robot it runs in a real-time loop);
* ``finite``: no non-finite torque reached the plant (/joint_states effort);
* ``recorded``: the bag holds every message stamped before the fault, and, when every publisher
  shut down by itself, exactly the per-topic counts in the publishers' stats (lockstep; in
  wall-clock mode the recorder's own counts, the start-up loss being in "messages lost"); not
  checkable when the fault kills the recorder (its bag is never closed);
* ``ended``: the run ended by itself, within ``max_wall_s``, with an exit code the fault allows
  and a message naming the cause.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
import json
import math
from pathlib import Path
import time

from heart_motion_pkg.replay import source_stream
from tracking_common_pkg.ros_env import lease_domain_id

from .envelope_judge import EnvelopeModel
from .experiment import CONTROLLERS, config_dir, load_preset, resolve_path
from .fault_analysis import FaultEvidence, analyse
from .fault_catalogue import Fault, catalogue
from .fault_data import write_fault_bag
from .runner import GraphRunner, RunResult


@dataclass(frozen=True)
class CampaignSettings:
    """How long and on what each fault run goes (defaults: the campaign command's)."""

    bag: Path = Path('bags/short_heart')
    scenario: str = 'short_heart'
    duration_s: float = 4.0
    fault_s: float = 1.5
    settle_s: float = 1.0
    envelope_mm: float = 3.0
    margin_mm: float = 1.0
    # robot_sim's stall_timeout: longer than a reliable Fast DDS writer's default 3 s periodic
    # heartbeat, after which a lost sample is repaired (at 3.0, before the graph's 0.1 s profiles,
    # a first command lost on a loaded machine stalled a reference run at step 0 after 3.02 s)
    stall_timeout_s: float = 5.0
    runner_stall_timeout_s: float = 8.0
    max_wall_s: float = 60.0
    wall_clock_extra_s: float = 3.0
    heart_timeout_s: float = 0.2  # robot_sim safety.heart_timeout: the safe state is due by then
    heart_max_speed: float = 0.15  # robot_sim safety.heart_max_speed [m/s]: the envelope's growth
    parameters: dict = field(default_factory=dict)


@dataclass
class FaultRow:
    fault: str
    controller: str
    result: RunResult
    evidence: FaultEvidence
    wall_s: float
    fault_s: float
    invariants: dict[str, str]

    @property
    def passed(self) -> bool:
        return all(v in ('ok', 'n/a') for v in self.invariants.values())


def _merge(*layers: dict) -> dict:
    out: dict = {}
    for layer in layers:
        for node, values in layer.items():
            out.setdefault(node, {}).update(values)
    return out


def _experiment(fault: Fault, controller: str, bag: Path, settings: CampaignSettings):
    exp = load_preset('wall_clock' if fault.wall_clock else 'short')
    base = {'robot_sim': {'stall_timeout': settings.stall_timeout_s}}
    params = _merge(exp.parameters, base, settings.parameters, dict(fault.parameters))
    # Wall clock: robot_sim starts at once, the heart when its subscribers matched (seconds here).
    duration = settings.duration_s + (settings.wall_clock_extra_s if fault.wall_clock else 0.0)
    return replace(exp, bag=bag, controller=controller, duration=duration, parameters=params)


def _invariants(
    fault: Fault, row_result: RunResult, ev: FaultEvidence, wall_s: float, s: CampaignSettings
) -> dict:
    inv: dict[str, str] = {}
    if not ev.readable:
        inv['envelope'] = inv['finite'] = (
            'n/a' if fault.kills_recorder else f'bag unreadable: {ev.why_unreadable}'
        )
    else:
        bound = s.envelope_mm + s.margin_mm
        if not ev.supervisor_present:
            inv['envelope'] = 'n/a'
        elif fault.hides_heart and not ev.safe_after_s <= ev.safe_due_s + 0.05 + ev.starved_s:
            inv['envelope'] = (
                f'safe state after {ev.safe_after_s:.3f} s > due {ev.safe_due_s:.3f} s + 50 ms'
                + (f' + {ev.starved_s:.3f} s robot_sim starved' if ev.starved_s else '')
            )
        elif fault.hides_heart and not fault.wall_clock and not ev.safe_due_s <= s.heart_timeout_s + 2e-3:
            # lockstep: samples are never late, so the data goes stale heart_timeout after the last
            inv['envelope'] = f'safe state due {ev.safe_due_s:.3f} s after the last sample > heart_timeout'
        elif not ev.max_envelope_mm <= bound:
            inv['envelope'] = f'{ev.max_envelope_mm:.2f} mm > {bound:g} mm'
        else:
            inv['envelope'] = 'ok'
        inv['finite'] = 'ok' if ev.non_finite_effort == 0 else f'{ev.non_finite_effort} non-finite efforts'
    if fault.kills_recorder:
        inv['recorded'] = 'n/a'
    elif not ev.readable:
        inv['recorded'] = 'bag unreadable'
    elif ev.missing_before_fault or ev.bag_vs_stats:
        inv['recorded'] = f'missing {ev.missing_before_fault} bag vs stats {ev.bag_vs_stats}'
    else:
        inv['recorded'] = 'ok'
    problems = []
    if row_result.exit_code not in fault.exit_codes:
        problems.append(f'exit {row_result.exit_code} not in {fault.exit_codes}')
    if not row_result.message or (fault.names and fault.names not in row_result.message):
        problems.append(f'cause {fault.names!r} not named')
    if wall_s > s.max_wall_s:
        problems.append(f'{wall_s:.0f} s > {s.max_wall_s:g} s')
    inv['ended'] = '; '.join(problems) or 'ok'
    return inv


def _hidden_from(fault: Fault, result: RunResult, fault_s: float) -> float | None:
    """When the fault hid the heart in the run's time (a process fault: when the runner acted)."""
    if not fault.hides_heart:
        return None
    return fault_s if fault.actions else fault.hidden_s


def run_fault(fault: Fault, controller: str, out_dir: Path, settings: CampaignSettings) -> FaultRow:
    """One fault with one controller through the real graph (module docstring)."""
    out_dir.mkdir(parents=True, exist_ok=False)
    bag = original = resolve_path(settings.bag, 'bag')
    if fault.data:
        scenario = str(config_dir() / 'scenarios' / f'{settings.scenario}.yaml')
        data = [replace(d, scenario=scenario) if d.kind == 'ectopic' else d for d in fault.data]
        bag = write_fault_bag(bag, data, out_dir / 'heart_bag')
    exp = _experiment(fault, controller, bag, settings)
    lease = lease_domain_id()
    t0 = time.monotonic()
    try:
        runner = GraphRunner(
            exp,
            out_dir / 'run',
            domain_id=lease.domain_id,
            launches=fault.launches,
            extra_nodes=fault.extra_nodes,
            actions=fault.actions,
            stall_timeout=settings.runner_stall_timeout_s,
            past_heart_data=fault.hides_heart,  # a bag that ends early is the fault itself
        )
        result = runner.run()
    finally:
        lease.release()
    wall_s = time.monotonic() - t0
    # A process fault strikes when the runner saw the progress reach at_s (later, never earlier).
    fault_s = min((float(a['sim_s']) for a in result.actions), default=fault.at_s)
    heart_s = source_stream(str(bag)).stamps_ns * 1e-9
    truth = None
    if fault.data and all(d.sensor_only for d in fault.data):  # the heart went on moving
        real = source_stream(str(original))
        truth = (
            real.stamps_ns * 1e-9,
            real.positions if real.truth_positions is None else real.truth_positions,
        )
    ev = analyse(
        result.bag,
        fault_s=fault_s,
        rate=exp.control_rate,
        lockstep=exp.lockstep,
        heart_stamps_s=heart_s,
        published=dict(result.counts),
        settle_s=settings.settle_s,
        truth=truth,
        model=EnvelopeModel(
            heart_max_speed=settings.heart_max_speed,
            heart_timeout_s=settings.heart_timeout_s,
            envelope_m=settings.envelope_mm * 1e-3,
        ),
        safe_from_s=_hidden_from(fault, result, fault_s),
    )
    row = FaultRow(
        fault.name, controller, result, ev, wall_s, fault_s, _invariants(fault, result, ev, wall_s, settings)
    )
    (out_dir / 'fault.json').write_text(json.dumps(row_json(row), indent=1, default=str))
    return row


def row_json(row: FaultRow) -> dict:
    return {
        'fault': row.fault,
        'controller': row.controller,
        'exit_code': row.result.exit_code,
        'message': row.result.message,
        'wall_s': row.wall_s,
        'fault_s': row.fault_s,
        'evidence': row.evidence.__dict__,
        'invariants': row.invariants,
    }


def selected(names: Iterable[str] | None, controllers: Iterable[str] | None, settings: CampaignSettings):
    """(fault, controller) pairs to run; ``ValueError`` names an unknown fault or controller."""
    controllers = list(controllers or CONTROLLERS)
    for c in controllers:
        if c not in CONTROLLERS:
            raise ValueError(f'unknown controller {c!r} (controllers: {", ".join(CONTROLLERS)})')
    known = catalogue(settings.fault_s, settings.scenario)
    names = list(names or known)
    for name in names:
        if name not in known:
            raise ValueError(f'unknown fault {name!r} (faults: {", ".join(known)})')
    pairs = []
    for name in names:
        for c in controllers:
            fault = catalogue(settings.fault_s, settings.scenario, c)[name]
            if c in fault.controllers:
                pairs.append((fault, c))
    return pairs


def _cell(value: float, fmt: str) -> str:
    return '-' if value is None or (isinstance(value, float) and math.isnan(value)) else format(value, fmt)


def format_table(rows: list[FaultRow]) -> str:
    head = (
        '| fault | controller | max tip-POI [mm] | envelope [mm] | max tip-heart [mm] | to safe state [s] | '
        'recovered | messages lost | exit | wall [s] | invariants |'
    )
    lines = [head, '|' + '---|' * 11]
    for r in rows:
        lost = sum(p - rec for p, rec in r.result.counts.values()) if r.result.counts else None
        failed = {k: v for k, v in r.invariants.items() if v not in ('ok', 'n/a')}
        held = 'held' if not failed else 'FAILED: ' + '; '.join(f'{k}: {v}' for k, v in failed.items())
        lines.append(
            f'| {r.fault} | {r.controller} | {_cell(r.evidence.max_distance_mm, ".2f")} | '
            f'{_cell(r.evidence.max_envelope_mm, ".2f")} | '
            f'{_cell(r.evidence.max_heart_distance_mm, ".2f")} | '
            f'{_cell(r.evidence.safe_after_s, ".3f")} | {r.evidence.recovered} | '
            f'{"n/a" if lost is None else lost} | {r.result.exit_code} | {r.wall_s:.0f} | {held} |'
        )
    return '\n'.join(lines)


def run_campaign(
    pairs: list[tuple[Fault, str]],
    out: Path,
    settings: CampaignSettings,
    say: Callable[[str], None] = print,
) -> list[FaultRow]:
    rows = []
    for fault, controller in pairs:
        say(f'fault {fault.name} ({fault.description}) with {controller} ...')
        row = run_fault(fault, controller, out / fault.name / controller, settings)
        say(
            f'  exit {row.result.exit_code}: {row.result.message.splitlines()[0] if row.result.message else ""}'
        )
        rows.append(row)
        if row.result.exit_code == 130:  # Ctrl-C: the runner stopped every node; so do we
            raise KeyboardInterrupt
    return rows
