"""Realistic synthetic POI motion: more harmonics than any fitted model, coupling, drift, noise.

The motion of each axis is (cf. eq. 2, extended):

    p(t) = sum_i D_r(t) A_{r,i} sin(i phi_r(t) + psi)                 respiratory harmonics
         + sum_j D_c(t) A_{c,j} sin(j phi_c(t) + psi)                 cardiac harmonics
         + sum_m D_r D_c A_{-,m} sin(m phi_c(t) - phi_r(t) + psi)     coupled, m w_c - w_r
         + sum_m D_r D_c A_{+,m} sin(m phi_c(t) + phi_r(t) + psi)     coupled, m w_c + w_r

with one random phase psi per term and axis (seeded generator). Each rhythm (``rhythm.Rhythm``)
has a slowly drifting and trending rate; without cycle-to-cycle variation its phase is the exact
integral of that rate and the depths D are 1 (the paper-like scenarios, unchanged). With
variation the phase follows a train of beats or breaths: heart-rate variability, breath-to-breath
period and depth variation, a sharp systole (phase warp), premature (ectopic) beats and pauses
(apnoea); see ``rhythm``. No breathing at all (``respiratory = None``): no respiratory or coupled
terms and w_r = 0. The measurement adds white Gaussian noise and, optionally, sparse outliers.
Positions are relative to the POI's rest position [m].

Truth frequencies (/heart/frequencies_truth): the instantaneous fundamentals [w_r, w_c]: the
drifting rate, or 2 pi / (length of the current cycle) with cycles; w_r = 0 (never NaN: heart
bags hold finite truth only) while there is no breathing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import Any

import numpy as np

from tracking_common_pkg.core.timing import NS_PER_S

from .rhythm import LIST_FIELDS, NUMBER_FIELDS, Rhythm, track

# Independent generator streams of the variation features, so that adding one feature to a
# scenario changes no other draw: numpy SeedSequence([seed, stream, rhythm]).
_PERIOD_STREAM, _DEPTH_STREAM, _OUTLIER_STREAM = 1, 2, 3


def _amplitude_table(name: str, rows) -> tuple[tuple[float, float, float], ...]:
    out = []
    for i, row in enumerate(rows):
        values = tuple(float(v) for v in row)
        if len(values) != 3:
            raise ValueError(f'{name}[{i}] must list three amplitudes [x, y, z] in metres, got {row!r}')
        if not all(math.isfinite(v) and v >= 0.0 for v in values):
            raise ValueError(f'{name}[{i}] amplitudes must be finite and >= 0 m, got {row!r}')
        out.append(values)
    return tuple(out)


@dataclass(frozen=True)
class Outliers:
    """Sparse measurement outliers (tracking glitches) on /heart/poi, truth unaffected.

    Attributes:
        fraction: share of the samples that are outliers [-], in [0, 0.1]: exactly
            round(fraction * n) samples, chosen uniformly without replacement.
        magnitude_m: each outlier is displaced by this distance in a uniformly random direction [m].
    """

    fraction: float
    magnitude_m: float

    def validate(self, name: str) -> None:
        for attr, high in (('fraction', 0.1), ('magnitude_m', 0.1)):
            value = getattr(self, attr)
            if not isinstance(value, (int, float)) or not (math.isfinite(value) and 0.0 <= value <= high):
                raise ValueError(f'{name}.{attr} must be a number in [0, {high}], got {value!r}')


@dataclass(frozen=True)
class HeartScenario:
    """Everything the synthesizer needs (loaded from config/scenarios/*.yaml by ``load_scenario``).

    Attributes:
        name: scenario name (bag provenance).
        duration_s: length of the recording [s]; samples j = 0 .. floor(duration * fs).
        sample_rate_hz: sampling rate fs [Hz].
        noise_std_m: white measurement noise standard deviation per axis [m].
        seed: seed of the numpy Generator (phases, then noise; variation features use own streams).
        respiratory: the breathing rhythm, or None for no breathing (apnoea, a phantom).
        cardiac: the heart rhythm.
        respiratory_amplitudes_m: rows i = 1..: [x, y, z] amplitude of harmonic i w_r [m].
        cardiac_amplitudes_m: rows j = 1..: amplitude of harmonic j w_c [m].
        coupled_minus_amplitudes_m: rows m = 1..: amplitude at m w_c - w_r [m].
        coupled_plus_amplitudes_m: rows m = 1..: amplitude at m w_c + w_r [m].
        outliers: sparse measurement outliers, or None.
        description: free text.
    """

    name: str
    duration_s: float
    sample_rate_hz: float
    noise_std_m: float
    seed: int
    respiratory: Rhythm | None
    cardiac: Rhythm
    respiratory_amplitudes_m: tuple = ()
    cardiac_amplitudes_m: tuple = ()
    coupled_minus_amplitudes_m: tuple = ()
    coupled_plus_amplitudes_m: tuple = ()
    outliers: Outliers | None = None
    description: str = ''
    source_path: str = field(default='', compare=False)

    def __post_init__(self) -> None:
        where = f'scenario {self.source_path or self.name!r}'
        for attr in ('duration_s', 'sample_rate_hz', 'noise_std_m'):
            value = getattr(self, attr)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                raise ValueError(f'{where}: {attr} must be a finite number, got {value!r}')
        if self.duration_s <= 0.0:
            raise ValueError(f'{where}: duration_s must be > 0 s, got {self.duration_s!r}')
        if self.sample_rate_hz <= 0.0:
            raise ValueError(f'{where}: sample_rate_hz must be > 0 Hz, got {self.sample_rate_hz!r}')
        if self.noise_std_m < 0.0:
            raise ValueError(f'{where}: noise_std_m must be >= 0 m, got {self.noise_std_m!r}')
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ValueError(f'{where}: seed must be a non-negative integer, got {self.seed!r}')
        if self.respiratory is not None:
            self.respiratory.validate(f'{where}: respiratory', self.duration_s)
        self.cardiac.validate(f'{where}: cardiac', self.duration_s)
        if self.outliers is not None:
            self.outliers.validate(f'{where}: outliers')
        for attr in (
            'respiratory_amplitudes_m',
            'cardiac_amplitudes_m',
            'coupled_minus_amplitudes_m',
            'coupled_plus_amplitudes_m',
        ):
            object.__setattr__(self, attr, _amplitude_table(f'{where}: {attr}', getattr(self, attr)))
        if self.respiratory is None:
            if (
                self.respiratory_amplitudes_m
                or self.coupled_minus_amplitudes_m
                or self.coupled_plus_amplitudes_m
            ):
                raise ValueError(
                    f'{where}: no breathing (respiratory: none) leaves no respiratory_amplitudes_m '
                    'or coupled amplitudes to use; remove them'
                )
        elif not self.respiratory_amplitudes_m:
            raise ValueError(f'{where}: respiratory_amplitudes_m needs at least one row')
        if not self.cardiac_amplitudes_m:
            raise ValueError(f'{where}: cardiac_amplitudes_m needs at least one row')
        nyquist = math.pi * self.sample_rate_hz
        w_c = self.cardiac.max_rate_rad_s(self.duration_s)
        w_r = self.respiratory.max_rate_rad_s(self.duration_s) if self.respiratory is not None else 0.0
        highest = max(
            len(self.respiratory_amplitudes_m) * w_r,
            len(self.cardiac_amplitudes_m) * w_c,
            len(self.coupled_plus_amplitudes_m) * w_c + w_r,
        )
        if highest >= nyquist:
            raise ValueError(
                f'{where}: highest harmonic {highest:.3f} rad/s (at the fastest instantaneous rates) '
                f'is at or above the Nyquist rate pi*sample_rate_hz = {nyquist:.3f} rad/s'
            )

    @property
    def n_samples(self) -> int:
        return int(math.floor(self.duration_s * self.sample_rate_hz + 1e-9)) + 1


@dataclass(frozen=True)
class SynthesizedMotion:
    """Output of ``synthesize`` (positions relative to the rest position).

    Attributes:
        stamps_ns: (n,) int64, stamp_j = round(j * 1e9 / fs) [ns].
        positions: (n, 3) noisy measurements (with outliers) [m].
        truth_positions: (n, 3) noise-free motion [m].
        frequencies: (n, 2) true instantaneous [w_r, w_c] [rad/s] (w_r = 0 without breathing).
        outlier_samples: (n,) True where an outlier was added.
    """

    stamps_ns: np.ndarray
    positions: np.ndarray
    truth_positions: np.ndarray
    frequencies: np.ndarray
    outlier_samples: np.ndarray


def sample_stamps_ns(n: int, sample_rate_hz: float) -> np.ndarray:
    """stamp_j = round(j * 1e9 / fs) [ns], j = 0 .. n-1.

    Same expression (float division, round half to even) as
    ``tracking_common_pkg.core.step_stamp_ns`` so the two never disagree by a nanosecond.
    """
    j = np.arange(n, dtype=np.int64)
    return np.round((j * NS_PER_S).astype(float) / float(sample_rate_hz)).astype(np.int64)


def _stream(seed: int, stream: int, which: int = 0) -> np.random.Generator:
    return np.random.default_rng([seed, stream, which])


def rhythm_tracks(scenario: HeartScenario, t: np.ndarray):
    """(respiratory track or None, cardiac track) of the scenario at times ``t`` [s]."""
    tracks = []
    for which, rhythm in enumerate((scenario.respiratory, scenario.cardiac)):
        tracks.append(
            None
            if rhythm is None
            else track(
                rhythm,
                t,
                scenario.duration_s,
                _stream(scenario.seed, _PERIOD_STREAM, which),
                _stream(scenario.seed, _DEPTH_STREAM, which),
            )
        )
    return tracks[0], tracks[1]


def _product(*depths):
    present = [d for d in depths if d is not None]
    if not present:
        return None
    out = present[0]
    for d in present[1:]:
        out = out * d
    return out


def synthesize(scenario: HeartScenario) -> SynthesizedMotion:
    """Sample the scenario's motion (module docstring) deterministically from its seed."""
    rng = np.random.default_rng(scenario.seed)
    stamps = sample_stamps_ns(scenario.n_samples, scenario.sample_rate_hz)
    t = stamps * 1e-9
    resp, card = rhythm_tracks(scenario, t)
    phi_c = card.phase
    terms = []  # (phase (n,), amplitudes (3,), depth (n,) or None)
    if resp is not None:
        phi_r = resp.phase
        both = _product(resp.depth, card.depth)
        terms += [
            (i * phi_r, a, resp.depth) for i, a in enumerate(scenario.respiratory_amplitudes_m, start=1)
        ]
    terms += [(j * phi_c, a, card.depth) for j, a in enumerate(scenario.cardiac_amplitudes_m, start=1)]
    if resp is not None:
        terms += [
            (m * phi_c - phi_r, a, both) for m, a in enumerate(scenario.coupled_minus_amplitudes_m, start=1)
        ]
        terms += [
            (m * phi_c + phi_r, a, both) for m, a in enumerate(scenario.coupled_plus_amplitudes_m, start=1)
        ]
    offsets = rng.uniform(0.0, 2.0 * math.pi, size=(len(terms), 3))
    truth = np.zeros((t.shape[0], 3))
    for (phase, amplitudes, depth), psi in zip(terms, offsets, strict=True):
        if depth is None:
            truth += np.sin(phase[:, None] + psi[None, :]) * np.asarray(amplitudes)[None, :]
        else:
            truth += np.sin(phase[:, None] + psi[None, :]) * (
                depth[:, None] * np.asarray(amplitudes)[None, :]
            )
    noise = rng.normal(0.0, 1.0, size=truth.shape) * scenario.noise_std_m
    positions = truth + noise
    outlier = np.zeros(t.shape[0], dtype=bool)
    count = 0 if scenario.outliers is None else round(scenario.outliers.fraction * t.shape[0])
    if count and scenario.outliers is not None:
        orng = _stream(scenario.seed, _OUTLIER_STREAM)
        outlier[orng.choice(t.shape[0], size=count, replace=False)] = True
        direction = orng.standard_normal((count, 3))
        direction /= np.linalg.norm(direction, axis=1, keepdims=True)
        positions[outlier] += scenario.outliers.magnitude_m * direction
    w_r = resp.rate if resp is not None else np.zeros_like(t)
    frequencies = np.column_stack([w_r, card.rate])
    return SynthesizedMotion(stamps, positions, truth, frequencies, outlier)


# -- scenario files (config/scenarios/*.yaml, read by heart_motion_pkg.scenario_file) ---------
_SCENARIO_KEYS = {
    'name',
    'description',
    'duration_s',
    'sample_rate_hz',
    'noise_std_m',
    'seed',
    'respiratory',
    'cardiac',
    'coupled',
    'outliers',
}


def _number(where: str, key: str, value) -> float:
    if not isinstance(value, (int, float)) or isinstance(value, bool):
        raise ValueError(f'{where}: {key} must be a number, got {value!r}')
    return float(value)


def _rhythm_block(where: str, name: str, block) -> tuple[Rhythm, list]:
    if not isinstance(block, dict):
        raise ValueError(
            f"{where}: missing mapping '{name}:'"
            + (" (write 'respiratory: none' for no breathing)" if name == 'respiratory' else '')
        )
    block = dict(block)
    amplitudes = block.pop('amplitudes_m', None)
    if amplitudes is None:
        raise ValueError(f'{where}: {name}.amplitudes_m is missing')
    unknown = sorted(set(block) - {*NUMBER_FIELDS, *LIST_FIELDS})
    if unknown:
        raise ValueError(
            f'{where}: {name}: unknown keys {unknown} (known: {sorted({*NUMBER_FIELDS, *LIST_FIELDS})})'
        )
    if 'rate_rad_s' not in block:
        raise ValueError(f'{where}: {name}.rate_rad_s is missing')
    kwargs: dict[str, Any] = {
        k: _number(where, f'{name}.{k}', v) for k, v in block.items() if k in NUMBER_FIELDS
    }
    if 'premature_at_s' in block:
        times = block['premature_at_s']
        if not isinstance(times, list):
            raise ValueError(f'{where}: {name}.premature_at_s must be a list of times [s], got {times!r}')
        kwargs['premature_at_s'] = tuple(_number(where, f'{name}.premature_at_s[]', v) for v in times)
    if 'pauses_s' in block:
        pauses = block['pauses_s']
        if not isinstance(pauses, list) or not all(isinstance(p, list) for p in pauses):
            raise ValueError(f'{where}: {name}.pauses_s must be a list of [start, end] in s, got {pauses!r}')
        kwargs['pauses_s'] = tuple(tuple(_number(where, f'{name}.pauses_s[]', v) for v in p) for p in pauses)
    return Rhythm(**kwargs), amplitudes


def scenario_from_dict(data: dict, source: str = '') -> HeartScenario:
    """Build a ``HeartScenario`` from the YAML mapping (top-level key ``scenario``).

    ``respiratory: none`` (or null) means no breathing; ``outliers: {fraction, magnitude_m}``
    is optional. Every rhythm key is a ``Rhythm`` field.
    """
    where = f'scenario {source!r}' if source else 'scenario'
    if not isinstance(data, dict) or not isinstance(data.get('scenario'), dict):
        raise ValueError(f"{where}: expected a mapping with a top-level 'scenario:' key")
    s = dict(data['scenario'])
    unknown = sorted(set(s) - _SCENARIO_KEYS)
    if unknown:
        raise ValueError(f'{where}: unknown keys {unknown} (known: {sorted(_SCENARIO_KEYS)})')
    resp_amp: list = []
    respiratory: Rhythm | None = None
    no_breathing = 'respiratory' in s and (
        s['respiratory'] is None or str(s['respiratory']).lower() == 'none'
    )
    if not no_breathing:
        respiratory, resp_amp = _rhythm_block(where, 'respiratory', s.get('respiratory'))
    cardiac, card_amp = _rhythm_block(where, 'cardiac', s.get('cardiac'))
    coupled = s.get('coupled') or {}
    if not isinstance(coupled, dict) or set(coupled) - {'minus_amplitudes_m', 'plus_amplitudes_m'}:
        raise ValueError(f"{where}: 'coupled' may hold only minus_amplitudes_m and plus_amplitudes_m")
    outliers = s.get('outliers')
    if outliers is not None:
        if not isinstance(outliers, dict) or set(outliers) != {'fraction', 'magnitude_m'}:
            raise ValueError(
                f"{where}: 'outliers' must hold exactly fraction and magnitude_m, got {outliers!r}"
            )
        outliers = Outliers(**{k: _number(where, f'outliers.{k}', v) for k, v in outliers.items()})
    for key in ('duration_s', 'sample_rate_hz', 'noise_std_m', 'seed'):
        if key not in s:
            raise ValueError(f'{where}: {key} is missing')
    for key in ('duration_s', 'sample_rate_hz', 'noise_std_m'):
        if isinstance(s[key], int) and not isinstance(s[key], bool):
            s[key] = float(s[key])
    for key, rows in (
        ('respiratory.amplitudes_m', resp_amp),
        ('cardiac.amplitudes_m', card_amp),
        ('coupled.minus_amplitudes_m', coupled.get('minus_amplitudes_m', ())),
        ('coupled.plus_amplitudes_m', coupled.get('plus_amplitudes_m', ())),
    ):
        if not isinstance(rows, (list, tuple)) or not all(isinstance(r, (list, tuple)) for r in rows):
            raise ValueError(f'{where}: {key} must be a list of [x, y, z] rows in metres')
        for i, row in enumerate(rows):
            if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in row):
                raise ValueError(f'{where}: {key}[{i}] must hold numbers, got {row!r}')
    return HeartScenario(
        name=str(s.get('name', Path(source).stem if source else 'scenario')),
        description=str(s.get('description', '')),
        duration_s=s['duration_s'],
        sample_rate_hz=s['sample_rate_hz'],
        noise_std_m=s['noise_std_m'],
        seed=s['seed'],
        respiratory=respiratory,
        cardiac=cardiac,
        respiratory_amplitudes_m=tuple(resp_amp),
        cardiac_amplitudes_m=tuple(card_amp),
        coupled_minus_amplitudes_m=tuple(coupled.get('minus_amplitudes_m', ())),
        coupled_plus_amplitudes_m=tuple(coupled.get('plus_amplitudes_m', ())),
        outliers=outliers,
        source_path=source,
    )
