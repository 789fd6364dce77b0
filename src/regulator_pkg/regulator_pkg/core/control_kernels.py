"""The regulator's control step, compiled (numba, no fast-math): eq. (42)'s torque, and the
engaged step from the observer's anchor state to that torque in one call.

``computed_torques`` is ``ControlLaw.torque_values`` after its soft start: gamma(z) of eq. (41)
(the inverse dynamics on the feedforward reference) plus K_1 (theta - R_1 z) + K_2 (dtheta -
R_2 z), the gain product summed in sequence.

``engaged_command`` is the whole control step of an engaged regulator whose reference is the
internal model's alone (no follower blend, no previous cycle, soft start over; the observer's
correction still held): ``HarmonicObserver.sums_at`` (eqs. 38-40's y_ref and its derivatives at
t_k + lead), ``kinematics.joint_motion``, ``control_law.shift_back`` to t_k and
``computed_torques``, with the POI estimate shifted back likewise. The same kernels inlined and
the same operations in the same order as the Python path through them: the same numbers
(test_control_kernels.py). In Python that path was a dozen calls and their tuples (~9 us of the
regulator's ~12 us per control step, issue 13); here one.

numba's on-disk cache follows only this file's changes, not those of the kernels it calls from
``robot_kernels`` and ``harmonic_kernels``: ``DEPENDENCY_DIGESTS`` holds their SHA-256, and
test_control_kernels.py fails when one of them changed without the digest here being updated
(which changes this file, so its cached kernels are compiled again).
"""

from __future__ import annotations

import functools
import math

from numba import njit
import numpy as np

from robot_sim_pkg.core.robot_kernels import joint_motion, torques_and_inertia

from .harmonic_kernels import harmonic_sums

#: SHA-256 of the files of the kernel modules this one calls into (module docstring).
DEPENDENCY_DIGESTS = {
    'robot_sim_pkg.core.robot_kernels': 'e3f97b3710444cd507f700517ad822eeaca6a0e73661e3f8f377cec7faba0734',
    'regulator_pkg.core.harmonic_kernels': '509efaa440a1cdf655878bcefe8cc88d0e31654d887abd9594fb755b6c9cb362',
}


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def computed_torques(
    constants, p1, p2, p3, v1, v2, v3, a1, a2, a3, q1, q2, q3, w1, w2, w3, r1, r2, r3, s1, s2, s3, gains
):
    """tau [N m] of eq. (42): gamma = M(p) a + C(p, v) v + N(p) (eq. 41 on the feedforward joint
    reference (p, v, a) [rad, rad/s, rad/s^2]) plus [K_1 K_2] ``gains`` (3, 6) times the error
    (q - r, w - s) of the joint state (q, w) from the reference (r, s) at t_k."""
    (ff1, ff2, ff3), _, _ = torques_and_inertia(constants, p2, p3, v1, v2, v3, a1, a2, a3)
    error = (q1 - r1, q2 - r2, q3 - r3, w1 - s1, w2 - s2, w3 - s3)
    fb = np.zeros(3)
    for i in range(3):
        total = gains[i, 0] * error[0]
        for j in range(1, 6):
            total += gains[i, j] * error[j]
        fb[i] = total
    return ff1 + fb[0], ff2 + fb[1], ff3 + fb[2]


@njit(cache=True)  # compiled on first use, cached beside this file; no fastmath
def engaged_command(
    omegas, stacked, pos, corr_pos, dt, lead, q1, q2, q3, w1, w2, w3, constants, gains, l1, l2, margin
):
    """(tau (3 floats, before clipping) [N m], the POI estimate at t_k (3 floats) [m], ok) of the
    engaged step: the internal model's output at ``dt`` [s] after the observer's anchor (t_k +
    ``lead``; ``harmonic_sums``' arguments), its joint motion (eqs. 38-40), the joint reference at
    t_k by second-order Taylor over ``lead`` [s] and eq. (42) (``computed_torques``) at the joint
    state (q, w). ok False (NaN) where the output has no inverse kinematics (``margin``)."""
    sums = harmonic_sums(omegas, stacked, pos, corr_pos, dt)
    (t1, t2, t3), (d1, d2, d3), (j1, j2, j3), ok = joint_motion(
        sums[0, 0], sums[0, 1], sums[0, 2], sums[1, 0], sums[1, 1], sums[1, 2],
        sums[2, 0], sums[2, 1], sums[2, 2], l1, l2, margin,
    )  # fmt: skip
    if not ok:
        nan3 = (math.nan, math.nan, math.nan)
        return nan3, nan3, False
    h = lead
    half_h2 = 0.5 * h * h  # shift_back's x - h dx + 0.5 h^2 ddx, dx - h ddx, in its order
    tau = computed_torques(
        constants, t1, t2, t3, d1, d2, d3, j1, j2, j3, q1, q2, q3, w1, w2, w3,
        t1 - h * d1 + half_h2 * j1, t2 - h * d2 + half_h2 * j2, t3 - h * d3 + half_h2 * j3,
        d1 - h * j1, d2 - h * j2, d3 - h * j3, gains,
    )  # fmt: skip
    reference = (
        sums[0, 0] - h * sums[1, 0] + half_h2 * sums[2, 0],
        sums[0, 1] - h * sums[1, 1] + half_h2 * sums[2, 1],
        sums[0, 2] - h * sums[1, 2] + half_h2 * sums[2, 2],
    )
    return tau, reference, True


@functools.cache
def warm_up() -> None:
    """Compile the kernels (or load them from numba's cache) for the regulator's argument types,
    once per process (``ControlLaw`` calls it when built: no control step pays for it)."""
    constants = np.ones(14)  # kernel_constants' type: a read-only float64 array
    constants.setflags(write=False)
    gains = np.zeros((3, 6))
    computed_torques(constants, *(0.0,) * 21, gains)
    rows = np.zeros((3, 3))
    engaged_command(
        np.ones(1), rows, rows[:2], rows[:2], 0.0, 5e-4, *(0.0,) * 6, constants, gains, 0.215, 0.17, 1e-3
    )


__all__ = ['DEPENDENCY_DIGESTS', 'computed_torques', 'engaged_command', 'warm_up']
