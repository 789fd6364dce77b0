"""Synthesizer: stamps, seeded reproducibility, drift as integrated phase, harmonic content, noise,
the bundled scenarios' properties and the validation of impossible scenarios."""

from __future__ import annotations

import copy
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from heart_motion_pkg.core.rhythm import Rhythm
from heart_motion_pkg.core.synthesizer import (
    HeartScenario,
    sample_stamps_ns,
    scenario_from_dict,
    synthesize,
)
from heart_motion_pkg.scenario_file import load_scenario
from tracking_common_pkg.core import step_stamp_ns

SCENARIOS = Path(__file__).resolve().parents[3] / 'config' / 'scenarios'


def base_dict() -> dict:
    return yaml.safe_load((SCENARIOS / 'short_heart.yaml').read_text())


def test_stamps_follow_the_lockstep_rounding_rule():
    for fs in (257.0, 1024.0, 333.3):
        stamps = sample_stamps_ns(5000, fs)
        assert stamps.dtype == np.int64
        assert [int(s) for s in stamps[::97]] == [step_stamp_ns(j, fs) for j in range(0, 5000, 97)]


def test_benchmark_scenario_has_the_issue_properties():
    sc = load_scenario(SCENARIOS / 'benchmark_heart.yaml')
    m = synthesize(sc)
    assert sc.sample_rate_hz == 257.0
    assert m.stamps_ns[0] == 0 and m.stamps_ns[-1] == 30_000_000_000  # exactly 30 s
    assert len(m.stamps_ns) == 30 * 257 + 1
    ptp_mm = np.ptp(m.truth_positions, axis=0) * 1e3
    assert 10.0 <= ptp_mm.max() <= 16.0, ptp_mm
    noise = m.positions - m.truth_positions
    # 0.1 mm white noise: sample std of 23133 draws within 2 % (about 4 standard errors).
    assert abs(noise.std() / 1e-4 - 1.0) < 0.02
    assert abs(noise.mean()) < 4 * 1e-4 / math.sqrt(noise.size)
    lag1 = np.mean(noise[1:] * noise[:-1]) / noise.var()
    assert abs(lag1) < 0.03  # white
    # Rates drift around the paper's values.
    assert abs(m.frequencies[:, 0].mean() - 2.146) < 0.06 and np.ptp(m.frequencies[:, 0]) > 0.05
    assert abs(m.frequencies[:, 1].mean() - 12.591) < 0.04 and np.ptp(m.frequencies[:, 1]) > 0.03


def test_seeded_and_short_heart_is_a_prefix_of_the_benchmark():
    long = synthesize(load_scenario(SCENARIOS / 'benchmark_heart.yaml'))
    again = synthesize(load_scenario(SCENARIOS / 'benchmark_heart.yaml'))
    np.testing.assert_array_equal(long.positions, again.positions)
    short = synthesize(load_scenario(SCENARIOS / 'short_heart.yaml'))
    n = len(short.stamps_ns)
    assert short.stamps_ns[-1] == 8_000_000_000
    np.testing.assert_array_equal(short.truth_positions, long.truth_positions[:n])
    np.testing.assert_array_equal(short.positions, long.positions[:n])
    other = scenario_from_dict(base_dict() | {'scenario': base_dict()['scenario'] | {'seed': 7}})
    assert not np.allclose(synthesize(other).positions, short.positions)


def test_phase_is_the_exact_integral_of_the_drifting_rate():
    drift = Rhythm(2.0, 0.3, 7.0, 0.4)
    t = np.linspace(0.0, 20.0, 2001)
    h = 1e-5
    np.testing.assert_allclose(
        (drift.phase(t + h) - drift.phase(t - h)) / (2 * h), drift.rate(t), rtol=0, atol=1e-8
    )
    assert drift.phase(np.array([0.0]))[0] == 0.0
    # Integral by the trapezoidal rule on a fine grid.
    fine = np.linspace(0.0, 20.0, 200001)
    trap = np.concatenate(
        [[0.0], np.cumsum(0.5 * (drift.rate(fine[1:]) + drift.rate(fine[:-1])) * np.diff(fine))]
    )
    np.testing.assert_allclose(drift.phase(fine)[::1000], trap[::1000], rtol=0, atol=1e-7)


def test_every_specified_harmonic_is_present_with_its_amplitude():
    """Without drift and noise, least squares at each term's frequency recovers its amplitude."""
    d = base_dict()
    s = d['scenario']
    s['noise_std_m'] = 0.0
    s['respiratory']['drift_amplitude_rad_s'] = 0.0
    s['cardiac']['drift_amplitude_rad_s'] = 0.0
    sc = scenario_from_dict(d)
    m = synthesize(sc)
    t = m.stamps_ns * 1e-9
    w_r, w_c = sc.respiratory.rate_rad_s, sc.cardiac.rate_rad_s
    freqs = (
        [i * w_r for i in range(1, len(sc.respiratory_amplitudes_m) + 1)]
        + [j * w_c for j in range(1, len(sc.cardiac_amplitudes_m) + 1)]
        + [k * w_c - w_r for k in range(1, len(sc.coupled_minus_amplitudes_m) + 1)]
        + [k * w_c + w_r for k in range(1, len(sc.coupled_plus_amplitudes_m) + 1)]
    )
    amps = np.array(
        sc.respiratory_amplitudes_m
        + sc.cardiac_amplitudes_m
        + sc.coupled_minus_amplitudes_m
        + sc.coupled_plus_amplitudes_m
    )
    A = np.column_stack([np.sin(np.outer(t, freqs)), np.cos(np.outer(t, freqs))])
    coeffs, *_ = np.linalg.lstsq(A, m.truth_positions, rcond=None)
    k = len(freqs)
    recovered = np.hypot(coeffs[:k], coeffs[k:])
    np.testing.assert_allclose(recovered, amps, rtol=0, atol=1e-12)
    # "Beyond any fitted model": more harmonics than the estimator's default orders (4, 6, 2).
    assert len(sc.respiratory_amplitudes_m) > 4 and len(sc.cardiac_amplitudes_m) > 6
    assert len(sc.coupled_plus_amplitudes_m) > 2


def _mutate(path: list, value):
    d = base_dict()
    node = d['scenario']
    for key in path[:-1]:
        node = node[key]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return d


@pytest.mark.parametrize(
    ('path', 'value', 'message'),
    [
        (['sample_rate_hz'], -5.0, 'sample_rate_hz'),
        (['duration_s'], 0.0, 'duration_s'),
        (['noise_std_m'], -1e-4, 'noise_std_m'),
        (['noise_std_m'], float('nan'), 'noise_std_m'),
        (['seed'], -1, 'seed'),
        (['respiratory', 'rate_rad_s'], 0.0, 'respiratory.rate_rad_s'),
        (['cardiac', 'drift_amplitude_rad_s'], 20.0, 'cardiac.drift_amplitude_rad_s'),
        (['cardiac', 'drift_period_s'], 0.0, 'cardiac.drift_period_s'),
        (['sample_rate_hz'], 30.0, 'Nyquist'),
        (['respiratory', 'amplitudes_m'], [[1e-3, 2e-3]], 'three amplitudes'),
        (['cardiac', 'amplitudes_m'], [[1e-3, -2e-3, 0.0]], '>= 0 m'),
        (['cardiac', 'amplitudes_m'], [['a', 0.0, 0.0]], 'numbers'),
        (['cardiac', 'amplitudes_m'], [], 'at least one row'),
        (['duration_s'], KeyError, 'duration_s is missing'),
        (['respiratory', 'amplitudes_m'], KeyError, 'respiratory.amplitudes_m is missing'),
        (['heart_rate'], 1.0, 'unknown keys'),
        (['respiratory', 'rate_hz'], 1.0, 'rate_hz'),
    ],
)
def test_impossible_scenarios_are_rejected_naming_the_field(path, value, message):
    with pytest.raises(ValueError, match=message):
        scenario_from_dict(_mutate(path, value), 'bad.yaml')


def test_scenario_file_errors_name_the_file(tmp_path):
    with pytest.raises(ValueError, match=r'missing\.yaml'):
        load_scenario(tmp_path / 'missing.yaml')
    bad = tmp_path / 'broken.yaml'
    bad.write_text('scenario: [unclosed')
    with pytest.raises(ValueError, match=r'broken\.yaml.*YAML'):
        load_scenario(bad)
    wrong = tmp_path / 'wrong.yaml'
    wrong.write_text(yaml.safe_dump(_mutate(['sample_rate_hz'], -1.0)))
    with pytest.raises(ValueError, match=r'wrong\.yaml.*sample_rate_hz'):
        load_scenario(wrong)


def test_dataclass_is_frozen_and_validated_once():
    sc = scenario_from_dict(base_dict())
    assert isinstance(sc, HeartScenario)
    with pytest.raises(AttributeError):
        sc.duration_s = 3.0  # type: ignore[misc]
    assert copy.deepcopy(sc) == sc
    # validated when built (__post_init__), whatever builds it: the offending field is named
    with pytest.raises(ValueError, match='duration_s must be > 0 s'):
        dataclasses.replace(sc, duration_s=-1.0)
