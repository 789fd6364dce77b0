"""The regulator's compiled control step (control_kernels) against the Python path it replaces.

* ``computed_torques`` (eq. 42 after the soft start) against ``joint_torques`` plus [K_1 K_2]
  times the error with numpy's product: to 1e-15 of the torque's size (the product's sum order is
  BLAS's; bit for bit on this machine, measured 2026-12-25).
* ``engaged_command`` against the Python composition of the kernels it inlines (the observer's
  closed-form output, ``kinematics.joint_motion``, ``shift_back``, ``ControlLaw.torque_values``):
  bit for bit, on random observer states.
* In closed loop on a recorded heart, the regulator with the compiled engaged step equals the one
  whose every step takes the general path, bit for bit, and the compiled step answers most steps.
* numba's cache does not follow the kernels control_kernels inlines: ``DEPENDENCY_DIGESTS`` must
  name their files' current SHA-256 (the guard that recompiles it when they change).
"""

import hashlib
import importlib
from pathlib import Path

import numpy as np
import pytest

from heart_motion_pkg.heart_bag import read_heart_bag
from regulator_pkg.core import output_regulator
from regulator_pkg.core.control_kernels import DEPENDENCY_DIGESTS, computed_torques, engaged_command
from regulator_pkg.core.control_law import ControlLaw, shift_back
from regulator_pkg.core.harmonic_kernels import harmonic_sums
from regulator_pkg.core.output_regulator import OutputRegulator
from regulator_pkg.core.regulator_modes import preset_params
from robot_sim_pkg.core.kinematics import MOTION_MARGIN, forward_kinematics, joint_motion
from robot_sim_pkg.core.phantom_model import PhantomParams, joint_torques
from robot_sim_pkg.core.phantom_params import kernel_constants
from robot_sim_pkg.core.phantom_plant import PhantomPlant, PlantParams
from tracking_controller_pkg.core.lockstep_loop import ConstantFrequencies, LoopConfig, run_lockstep

ROBOT = PhantomParams()
BAGS = Path(__file__).resolve().parents[3] / 'bags'


def test_dependency_digests_name_the_inlined_kernel_files_as_they_are():
    for module_name, digest in DEPENDENCY_DIGESTS.items():
        source = Path(importlib.import_module(module_name).__file__).read_bytes()
        current = hashlib.sha256(source).hexdigest()
        assert digest == current, (
            f'{module_name} changed: numba would keep serving control_kernels compiled against the old '
            f"one; set DEPENDENCY_DIGESTS['{module_name}'] = '{current}' in control_kernels.py"
        )


def _law(soft_start=0.0):
    law = ControlLaw(preset_params('default', soft_start_duration=soft_start), ROBOT, lambda *a: None)
    law.start(0, (0.0, 0.0, 0.0))
    return law


def test_computed_torques_are_gamma_plus_the_feedback_of_eq_42():
    rng = np.random.default_rng(71)
    law = _law()
    for _ in range(200):
        p, v, a, q, w, r, s = (rng.normal(scale=0.3, size=3) for _ in range(7))
        got = np.array(computed_torques(kernel_constants(ROBOT), *p, *v, *a, *q, *w, *r, *s, law.gains))
        want = np.array(joint_torques(p, v, a, ROBOT)) + law.gains @ np.concatenate((q - r, w - s))
        np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-15 * np.abs(want).max())


def test_engaged_command_is_the_python_path_through_the_same_kernels_bit_for_bit():
    """Random observer states (17 oscillators, the output near the robot's rest position)."""
    rng = np.random.default_rng(72)
    law = _law()
    rest = forward_kinematics(np.zeros(3), ROBOT)
    n = 17
    for _ in range(50):
        omegas = 2.0 * np.pi * np.sort(rng.uniform(0.2, 20.0, n))
        pos = rng.normal(scale=1e-3, size=(n + 1, 3))
        pos[0] += rest
        vel, corr_pos, corr_vel = (
            rng.normal(scale=s, size=z) for s, z in ((1e-2, (n, 3)), (1e-3, (n + 1, 3)), (1e-2, (n, 3)))
        )
        stacked = np.vstack((pos[1:], vel + corr_pos[1:], corr_vel))
        dt, q, dq = (
            float(rng.uniform(0.0, 0.02)),
            rng.normal(scale=0.05, size=3),
            rng.normal(scale=0.1, size=3),
        )
        tau, reference, ok = engaged_command(
            omegas, stacked, pos, corr_pos, dt, law.lead_s, *q, *dq, kernel_constants(ROBOT), law.gains,
            ROBOT.l1, ROBOT.l2, MOTION_MARGIN,
        )  # fmt: skip
        sums = harmonic_sums(omegas, stacked, pos, corr_pos, dt)
        cartesian = tuple(tuple(row) for row in sums.tolist())
        joint = joint_motion(*cartesian, ROBOT)
        assert ok
        assert reference == shift_back(*cartesian, law.lead_s)[0]
        assert list(tau) == law.torque_values(1, q, dq, shift_back(*joint, law.lead_s), joint)


def test_engaged_command_without_inverse_kinematics_is_not_ok():
    law = _law()
    pos = np.zeros((2, 3))
    pos[0] = (10.0, 0.0, 0.0)  # 10 m away: outside the workspace
    *_, ok = engaged_command(
        np.ones(1), np.zeros((3, 3)), pos, np.zeros((2, 3)), 0.0, law.lead_s, *(0.0,) * 6,
        kernel_constants(ROBOT), law.gains, ROBOT.l1, ROBOT.l2, MOTION_MARGIN,
    )  # fmt: skip
    assert not ok


def _closed_loop(overrides, gap=False, duration_s=4.0):
    rec = read_heart_bag(BAGS / 'human_rest')
    w_r, w_c = np.median(rec.truth_frequencies, axis=0).tolist()  # the recording's own rates
    keep = np.ones(rec.stamps_ns.size, dtype=bool)
    if gap:  # a 150 ms dropout: the held correction ends, the output flows freely
        keep = (rec.stamps_ns < 2_500_000_000) | (rec.stamps_ns >= 2_650_000_000)
    controller = OutputRegulator(preset_params('default', **overrides), ROBOT)
    plant = PhantomPlant(ROBOT, PlantParams(control_rate=1000.0, substeps=2))
    return run_lockstep(
        rec.stamps_ns[keep],
        rec.positions[keep],
        controller,
        plant,
        ConstantFrequencies(w_r, w_c),
        LoopConfig(1000.0, duration_s),
        ROBOT,
    )


@pytest.mark.parametrize(
    ('overrides', 'gap', 'least', 'most'),
    [
        ({}, False, 2800, 4000),
        ({'engagement': 'initial', 'soft_start_duration': 1.0}, False, 2900, 3000),
        ({}, True, 2750, 2800),
    ],
    ids=['default', 'initial-soft-start', 'dropout'],
)
def test_the_compiled_engaged_step_equals_the_general_path_in_closed_loop(
    monkeypatch, overrides, gap, least, most
):
    """human_rest (recorded, 100 Hz), 4 s: the default mode; engaged from the first sample with a
    1 s soft start (the compiled step waits for its end); the default with a 150 ms dropout at
    2.5 s (past the held correction the output is the free flow: the general path). theta, tau and
    the POI estimate of each run equal those of a run whose every step takes the general path (the
    compiled call refused), bit for bit; the compiled call answered most steps, not those it must
    not (measured 2923, 3000 and 2783 of 4000)."""
    answered = []

    def counted(*args):
        out = engaged_command(*args)
        answered.append(out[2])
        return out

    monkeypatch.setattr(output_regulator, 'engaged_command', counted)
    fast = _closed_loop(overrides, gap)
    monkeypatch.setattr(output_regulator, 'engaged_command', lambda *args: ((0.0,) * 3, (0.0,) * 3, False))
    general = _closed_loop(overrides, gap)
    assert least <= sum(answered) <= most, sum(answered)
    for field in ('theta', 'dtheta', 'tau', 'reference'):
        assert np.array_equal(getattr(fast, field), getattr(general, field), equal_nan=True), field


@pytest.mark.parametrize('soft_start', [0.0, 0.3])
def test_soft_start_over_says_when_the_reference_is_no_longer_blended(soft_start):
    law = ControlLaw(preset_params('default', soft_start_duration=soft_start), ROBOT, lambda *a: None)
    law.start(1_000_000_000, (0.0, 0.0, 0.0))
    assert law.soft_start_over(1_000_000_000) == (soft_start == 0.0)
    assert law.soft_start_over(1_300_000_000)
    # where it is over, the soft start passes the reference unchanged
    reference = ((0.1, 0.2, 0.3), (0.4, 0.5, 0.6), (0.7, 0.8, 0.9))
    assert law._soft_start(1_300_000_000, *reference) == reference
