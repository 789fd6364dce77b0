"""The compiled per-step kernels (step_kernels) give the bits of the Python formulas they replace.

References: the generic eq. (8) of ``phantom_model._dynamics_terms`` with the block solve of M
(the plant's and the supervisor's accelerations) and kinematics' ``*_terms`` formulas (eq. 9 and
its derivatives), evaluated in Python floats; equality is exact (``==`` on floats), on random
states of three robots (the default, Table 1's gravity form, other links and gravity).
"""

import numpy as np
import pytest

from robot_sim_pkg.core.kinematics import (
    arm_terms,
    hessian_product_terms,
    jacobian_product_terms,
    tip_position_terms,
)
from robot_sim_pkg.core.phantom_model import PhantomParams, _dynamics_terms
from robot_sim_pkg.core.phantom_params import kernel_constants
from robot_sim_pkg.core.step_kernels import accelerations, step_ahead

ROBOTS = [
    PhantomParams(),
    PhantomParams(gravity_form='paper_table'),
    PhantomParams().with_changes(l1=0.25, l2=0.14, gravity=(-0.02, -0.07)),
]


def _python_accelerations(t2, t3, w1, w2, w3, u1, u2, u3, params):
    m11, m23, _, _, _, h1, h2, h3, n2, n3 = _dynamics_terms(t2, t3, w1, w2, w3, params)
    _, _, _, _, i4, i5 = params.inertia
    r1, r2, r3 = u1 - h1, u2 - h2 - n2, u3 - h3 - n3
    det = i4 * i5 - m23 * m23
    return r1 / m11, (i5 * r2 - m23 * r3) / det, (i4 * r3 - m23 * r2) / det


def _python_step_ahead(q, w, u, dt, params):
    """The supervisor's look-ahead as it was written in Python (safety_supervisor before issue 13's
    kernels): Taylor step, then p, J w and J acc + H[w, w] from kinematics' terms."""
    acc = _python_accelerations(q[1], q[2], *w, *u, params)
    dt2 = 0.5 * dt * dt
    q1 = tuple(q[i] + dt * w[i] + dt2 * acc[i] for i in range(3))
    w1 = tuple(w[i] + dt * acc[i] for i in range(3))
    arm1, arm = arm_terms(q1, params), arm_terms(q, params)
    jacc, hess = jacobian_product_terms(arm, acc), hessian_product_terms(arm, w, w)
    a_tip = (jacc[0] + hess[0], jacc[1] + hess[1], jacc[2] + hess[2])
    return tip_position_terms(arm1, params), jacobian_product_terms(arm1, w1), a_tip, w1


@pytest.mark.parametrize('params', ROBOTS)
def test_compiled_accelerations_and_look_ahead_equal_the_python_formulas_bit_for_bit(params):
    rng = np.random.default_rng(31)
    constants = kernel_constants(params)
    for _ in range(300):
        q = tuple(rng.uniform(-1.5, 1.5, 3).tolist())
        w = tuple(rng.normal(scale=3.0, size=3).tolist())
        u = tuple(rng.uniform(-2.0, 2.0, 3).tolist())
        dt = float(rng.choice([1e-3, 1.0 / 257.0, 4e-2]))
        assert accelerations(constants, q[1], q[2], *w, *u) == _python_accelerations(
            q[1], q[2], *w, *u, params
        )
        compiled = step_ahead(*q, *w, *u, dt, 0.5 * dt * dt, constants, params.l1, params.l2)
        assert compiled == _python_step_ahead(q, w, u, dt, params)
