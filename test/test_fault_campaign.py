"""The fault campaign's invariants over DDS: each fault kind through the real graph, short runs.

Every case is one ``fault_campaign.run_fault`` (the runner, five or more node processes, a
leased domain) on 2.5 s of bags/short_heart, faults striking at 1.0 s; several faults of one kind
share a run (``fault_catalogue.combine``). For each run the test reads the evidence itself:

* the run ended by itself within the wall bound, with an exit code the fault allows and a
  message naming the cause (the killed node, the stall, or heart_data_stopped); a fault that
  hides the heart exits 6 only, and the bag shows the safe state entered;
* no non-finite torque reached the plant: every /joint_states effort in the bag is finite;
* the recorder lost nothing published before the fault: every lockstep step (t_k = k / rate) and
  every heart sample of the replayed bag stamped before the fault is in the bag, and when every
  publisher shut down by itself the bag's per-topic counts equal the publishers' stats;
* a wall-clock case that fails an invariant is run once more, and the second run must hold them
  all (wall clock is not deterministic; lockstep cases run once);
* the tip stayed within the envelope + margin (``CampaignSettings``) of the latest valid measured
  POI, the envelope grown by the heart's largest speed times that sample's age, once the safety
  supervisor publishes /diagnostics (``envelope_judge.envelope_distances_mm``), for every fault.
"""

import math
from pathlib import Path
import signal

import pytest

from heart_tracking_bringup.fault_campaign import CampaignSettings, format_table, run_fault
from heart_tracking_bringup.fault_catalogue import catalogue, combine
from heart_tracking_bringup.run_bag import read_run_bag

pytestmark = pytest.mark.ros

WORKSPACE = Path(__file__).resolve().parents[1]
SETTINGS = CampaignSettings(
    bag=WORKSPACE / 'bags' / 'short_heart', duration_s=2.5, fault_s=1.0, max_wall_s=45.0
)
#: Largest tip-to-POI distance of a fault-free regulator run after 1 s (measured 0.75 mm; to the
#: heart that really moved, 0.62 mm).
REFERENCE_MM = 0.75
REFERENCE_HEART_MM = 0.62


def _fault(case: str, controller: str):
    c = catalogue(SETTINGS.fault_s, SETTINGS.scenario, controller)
    grouped = {
        'heart_data': ('dropout', 'outlier', 'nan_burst'),
        'heart_rhythm': ('ectopic', 'rate_step', 'initial_x2'),
        'heart_sensor': ('sensor_25hz', 'ends_early'),
        'wall_clock_timing': ('command_delay', 'clock_jump'),
    }
    if case in grouped:
        return combine(case, [c[name] for name in grouped[case]])
    return c[case]


#: One run per fault kind (heart data, heart rhythm, sensor, estimator, processes, wall-clock
#: timing), grouped so the README's test command stays lean; `cardiac faults` runs every fault.
CASES = [
    ('heart_data', 'output_regulator'),
    ('heart_rhythm', 'output_regulator'),
    ('heart_sensor', 'mpc_controller'),
    ('negative_estimates', 'output_regulator'),
    ('kill_controller', 'computed_torque_pd'),
    ('kill_recorder', 'mpc_controller'),  # its bag is never closed: the run must still end, exit 3
    ('hang_controller', 'output_regulator'),
    ('wall_clock_timing', 'output_regulator'),
]


@pytest.mark.parametrize(('case', 'controller'), CASES, ids=[f'{c}-{k}' for c, k in CASES])
def test_fault_invariants(case, controller, tmp_path):
    fault = _fault(case, controller)
    row = run_fault(fault, controller, tmp_path / case, SETTINGS)
    print(format_table([row]))
    if fault.wall_clock and any(v != 'ok' for v in row.invariants.values()):
        # Wall clock is not deterministic: on this shared 2-core machine robot_sim's process can
        # starve while its supervisor must act (measured: 1 run in 7 at a contended host, the safe
        # state 0.05 s past its allowance). As the README's campaign does, such a row is run once
        # more; the second run must hold every invariant (two failures in a row fail the test).
        print('wall clock: invariants failed, run once more')
        row = run_fault(fault, controller, tmp_path / f'{case}-again', SETTINGS)
        print(format_table([row]))
    result, ev = row.result, row.evidence
    # ended by itself, in bounded time, with the cause named
    assert result.exit_code in fault.exit_codes, result.message
    assert row.wall_s <= SETTINGS.max_wall_s
    assert result.message and fault.names in result.message, result.message
    for action in fault.actions:  # the runner really acted, on the node it started
        assert [a['node'] for a in result.actions] == [action.node]
        assert result.actions[0]['signal'] == signal.Signals(action.signal).name
        assert result.actions[0]['sim_s'] >= action.at_s
    if fault.kills_recorder:  # its bag is never closed: nothing to read back, by design
        assert not ev.readable
        return
    # the evidence, read from the bag here, not from a counter
    record = read_run_bag(result.bag)
    assert record.effort.shape[0] > 0.9 * row.fault_s * 1000.0
    assert record.effort.shape[0] == record.joint_t.shape[0]
    assert ev.non_finite_effort == 0 and (record.effort == record.effort).all()
    assert ev.missing_before_fault == {}, ev.missing_before_fault
    assert ev.bag_vs_stats == {}, ev.bag_vs_stats
    if result.exit_code == 0 and not fault.wall_clock:  # wall clock: start-up loss reported
        assert result.counts and all(p == r for p, r in result.counts.values()), result.counts
    assert row.invariants['ended'] == 'ok' and row.invariants['recorded'] == 'ok'
    assert ev.supervisor_present and row.invariants['envelope'] == 'ok', row.invariants
    if fault.hides_heart:  # exit 6 (fault.exit_codes) and the bag agree: the safe state was entered
        assert result.exit_code == 6 and math.isfinite(ev.safe_after_s), (result.message, ev.safe_after_s)
    assert ev.max_heart_distance_mm == ev.max_heart_distance_mm  # a distance was measured


def test_reference_run_is_clean_and_near_its_measured_distance(tmp_path):
    row = run_fault(
        catalogue(SETTINGS.fault_s, SETTINGS.scenario)['none'], 'output_regulator', tmp_path / 'ref', SETTINGS
    )
    assert row.result.exit_code == 0, row.result.message
    assert row.passed, row.invariants
    assert row.evidence.max_distance_mm <= 2.0 * REFERENCE_MM
    assert row.evidence.max_heart_distance_mm <= 2.0 * REFERENCE_HEART_MM
