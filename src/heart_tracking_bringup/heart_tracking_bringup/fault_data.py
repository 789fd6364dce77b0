"""Heart-data faults: a heart bag transformed into a new (temporary) heart bag.

``write_fault_bag(source_bag, fault, out_bag)`` reads ``source_bag`` with
``heart_motion_pkg.heart_bag.read_heart_bag``, applies the array transformation of
``core.data_faults`` named by ``DataFault.kind`` to the measured samples (and, except for an
outlier, to the truth), and writes the result with ``write_heart_bag`` (provenance in the bag's
``heart.fault`` custom data). Kinds (times in seconds from the first sample):

* ``dropout``: no samples in [at_s, at_s + length_s);
* ``outlier``: one sample at at_s displaced by ``magnitude_m`` along (1, 1, 1)/sqrt(3);
* ``rate_step``: the recording plays ``factor`` times faster from at_s on (every rate x factor);
* ``ectopic``: the bag's synthesis scenario (``scenario``) re-synthesized with a premature beat
  (the synthesizer's ``premature_at_s``) at at_s; ``source_bag`` is not read;
* ``resample``: the sensor at ``rate_hz`` (linear interpolation of the samples and the truth);
* ``ends_early``: the recording ends at at_s.

A NaN burst cannot travel in a heart bag (the bag reader drops non-finite samples, which makes it
a dropout): it is injected on the wire by ``fault_relay`` (``fault_campaign``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from heart_motion_pkg.heart_bag import HeartRecording, read_heart_bag, write_heart_bag

from .core import data_faults

DATA_FAULTS = ('dropout', 'outlier', 'rate_step', 'ectopic', 'resample', 'ends_early')


@dataclass(frozen=True)
class DataFault:
    """One transformation of a heart recording (module docstring)."""

    kind: str
    at_s: float = 1.5
    length_s: float = 0.5
    magnitude_m: float = 0.010
    factor: float = 1.3
    rate_hz: float = 25.0
    scenario: str = ''

    @property
    def sensor_only(self) -> bool:
        """The heart moved as recorded; only the sensor's view of it is faulty."""
        return self.kind in ('dropout', 'outlier', 'resample', 'ends_early')

    def __post_init__(self) -> None:
        if self.kind not in DATA_FAULTS:
            raise ValueError(f'DataFault.kind must be one of {DATA_FAULTS}, got {self.kind!r}')


def _rows(rec: HeartRecording, keep: np.ndarray) -> HeartRecording:
    return replace(
        rec,
        stamps_ns=rec.stamps_ns[keep],
        positions=rec.positions[keep],
        truth_positions=None if rec.truth_positions is None else rec.truth_positions[keep],
        truth_frequencies=None if rec.truth_frequencies is None else rec.truth_frequencies[keep],
    )


def _at(
    rec: HeartRecording, stamps_ns: np.ndarray, source_ns: np.ndarray, rate_factor: float
) -> HeartRecording:
    """Samples stamped ``stamps_ns`` showing the recording at ``source_ns`` (interpolated)."""

    def interp(values):
        return None if values is None else data_faults.interpolate_rows(rec.stamps_ns, values, source_ns)

    freqs = interp(rec.truth_frequencies)
    return replace(
        rec,
        stamps_ns=stamps_ns,
        positions=interp(rec.positions),
        truth_positions=interp(rec.truth_positions),
        truth_frequencies=None if freqs is None else freqs * rate_factor,
    )


def apply_fault(rec: HeartRecording, fault: DataFault) -> HeartRecording:
    """The recording as the faulty sensor would have delivered it (module docstring)."""
    stamps = rec.stamps_ns
    if fault.kind == 'dropout':
        return _rows(rec, data_faults.dropout_keep(stamps, fault.at_s, fault.length_s))
    if fault.kind == 'ends_early':
        return _rows(rec, data_faults.truncate_keep(stamps, fault.at_s))
    if fault.kind == 'outlier':
        direction = np.ones(3) / np.sqrt(3.0)
        positions, _ = data_faults.add_outlier(
            stamps, rec.positions, fault.at_s, fault.magnitude_m * direction
        )
        return replace(rec, positions=positions)
    if fault.kind == 'resample':
        new = data_faults.resample_stamps(stamps, fault.rate_hz)
        return _at(rec, new, new, 1.0)
    if fault.kind == 'rate_step':
        source = data_faults.rate_step_source_ns(stamps, fault.at_s, fault.factor)
        out = _at(rec, stamps[: len(source)], source, 1.0)
        if out.truth_frequencies is not None:
            after = data_faults.relative_s(out.stamps_ns) >= fault.at_s
            out.truth_frequencies[after] *= fault.factor
        return out
    raise ValueError(f'apply_fault: {fault.kind!r} is not an array transformation')


def ectopic_recording(fault: DataFault) -> HeartRecording:
    """``fault.scenario`` synthesized with a premature beat at ``fault.at_s``."""
    from heart_motion_pkg.heart_bag_tool import recording_from_scenario
    from heart_motion_pkg.scenario_file import load_scenario

    scenario = load_scenario(fault.scenario)
    cardiac = replace(scenario.cardiac, premature_at_s=(fault.at_s,))
    return recording_from_scenario(replace(scenario, cardiac=cardiac))


def write_fault_bag(source_bag: str | Path, faults: Sequence[DataFault], out_bag: str | Path) -> Path:
    """Write ``source_bag`` with ``faults`` applied in order at ``out_bag`` (must not exist); an
    ``ectopic`` fault, which re-synthesizes the recording, must come first."""
    if any(f.kind == 'ectopic' for f in faults[1:]):
        raise ValueError('write_fault_bag: an ectopic fault (re-synthesis) must be the first')
    first = faults[0] if faults else None
    rec = (
        ectopic_recording(first)
        if first is not None and first.kind == 'ectopic'
        else read_heart_bag(source_bag)
    )
    for fault in faults:
        rec = rec if fault.kind == 'ectopic' else apply_fault(rec, fault)
    rec.metadata = {**rec.metadata, 'fault': '; '.join(repr(f) for f in faults)}
    return write_heart_bag(out_bag, rec)
