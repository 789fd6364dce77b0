"""Rhythms of a synthetic heart: the respiratory or cardiac phase, rate and depth over time.

A rhythm has a nominal rate w(t) = w0 + c t + d sin(2 pi t / T_d + phi_d) [rad/s] (slow trend c
and slow sinusoidal drift d). Without cycle-to-cycle variation (the paper-like scenarios) its
phase is the exact integral phi(t) = int_0^t w and its instantaneous rate is w(t).

With variation (any of period/depth variability, sharpness, premature cycles, pauses) the rhythm
is a train of cycles k = 0, 1, ... (beats or breaths), built once from the seed:

- cycle k starts at t_k (t_0 = 0) and lasts T_k = f_k 2 pi / w(t_k) with f_k = 1 + sigma eps_k,
  eps_k an AR(1) sequence (coefficient rho, unit stationary variance, clipped to +-3):
  heart-rate variability for the heart, breath-to-breath variability for breathing;
- premature cycle (ectopic beat): the first cycle starting at or after each listed time has
  f_k = q (the prematurity) and the next one f = 2 - q (full compensatory pause), both without
  variability, so the beats after the pair keep the schedule they would have had;
- pause [a, b] (apnoea, ventilator pause): from the first cycle end t_e >= a (the breath in
  progress is finished) for b - a seconds the phase holds and the rate is 0; the next cycle
  starts at t_e + (b - a);
- inside a cycle phi = 2 pi (k + g(u)), u = (t - t_k) / T_k, with the warp
  g(u) = u + b / (2 pi) sin(2 pi u), b = sharpness in [0, 1): the phase runs (1 + b) times its
  mean speed at the start of the cycle (a sharp systole) and (1 - b) times at mid cycle;
  g(0) = 0, g(1) = 1, g' > 0, so each cycle holds exactly one period of the waveform;
- the instantaneous rate (the truth on /heart/frequencies_truth) is the cycle's fundamental
  2 pi / T_k, 0 in a pause;
- the depth (factor on the rhythm's own harmonics) is a_k = 1 + sigma_d delta_k at the start of
  cycle k (delta_k AR(1) like eps_k, own stream), blended within the cycle with the C1 smoothstep
  a(t) = a_k + (a_k+1 - a_k)(3u^2 - 2u^3), and held in a pause (the position is continuous).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
import math

import numpy as np

_CLIP = 3.0  # AR(1) draws are clipped to +-3 standard deviations (bounds the shortest cycle)


def _finite(name: str, attr: str, value) -> float:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f'{name}.{attr} must be a finite number, got {value!r}')
    return float(value)


@dataclass(frozen=True)
class Rhythm:
    """One rhythm (module docstring); all variation fields default to "none".

    Attributes:
        rate_rad_s: nominal rate w0 [rad/s].
        drift_amplitude_rad_s, drift_period_s, drift_phase_rad: slow sinusoidal drift d, T_d [s], phi_d [rad].
        trend_rad_s2: slow linear trend c of the rate [rad/s per s].
        period_variability: sigma, standard deviation of T_k / nominal - 1 [-], in [0, 0.3].
        depth_variability: sigma_d, standard deviation of the depth factor [-], in [0, 0.3].
        variability_correlation: rho, AR(1) coefficient between successive cycles [-], in [0, 1).
        sharpness: b, phase warp within each cycle [-], in [0, 1).
        premature_at_s: times [s]; the first cycle starting at or after each is premature.
        prematurity: q, premature cycle length / nominal [-], in (0, 1).
        pauses_s: ((a, b), ...) [s], 0 <= a < b, increasing: b - a seconds without this rhythm,
            from the first cycle end at or after a.
    """

    rate_rad_s: float
    drift_amplitude_rad_s: float = 0.0
    drift_period_s: float = 60.0
    drift_phase_rad: float = 0.0
    trend_rad_s2: float = 0.0
    period_variability: float = 0.0
    depth_variability: float = 0.0
    variability_correlation: float = 0.0
    sharpness: float = 0.0
    premature_at_s: tuple = ()
    prematurity: float = 0.6
    pauses_s: tuple = ()

    def validate(self, name: str, duration_s: float | None = None) -> None:
        for attr in NUMBER_FIELDS:
            _finite(name, attr, getattr(self, attr))
        if self.rate_rad_s <= 0.0:
            raise ValueError(f'{name}.rate_rad_s must be > 0 rad/s, got {self.rate_rad_s!r}')
        if not 0.0 <= self.drift_amplitude_rad_s < self.rate_rad_s:
            raise ValueError(
                f'{name}.drift_amplitude_rad_s must be in [0, rate_rad_s={self.rate_rad_s}) '
                f'so the rate stays positive, got {self.drift_amplitude_rad_s!r}'
            )
        if self.drift_period_s <= 0.0:
            raise ValueError(f'{name}.drift_period_s must be > 0 s, got {self.drift_period_s!r}')
        for attr in ('period_variability', 'depth_variability'):
            if not 0.0 <= getattr(self, attr) <= 0.3:
                raise ValueError(f'{name}.{attr} must be in [0, 0.3], got {getattr(self, attr)!r}')
        if not 0.0 <= self.variability_correlation < 1.0:
            raise ValueError(
                f'{name}.variability_correlation must be in [0, 1), got {self.variability_correlation!r}'
            )
        if not 0.0 <= self.sharpness < 1.0:
            raise ValueError(f'{name}.sharpness must be in [0, 1), got {self.sharpness!r}')
        if not 0.0 < self.prematurity < 1.0:
            raise ValueError(f'{name}.prematurity must be in (0, 1), got {self.prematurity!r}')
        times = [_finite(name, 'premature_at_s[]', v) for v in self.premature_at_s]
        if any(v < 0.0 for v in times) or times != sorted(times):
            raise ValueError(
                f'{name}.premature_at_s must be increasing times >= 0 s, got {self.premature_at_s!r}'
            )
        last_end = -math.inf
        for i, pause in enumerate(self.pauses_s):
            if len(pause) != 2:
                raise ValueError(f'{name}.pauses_s[{i}] must be [start, end] in s, got {pause!r}')
            a, b = (_finite(name, f'pauses_s[{i}]', v) for v in pause)
            if not (0.0 <= a < b) or a < last_end:
                raise ValueError(
                    f'{name}.pauses_s[{i}] = {list(pause)} must satisfy 0 <= start < end, after the '
                    'previous pause'
                )
            last_end = b
        if duration_s is not None and self.lowest_rate_rad_s(duration_s) <= 0.0:
            raise ValueError(
                f'{name}.trend_rad_s2 = {self.trend_rad_s2!r} takes the rate to '
                f'{self.lowest_rate_rad_s(duration_s):.3f} rad/s within {duration_s} s; it must stay > 0'
            )

    @property
    def has_cycles(self) -> bool:
        """True if the rhythm needs the cycle train (any cycle-to-cycle variation)."""
        return bool(
            self.period_variability
            or self.depth_variability
            or self.sharpness
            or self.premature_at_s
            or self.pauses_s
        )

    def lowest_rate_rad_s(self, duration_s: float) -> float:
        return self.rate_rad_s - self.drift_amplitude_rad_s - max(0.0, -self.trend_rad_s2) * duration_s

    def max_rate_rad_s(self, duration_s: float = 0.0) -> float:
        """Upper bound of the instantaneous phase speed [rad/s] over [0, duration] (Nyquist check)."""
        nominal = self.rate_rad_s + self.drift_amplitude_rad_s + max(0.0, self.trend_rad_s2) * duration_s
        shortest = 1.0 - _CLIP * self.period_variability
        if self.premature_at_s:
            shortest = min(shortest, self.prematurity)
        return nominal * (1.0 + self.sharpness) / shortest

    def rate(self, t: np.ndarray) -> np.ndarray:
        """Nominal w(t) [rad/s] (the instantaneous rate when ``has_cycles`` is False)."""
        omega_d = 2.0 * math.pi / self.drift_period_s
        w = self.rate_rad_s + self.drift_amplitude_rad_s * np.sin(omega_d * t + self.drift_phase_rad)
        if self.trend_rad_s2:
            w = w + self.trend_rad_s2 * t
        return w

    def phase(self, t: np.ndarray) -> np.ndarray:
        """phi(t) = int_0^t w(s) ds [rad] of the nominal rate, exact."""
        omega_d = 2.0 * math.pi / self.drift_period_s
        phi = self.rate_rad_s * t - (self.drift_amplitude_rad_s / omega_d) * (
            np.cos(omega_d * t + self.drift_phase_rad) - math.cos(self.drift_phase_rad)
        )
        if self.trend_rad_s2:
            phi = phi + 0.5 * self.trend_rad_s2 * t * t
        return phi


#: The scalar and the list fields of ``Rhythm`` (the keys of a rhythm block in a scenario file).
NUMBER_FIELDS = tuple(f.name for f in fields(Rhythm) if f.type == 'float')
LIST_FIELDS = tuple(f.name for f in fields(Rhythm) if f.type == 'tuple')


@dataclass(frozen=True)
class CycleTrain:
    """The segments of a rhythm with cycles (module docstring).

    Attributes:
        starts_s: (m,) segment start times [s], starts_s[0] = 0, increasing.
        lengths_s: (m,) segment lengths [s].
        is_pause: (m,) True for a pause segment.
        premature: (m,) True for a premature cycle.
        cycle_index: (m,) number of cycles completed before the segment.
        depth: (number of cycles + 1,) depth a_k at the start of cycle k [-].
    """

    starts_s: np.ndarray
    lengths_s: np.ndarray
    is_pause: np.ndarray
    premature: np.ndarray
    cycle_index: np.ndarray
    depth: np.ndarray

    @property
    def cycle_lengths_s(self) -> np.ndarray:
        """T_k of the cycles (pauses left out) [s]."""
        return self.lengths_s[~self.is_pause]


def _ar1(rng: np.random.Generator, rho: float):
    """Endless AR(1) draws with unit stationary variance, one normal per draw."""
    e = float(rng.standard_normal())
    scale = math.sqrt(1.0 - rho * rho)
    while True:
        yield e
        e = rho * e + scale * float(rng.standard_normal())


def cycle_train(rhythm: Rhythm, duration_s: float, rng_period, rng_depth) -> CycleTrain:
    """Build the cycles covering [0, duration_s] (one draw per cycle from each generator)."""
    eps = _ar1(rng_period, rhythm.variability_correlation)
    deltas = _ar1(rng_depth, rhythm.variability_correlation)
    premature = list(rhythm.premature_at_s)
    pauses = [tuple(float(v) for v in p) for p in rhythm.pauses_s]
    segments = []  # (start [s], length [s], is pause, is premature, cycles completed before)
    depth = [1.0 + rhythm.depth_variability * float(np.clip(next(deltas), -_CLIP, _CLIP))]
    t, k, compensate = 0.0, 0, False
    while t <= duration_s:
        if pauses and t >= pauses[0][0]:
            start, end = pauses.pop(0)
            segments.append((t, end - start, True, False, k))
            t += end - start
            continue
        nominal = 2.0 * math.pi / float(rhythm.rate(np.array([t]))[0])
        factor = 1.0 + rhythm.period_variability * float(np.clip(next(eps), -_CLIP, _CLIP))
        is_premature = False
        if compensate:
            factor, compensate = 2.0 - rhythm.prematurity, False
        elif premature and t >= premature[0]:
            while premature and t >= premature[0]:
                premature.pop(0)
            factor, compensate, is_premature = rhythm.prematurity, True, True
        segments.append((t, factor * nominal, False, is_premature, k))
        depth.append(1.0 + rhythm.depth_variability * float(np.clip(next(deltas), -_CLIP, _CLIP)))
        t += factor * nominal
        k += 1
    starts, lengths, pause_flags, premature_flags, index = zip(*segments, strict=True)
    return CycleTrain(
        starts_s=np.array(starts, dtype=float),
        lengths_s=np.array(lengths, dtype=float),
        is_pause=np.array(pause_flags, dtype=bool),
        premature=np.array(premature_flags, dtype=bool),
        cycle_index=np.array(index, dtype=np.int64),
        depth=np.array(depth),
    )


@dataclass(frozen=True)
class RhythmTrack:
    """A rhythm sampled at times t: phase [rad], instantaneous rate [rad/s], depth [-] or None."""

    phase: np.ndarray
    rate: np.ndarray
    depth: np.ndarray | None
    cycles: CycleTrain | None


def track(rhythm: Rhythm, t: np.ndarray, duration_s: float, rng_period, rng_depth) -> RhythmTrack:
    """Phase, rate and depth of ``rhythm`` at times ``t`` [s] in [0, duration_s]."""
    if not rhythm.has_cycles:
        return RhythmTrack(rhythm.phase(t), rhythm.rate(t), None, None)
    train = cycle_train(rhythm, duration_s, rng_period, rng_depth)
    seg = np.clip(np.searchsorted(train.starts_s, t, side='right') - 1, 0, train.starts_s.size - 1)
    u = np.clip((t - train.starts_s[seg]) / train.lengths_s[seg], 0.0, 1.0)
    pause = train.is_pause[seg]
    u = np.where(pause, 0.0, u)
    k = train.cycle_index[seg]
    b = rhythm.sharpness
    phase = 2.0 * math.pi * (k + u) + b * np.sin(2.0 * math.pi * u)
    rate = np.where(pause, 0.0, 2.0 * math.pi / train.lengths_s[seg])
    smooth = u * u * (3.0 - 2.0 * u)
    depth = train.depth[k] + (train.depth[np.minimum(k + 1, train.depth.size - 1)] - train.depth[k]) * smooth
    return RhythmTrack(phase, rate, depth if rhythm.depth_variability else None, train)
