"""The safety supervisor over DDS: a controller that leaves the heart is caught in robot_sim's command path.

Since issue 9 the default output regulator holds on a heart sampled at 25 Hz (bags/video_rate_25hz:
checked discrete Kalman design, engagement on data-supported frequencies). The controller that
fails here is the regulator configured as the paper designs it (``MISBEHAVING``: modal pole
placement, engaged from the first sample on the configured 2.146 / 12.591 rad/s, while this heart
beats near 1.0 / 5.2 rad/s, observer decay 2 1/s): unsupervised its tip leaves the heart by 7.4 mm
at 0.46 s (the default Kalman design with the same wrong hint stays within the envelope). One 1.5 s
lockstep run of the real graph through ``cardiac compare``'s code (``run_compare``, report
included), and from its bag and exit codes, read here:

* the run exits 6 (``EXIT_SAFETY``) and so does compare; one event, cause ``envelope``;
* /diagnostics is recorded (every message robot_sim published), ``tracking`` at t = 0, then
  ``safe_state`` and ``latched`` for the rest of the run (its commands keep failing the checks);
* the tip never left the envelope in force (acquisition: 6 mm, or the start distance + 1 mm, grown
  by heart_max_speed x the latest sample's age: ``safety_envelope``) by more than 1.5 mm (measured
  1.31 mm: the tip drifted 7.2 mm from the 0.44 s sample inside the envelope grown to 11.5 mm and
  is caught at the next 25 Hz sample, 7.38 mm from it, at once; the grown envelope admits up to
  heart_max_speed x the sample interval (6 mm at 25 Hz) by construction; the old diverging
  regulator measured 0.87 mm; with the envelope around the sample as it was, 6.07 mm held to 0.1
  mm but every controller tripped on 25 Hz data; the envelope's floor when a 25 Hz sample arrives,
  heart_max_speed x 40 ms = 6 mm, is below this acquisition's 6.07 mm and changes nothing here),
  recomputed from /robot/tip and /heart/poi; after the event
  it comes back to the heart (last 0.5 s within the 3 mm envelope);
* no non-finite torque reached the plant and, from the event on, no applied-torque step exceeded
  max_torque_rate * dt (0.5 N m);
* the graph equals the offline loop with the same supervisor to 1e-9 m (robot_sim waited for the
  heart samples <= t_k at every step, as the controller does).

And the same regulator with the supervisor disabled (``robot_sim.safety.enabled: false``, 1.5 s):
nothing stops it, yet the run is not green: the runner judges the bag's tip against the envelope
(``safety_outcome.divergence``), and the run and compare exit 6 saying how far past the envelope the
tip went, when, and that the supervisor was disabled.
"""

from dataclasses import replace
import json
import math
from pathlib import Path

import numpy as np
import pytest

from heart_tracking_bringup.compare import run_compare
from heart_tracking_bringup.experiment import load_preset
from heart_tracking_bringup.run_bag import read_run_bag
from heart_tracking_bringup.runner import EXIT_SAFETY
from heart_tracking_bringup.safety_outcome import tip_poi_distance
from tracking_common_pkg.stats import read_stats

pytestmark = pytest.mark.ros

WORKSPACE = Path(__file__).resolve().parents[1]
BAG_25HZ = WORKSPACE / 'bags' / 'video_rate_25hz'
DURATION_S = 1.5
#: The regulator as the paper designs it, trusting a wrong frequency hint (see the module docstring).
MISBEHAVING = {'observer_design': 'modal', 'engagement': 'initial', 'observer_decay_rate': 2.0}


def _misbehaving_compare(out, extra=(), report=True):
    """``run_compare`` of the MISBEHAVING regulator on the 25 Hz bag for DURATION_S (``extra``
    overrides too): (exit code, its run.json result, its run directory, its bag's record)."""
    exp = replace(
        load_preset('benchmark'),
        bag=BAG_25HZ,
        controllers=('output_regulator',),
        controller='output_regulator',
        duration=DURATION_S,
    ).with_overrides([f'output_regulator.default.{k}={v}' for k, v in MISBEHAVING.items()] + list(extra))
    code = run_compare(exp, out, report=report)
    run = json.loads((out / 'output_regulator' / 'run.json').read_text())['result']
    return code, run, out / 'output_regulator', read_run_bag(out / 'output_regulator' / 'bag')


@pytest.fixture(scope='module')
def diverging(tmp_path_factory):
    return _misbehaving_compare(tmp_path_factory.mktemp('safety'))


def test_the_run_and_compare_exit_6_naming_the_cause(diverging):
    code, run, run_dir, _ = diverging
    assert code == EXIT_SAFETY == 6
    assert run['exit_code'] == EXIT_SAFETY, run['message']
    assert run['safety_events'] == 1 and run['safety_causes'] == {'envelope': 1}
    assert 'safety supervisor acted: 1 event(s) (envelope at 0.4' in run['message']
    stats = read_stats(run_dir / 'stats' / 'robot_sim.json')
    assert stats['counters']['safety_events'] == 1 and stats['counters']['safety_cause_envelope'] == 1
    report = (run_dir.parent / 'report.md').read_text()
    assert '| safety events | max tip-POI [mm] |' in report


def test_diagnostics_are_recorded_with_every_state_change(diverging):
    _, run, run_dir, record = diverging
    published = read_stats(run_dir / 'stats' / 'robot_sim.json')['published']['/diagnostics']
    assert record.counts['/diagnostics'] == published == run['counts']['/diagnostics'][1]
    assert published >= DURATION_S / 0.1  # at least one per 0.1 s of step time
    assert record.safety_state[0] == 'tracking'
    changes = [
        (t, s, c)
        for t, s, c, prev in zip(
            record.safety_t, record.safety_state, record.safety_cause, ['', *record.safety_state]
        )
        if s != prev
    ]
    # the regulator's commands keep failing the checks: the safe state holds (never tracking again)
    assert [s for _, s, _ in changes][:2] == ['tracking', 'safe_state']
    assert 'tracking' not in [s for _, s, _ in changes[1:]]
    t_event = changes[1][0]
    assert changes[1][2] == 'envelope' and 0.1 < t_event < 0.5
    assert record.safety_events[-1] == 1


def test_the_tip_stays_within_the_envelope_and_comes_back(diverging):
    _, run, _, record = diverging
    d = tip_poi_distance(record.tip_t, record.tip, record.heart_t, record.heart_p)
    assert np.all(np.isfinite(d))
    base = max(0.006, d[0] + 0.001)  # acquisition (first 1 s, the whole event): 6.07 mm here
    latest = record.heart_t[np.searchsorted(record.heart_t, record.tip_t, side='right') - 1]
    allowed = base + 0.15 * np.minimum(record.tip_t - latest, 0.2)  # + heart_max_speed x age
    excess = d - allowed
    assert excess.max() <= 1.5e-3, f'{excess.max() * 1e3:.3f} mm beyond the envelope in force'
    assert d.max() > base  # the 25 Hz samples' age is used (measured 7.38 mm from a sample)
    assert d[record.tip_t >= DURATION_S - 0.5].max() <= 0.003
    assert math.isclose(run['max_tip_poi_distance_mm'], d.max() * 1e3, rel_tol=1e-12)


def test_no_torque_step_and_nothing_non_finite_reaches_the_plant(diverging):
    _, _, _, record = diverging
    applied = record.effort[1:]  # effort at t_k+1 = the torque applied over [t_k, t_k+1]
    assert np.all(np.isfinite(applied))
    t_event = record.safety_t[record.safety_state.index('safe_state')]
    k = int(round(t_event * 1000.0))
    steps = np.abs(np.diff(applied[k - 1 :], axis=0))
    assert steps.max() <= 0.5 + 1e-9, steps.max()


def test_graph_equals_the_offline_loop_with_the_supervisor(diverging):
    from heart_motion_pkg.core.frequency_estimator import FrequencyEstimator
    from heart_motion_pkg.heart_bag import read_heart_bag
    from regulator_pkg.core.output_regulator import OutputRegulator
    from regulator_pkg.core.regulator_params import RegulatorParams
    from robot_sim_pkg.core.kinematics import forward_kinematics_rows
    from robot_sim_pkg.core.phantom_model import PhantomParams
    from robot_sim_pkg.core.phantom_plant import PhantomPlant, PlantParams
    from robot_sim_pkg.core.safety_supervisor import SafetySupervisor, SafetySupervisorParams
    from tracking_controller_pkg.core.lockstep_loop import LoopConfig, run_lockstep

    _, _, _, record = diverging
    heart = read_heart_bag(BAG_25HZ)
    phantom = PhantomParams()
    offline = run_lockstep(
        heart.stamps_ns - heart.stamps_ns[0],
        heart.positions,
        OutputRegulator(RegulatorParams(control_rate=1000.0, **MISBEHAVING), phantom),
        PhantomPlant(phantom, PlantParams(control_rate=1000.0, substeps=2)),
        FrequencyEstimator(),
        LoopConfig(control_rate=1000.0, duration_s=DURATION_S),
        phantom,
        supervisor=SafetySupervisor(SafetySupervisorParams(), phantom, 1000.0),
    )
    assert offline.counters['safety_events'] == 1 and offline.counters['safety_cause_envelope'] == 1
    assert record.joint_t.size == offline.stamps_ns.size == 1500
    tips = forward_kinematics_rows(record.theta) - forward_kinematics_rows(offline.theta)
    assert np.max(np.abs(tips)) <= 1e-9
    np.testing.assert_allclose(record.effort[1:], offline.applied[:-1], rtol=0, atol=1e-9)


@pytest.fixture(scope='module')
def unsupervised(tmp_path_factory):
    out = tmp_path_factory.mktemp('unsupervised')
    code, run, _, record = _misbehaving_compare(out, ['robot_sim.safety.enabled=false'], report=False)
    return code, run, record


def test_a_run_whose_tip_leaves_the_envelope_unsupervised_exits_6_saying_so(unsupervised):
    from heart_tracking_bringup.envelope_judge import envelope_terms

    code, run, record = unsupervised
    assert code == EXIT_SAFETY and run['exit_code'] == EXIT_SAFETY, run['message']
    assert run['safety_events'] == 0 and record.counts.get('/diagnostics', 0) == 0  # no supervisor
    # the evidence, from the bag: the tip 15.6 mm past the 3 mm envelope at 1.04 s (offline loop)
    t, _, beyond = envelope_terms(record, 0.0)
    excess_mm = (beyond.max() - 0.003) * 1e3
    assert excess_mm > 10.0, excess_mm
    assert run['divergence'].startswith(f'the tip went {excess_mm:.2f} mm past the safety envelope at ')
    assert f'at {t[np.argmax(beyond)] - record.tip_t[0]:.3f} s' in run['divergence']
    assert run['divergence'].endswith(
        'and the safety supervisor is disabled (robot_sim safety.enabled: false)'
    )
    assert f'DIVERGED: {run["divergence"]}' in run['message']
