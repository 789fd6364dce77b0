"""Realistic synthetic POI motion: more harmonics than any fitted model, coupling, drift, noise.

The motion of each axis is (cf. eq. 2, extended):

    p(t) = sum_i A_{r,i} sin(i phi_r(t) + psi)                     respiratory harmonics
         + sum_j A_{c,j} sin(j phi_c(t) + psi)                     cardiac harmonics
         + sum_m A_{-,m} sin(m phi_c(t) - phi_r(t) + psi)          coupled, m w_c - w_r
         + sum_m A_{+,m} sin(m phi_c(t) + phi_r(t) + psi)          coupled, m w_c + w_r

with one random phase psi per term and axis (seeded generator). The rates drift slowly and
smoothly, w(t) = w0 + d sin(2 pi t / T_d + phi_d), and the phases are their exact integrals
phi(t) = int_0^t w (no frequency jumps). The measurement adds white Gaussian noise.
Positions are relative to the POI's rest position [m].
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path

import numpy as np

from tracking_common_pkg.core.timing import NS_PER_S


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
class RateDrift:
    """A rate w(t) = rate + amplitude sin(2 pi t / period + phase) [rad/s]."""

    rate_rad_s: float
    drift_amplitude_rad_s: float = 0.0
    drift_period_s: float = 60.0
    drift_phase_rad: float = 0.0

    def validate(self, name: str) -> None:
        for attr in ('rate_rad_s', 'drift_amplitude_rad_s', 'drift_period_s', 'drift_phase_rad'):
            if not math.isfinite(getattr(self, attr)):
                raise ValueError(f'{name}.{attr} must be finite, got {getattr(self, attr)!r}')
        if self.rate_rad_s <= 0.0:
            raise ValueError(f'{name}.rate_rad_s must be > 0 rad/s, got {self.rate_rad_s!r}')
        if not 0.0 <= self.drift_amplitude_rad_s < self.rate_rad_s:
            raise ValueError(
                f'{name}.drift_amplitude_rad_s must be in [0, rate_rad_s={self.rate_rad_s}) '
                f'so the rate stays positive, got {self.drift_amplitude_rad_s!r}'
            )
        if self.drift_period_s <= 0.0:
            raise ValueError(f'{name}.drift_period_s must be > 0 s, got {self.drift_period_s!r}')

    @property
    def max_rate_rad_s(self) -> float:
        return self.rate_rad_s + self.drift_amplitude_rad_s

    def rate(self, t: np.ndarray) -> np.ndarray:
        """Instantaneous w(t) [rad/s]."""
        omega_d = 2.0 * math.pi / self.drift_period_s
        return self.rate_rad_s + self.drift_amplitude_rad_s * np.sin(omega_d * t + self.drift_phase_rad)

    def phase(self, t: np.ndarray) -> np.ndarray:
        """phi(t) = int_0^t w(s) ds [rad], exact."""
        omega_d = 2.0 * math.pi / self.drift_period_s
        return self.rate_rad_s * t - (self.drift_amplitude_rad_s / omega_d) * (
            np.cos(omega_d * t + self.drift_phase_rad) - math.cos(self.drift_phase_rad)
        )


@dataclass(frozen=True)
class HeartScenario:
    """Everything the synthesizer needs (loaded from config/scenarios/*.yaml by ``load_scenario``).

    Attributes:
        name: scenario name (bag provenance).
        duration_s: length of the recording [s]; samples j = 0 .. floor(duration * fs).
        sample_rate_hz: sampling rate fs [Hz].
        noise_std_m: white measurement noise standard deviation per axis [m].
        seed: seed of the numpy Generator (phases, then noise).
        respiratory, cardiac: fundamental rates and their drift.
        respiratory_amplitudes_m: rows i = 1..: [x, y, z] amplitude of harmonic i w_r [m].
        cardiac_amplitudes_m: rows j = 1..: amplitude of harmonic j w_c [m].
        coupled_minus_amplitudes_m: rows m = 1..: amplitude at m w_c - w_r [m].
        coupled_plus_amplitudes_m: rows m = 1..: amplitude at m w_c + w_r [m].
        description: free text.
    """

    name: str
    duration_s: float
    sample_rate_hz: float
    noise_std_m: float
    seed: int
    respiratory: RateDrift
    cardiac: RateDrift
    respiratory_amplitudes_m: tuple = ()
    cardiac_amplitudes_m: tuple = ()
    coupled_minus_amplitudes_m: tuple = ()
    coupled_plus_amplitudes_m: tuple = ()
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
        self.respiratory.validate(f'{where}: respiratory')
        self.cardiac.validate(f'{where}: cardiac')
        for attr in (
            'respiratory_amplitudes_m',
            'cardiac_amplitudes_m',
            'coupled_minus_amplitudes_m',
            'coupled_plus_amplitudes_m',
        ):
            object.__setattr__(self, attr, _amplitude_table(f'{where}: {attr}', getattr(self, attr)))
        if not self.respiratory_amplitudes_m or not self.cardiac_amplitudes_m:
            raise ValueError(
                f'{where}: respiratory_amplitudes_m and cardiac_amplitudes_m need at least one row'
            )
        nyquist = math.pi * self.sample_rate_hz
        highest = max(
            len(self.respiratory_amplitudes_m) * self.respiratory.max_rate_rad_s,
            len(self.cardiac_amplitudes_m) * self.cardiac.max_rate_rad_s,
            len(self.coupled_plus_amplitudes_m) * self.cardiac.max_rate_rad_s
            + self.respiratory.max_rate_rad_s,
        )
        if highest >= nyquist:
            raise ValueError(
                f'{where}: highest harmonic {highest:.3f} rad/s is at or above the Nyquist '
                f'rate pi*sample_rate_hz = {nyquist:.3f} rad/s'
            )

    @property
    def n_samples(self) -> int:
        return int(math.floor(self.duration_s * self.sample_rate_hz + 1e-9)) + 1


@dataclass(frozen=True)
class SynthesizedMotion:
    """Output of ``synthesize`` (positions relative to the rest position).

    Attributes:
        stamps_ns: (n,) int64, stamp_j = round(j * 1e9 / fs) [ns].
        positions: (n, 3) noisy measurements [m].
        truth_positions: (n, 3) noise-free motion [m].
        frequencies: (n, 2) true instantaneous [w_r, w_c] [rad/s].
    """

    stamps_ns: np.ndarray
    positions: np.ndarray
    truth_positions: np.ndarray
    frequencies: np.ndarray


def sample_stamps_ns(n: int, sample_rate_hz: float) -> np.ndarray:
    """stamp_j = round(j * 1e9 / fs) [ns], j = 0 .. n-1.

    Same expression (float division, round half to even) as
    ``tracking_common_pkg.core.step_stamp_ns`` so the two never disagree by a nanosecond.
    """
    j = np.arange(n, dtype=np.int64)
    return np.round((j * NS_PER_S).astype(float) / float(sample_rate_hz)).astype(np.int64)


def synthesize(scenario: HeartScenario) -> SynthesizedMotion:
    """Sample the scenario's motion (module docstring) deterministically from its seed."""
    rng = np.random.default_rng(scenario.seed)
    stamps = sample_stamps_ns(scenario.n_samples, scenario.sample_rate_hz)
    t = stamps * 1e-9
    phi_r = scenario.respiratory.phase(t)
    phi_c = scenario.cardiac.phase(t)
    terms = []  # (phase (n,), amplitudes (3,))
    terms += [(i * phi_r, a) for i, a in enumerate(scenario.respiratory_amplitudes_m, start=1)]
    terms += [(j * phi_c, a) for j, a in enumerate(scenario.cardiac_amplitudes_m, start=1)]
    terms += [(m * phi_c - phi_r, a) for m, a in enumerate(scenario.coupled_minus_amplitudes_m, start=1)]
    terms += [(m * phi_c + phi_r, a) for m, a in enumerate(scenario.coupled_plus_amplitudes_m, start=1)]
    offsets = rng.uniform(0.0, 2.0 * math.pi, size=(len(terms), 3))
    truth = np.zeros((t.shape[0], 3))
    for (phase, amplitudes), psi in zip(terms, offsets, strict=True):
        truth += np.sin(phase[:, None] + psi[None, :]) * np.asarray(amplitudes)[None, :]
    noise = rng.normal(0.0, 1.0, size=truth.shape) * scenario.noise_std_m
    frequencies = np.column_stack([scenario.respiratory.rate(t), scenario.cardiac.rate(t)])
    return SynthesizedMotion(stamps, truth + noise, truth, frequencies)


def scenario_from_dict(data: dict, source: str = '') -> HeartScenario:
    """Build a ``HeartScenario`` from the YAML mapping (top-level key ``scenario``)."""
    where = f'scenario {source!r}' if source else 'scenario'
    if not isinstance(data, dict) or not isinstance(data.get('scenario'), dict):
        raise ValueError(f"{where}: expected a mapping with a top-level 'scenario:' key")
    s = dict(data['scenario'])
    known = {
        'name',
        'description',
        'duration_s',
        'sample_rate_hz',
        'noise_std_m',
        'seed',
        'respiratory',
        'cardiac',
        'coupled',
    }
    unknown = sorted(set(s) - known)
    if unknown:
        raise ValueError(f'{where}: unknown keys {unknown} (known: {sorted(known)})')

    def rate(block_name: str) -> tuple[RateDrift, tuple]:
        block = s.get(block_name)
        if not isinstance(block, dict):
            raise ValueError(f"{where}: missing mapping '{block_name}:'")
        block = dict(block)
        amplitudes = block.pop('amplitudes_m', None)
        if amplitudes is None:
            raise ValueError(f'{where}: {block_name}.amplitudes_m is missing')
        try:
            drift = RateDrift(**{k: float(v) for k, v in block.items()})
        except TypeError as exc:
            raise ValueError(f'{where}: {block_name}: {exc}') from None
        except ValueError as exc:
            raise ValueError(f'{where}: {block_name}: non-numeric value ({exc})') from None
        return drift, amplitudes

    respiratory, resp_amp = rate('respiratory')
    cardiac, card_amp = rate('cardiac')
    coupled = s.get('coupled') or {}
    if not isinstance(coupled, dict) or set(coupled) - {'minus_amplitudes_m', 'plus_amplitudes_m'}:
        raise ValueError(f"{where}: 'coupled' may hold only minus_amplitudes_m and plus_amplitudes_m")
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
        source_path=source,
    )
