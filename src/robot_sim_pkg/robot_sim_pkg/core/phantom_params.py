"""The PHANToM 1.5 parameter set (``PhantomParams``): link lengths, Table 2's inertia and gravity
coefficients, the gravity form, torque and joint limits, validated once (an indefinite M(theta) is
rejected naming ``inertia``), plus the products of its fields that the scalar kernels of
``phantom_model`` use (computed once per parameter set).

Every field is a ROS parameter ``phantom.<field>`` (``robot_sim_pkg.phantom_parameters``); the
model's equations are in ``phantom_model``, which re-exports ``PhantomParams``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
import math
from typing import Any, NamedTuple

import numpy as np

from tracking_common_pkg.core.parameter_fields import parameter

GRAVITY_FORMS = ('kinematic', 'paper_table')


@dataclass(frozen=True)
class PhantomParams:
    """One validated PHANToM 1.5 parameter set (SI units); every field is a ROS parameter
    ``phantom.<field>`` (``phantom_parameters.declare_phantom_parameters``).

    Attributes:
        l1, l2: link lengths [m].
        inertia: (I0, I1, I2, I3, I4, I5) [kg m^2] of Table 2.
        gravity: (T0, T1) [N m] of Table 2.
        gravity_form: 'kinematic' or 'paper_table' (see module docstring).
        torque_continuous: continuous torque limit per joint [N m].
        torque_peak: peak torque limit per joint [N m]; the plant saturates here.
        joint_lower, joint_upper: joint range [rad].
    """

    l1: float = parameter(
        0.215, 'Link 1 length l1 [m] (kinematics eq. 9; PHANToM 1.5: 0.215).', units='m', low=1e-3, high=10.0
    )
    l2: float = parameter(0.170, 'Link 2 length l2 [m] (PHANToM 1.5: 0.170).', units='m', low=1e-3, high=10.0)
    inertia: tuple[float, float, float, float, float, float] = parameter(
        (28.328e-4, 11.319e-4, -3.9120e-4, 4.5615e-4, 24.264e-4, 9.3189e-4),
        'Inertia parameters (I0, I1, I2, I3, I4, I5) of Table 2 [kg m^2]; must keep M(theta) positive definite.',
        units='kg m^2',
    )
    gravity: tuple[float, float] = parameter(
        (162.30e-4, 734.47e-4), 'Gravity coefficients (T0, T1) of Table 2 [N m].', units='N m'
    )
    gravity_form: str = parameter(
        'kinematic',
        'Gravity vector form: kinematic N3 = T1 sin t3 (consistent with the y-up kinematics), '
        'paper_table N3 = T1 cos t3 (Table 1 as printed).',
        choices=GRAVITY_FORMS,
    )
    torque_continuous: tuple[float, float, float] = parameter(
        (0.38, 0.32, 0.32),
        'Continuous joint torque limits [N m] (Maxon RE25 through the capstans).',
        units='N m',
    )
    torque_peak: tuple[float, float, float] = parameter(
        (1.72, 1.44, 1.44), 'Peak joint torque limits [N m]; the plant saturates here.', units='N m'
    )
    joint_lower: tuple[float, float, float] = parameter(
        (-1.0, -0.6, -0.8), 'Lower joint limits [rad] (counted by the plant, not enforced).', units='rad'
    )
    joint_upper: tuple[float, float, float] = parameter(
        (1.0, 1.2, 1.2), 'Upper joint limits [rad] (counted by the plant, not enforced).', units='rad'
    )

    def __post_init__(self) -> None:
        def _tuple(name: str, n: int) -> None:
            value = tuple(float(v) for v in getattr(self, name))
            if len(value) != n:
                raise ValueError(f'PhantomParams.{name} must have {n} entries, got {len(value)}: {value}')
            if not all(math.isfinite(v) for v in value):
                raise ValueError(f'PhantomParams.{name} must be finite, got {value}')
            object.__setattr__(self, name, value)

        for name in ('l1', 'l2'):
            value = float(getattr(self, name))
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'PhantomParams.{name} must be a positive length in m, got {value!r}')
            object.__setattr__(self, name, value)
        _tuple('inertia', 6)
        _tuple('gravity', 2)
        _tuple('torque_continuous', 3)
        _tuple('torque_peak', 3)
        _tuple('joint_lower', 3)
        _tuple('joint_upper', 3)
        if self.gravity_form not in GRAVITY_FORMS:
            raise ValueError(
                f'PhantomParams.gravity_form must be one of {GRAVITY_FORMS}, got {self.gravity_form!r}'
            )
        for name in ('torque_continuous', 'torque_peak'):
            if any(v <= 0.0 for v in getattr(self, name)):
                raise ValueError(f'PhantomParams.{name} must be positive, got {getattr(self, name)}')
        if any(c > p for c, p in zip(self.torque_continuous, self.torque_peak)):
            raise ValueError(
                f'PhantomParams.torque_continuous {self.torque_continuous} exceeds torque_peak {self.torque_peak}'
            )
        if any(lo >= hi for lo, hi in zip(self.joint_lower, self.joint_upper)):
            raise ValueError(
                f'PhantomParams.joint_lower {self.joint_lower} must be below joint_upper {self.joint_upper}'
            )
        i0, i1, i2, i3, i4, i5 = self.inertia
        # M is positive definite for every theta iff its 2x2 (t2, t3) block and M11 are, for all
        # angles: M11 >= I0 - |I1| - |I2| - 2|I3| and det of the block >= I4 I5 - I3^2.
        m11_min = i0 - abs(i1) - abs(i2) - 2.0 * abs(i3)
        if i4 <= 0.0 or i5 <= 0.0 or i4 * i5 - i3 * i3 <= 0.0 or m11_min <= 0.0:
            raise ValueError(
                'PhantomParams.inertia makes M(theta) indefinite for some theta '
                f'(need I4, I5 > 0, I4*I5 > I3^2, I0 - |I1| - |I2| - 2|I3| > 0), got {self.inertia}'
            )
        self._set_constants()

    def _set_constants(self) -> None:
        """The scalar kernels' constants, computed once (not fields: not compared, hashed or
        declared; a replace() computes its own, an unpickled or copied one too: ``__setstate__``)."""
        constants = _model_constants(self)
        object.__setattr__(self, '_constants', constants)
        object.__setattr__(self, '_kernel_constants', _array_constants(constants))

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Unpickling and copy.deepcopy (a Dask worker's robot): the fields, and the constants
        derived again (numpy would hand back a writable copy of the read-only array, a second
        type for the compiled kernels, which are warmed up for the read-only one)."""
        for name, value in state.items():
            if not name.startswith('_'):
                object.__setattr__(self, name, value)
        self._set_constants()

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> PhantomParams:
        """Build from a mapping (e.g. a YAML section); unknown keys raise ``ValueError``."""
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(values) - known)
        if unknown:
            raise ValueError(f'PhantomParams: unknown parameter(s) {unknown}; known: {sorted(known)}')
        fields_values: dict[str, Any] = {
            k: (tuple(v) if isinstance(v, (list, tuple)) else v) for k, v in values.items()
        }
        return cls(**fields_values)

    def with_changes(self, **changes: Any) -> PhantomParams:
        """A validated copy with some fields replaced (e.g. for model-mismatch experiments)."""
        return replace(self, **changes)


class _Constants(NamedTuple):
    """The products of PhantomParams fields the scalar kernels use, each computed as the generic
    formulas of ``_dynamics_terms`` compute it (so the kernels give the same bits)."""

    i0: float
    i1: float
    i2: float
    i3: float
    i4: float
    i5: float
    two_i3: float  # 2.0 * I3
    m2_i1: float  # -2.0 * I1
    m2_i2: float  # -2.0 * I2
    neg_i3: float  # -I3
    det45: float  # I4 * I5
    g0: float
    g1: float
    kinematic: bool  # gravity_form == 'kinematic'


def _model_constants(params: PhantomParams) -> _Constants:
    i0, i1, i2, i3, i4, i5 = params.inertia
    g0, g1 = params.gravity
    return _Constants(
        i0, i1, i2, i3, i4, i5, 2.0 * i3, -2.0 * i1, -2.0 * i2, -i3, i4 * i5, g0, g1,
        params.gravity_form == 'kinematic',
    )  # fmt: skip


def _array_constants(constants: _Constants) -> np.ndarray:
    array = np.array([float(v) for v in constants])  # kinematic: 1.0 or 0.0
    array.setflags(write=False)
    return array


def _constants(params: PhantomParams) -> _Constants:
    return params._constants  # type: ignore[attr-defined]  # set by _set_constants


def kernel_constants(params: PhantomParams) -> np.ndarray:
    """``_Constants`` as a read-only float64 array (``kinematic`` as 1.0 / 0.0): the robot as the
    compiled kernels (``robot_kernels``) take it; an array passes numba's dispatcher in ~0.1 us,
    a named tuple in ~1 us (read-only also in an unpickled or copied PhantomParams:
    ``__setstate__``)."""
    return params._kernel_constants  # type: ignore[attr-defined]  # set by _set_constants
