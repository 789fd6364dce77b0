"""``heart_bag_tool``: make and inspect heart bags.

    heart_bag_tool generate <scenario.yaml> <out_bag>
    heart_bag_tool import <file.csv|file.mat> <out_bag> [--units mm|m] [--rate HZ]
                          [--time-column NAME|INDEX] [--time-units s|ms|us|ns]
                          [--columns X,Y,Z] [--variable NAME]
    heart_bag_tool info <bag>

The same operations are plain functions (``generate_bag``, ``import_series``, ``import_to_bag``,
``bag_info``) for the bringup CLI. Exit status: 0 on success, 1 on bad input (message on
stderr naming the file and what is wrong), 2 on bad usage.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys

import numpy as np

from .core.synthesizer import HeartScenario, sample_stamps_ns, synthesize
from .heart_bag import HeartBagError, HeartRecording, read_heart_bag, write_heart_bag
from .scenario_file import load_scenario

UNIT_SCALE = {'m': 1.0, 'mm': 1e-3}
TIME_SCALE_NS = {'s': 1e9, 'ms': 1e6, 'us': 1e3, 'ns': 1.0}
_TIME_NAMES = ('t', 'time', 'time_s', 'timestamp', 'stamp', 't_s')


class HeartImportError(ValueError):
    """A user data file that cannot be imported; the message names the file and what is wrong."""


def recording_from_scenario(scenario: HeartScenario) -> HeartRecording:
    """Synthesize ``scenario`` into a recording with truth and provenance metadata."""
    motion = synthesize(scenario)
    metadata = {
        'source': 'synthesized',
        'scenario': scenario.name,
        'seed': str(scenario.seed),
        'sample_rate_hz': repr(float(scenario.sample_rate_hz)),
        'duration_s': repr(float(scenario.duration_s)),
        'description': scenario.description,
        'provenance': f'heart_bag_tool generate {Path(scenario.source_path).name or scenario.name}',
    }
    return HeartRecording(
        motion.stamps_ns, motion.positions, motion.truth_positions, motion.frequencies, metadata=metadata
    )


def generate_bag(scenario_path, out_bag) -> HeartRecording:
    """Synthesize the scenario file and write it as a heart bag at ``out_bag``."""
    recording = recording_from_scenario(load_scenario(scenario_path))
    write_heart_bag(out_bag, recording)
    return recording


# -- import -----------------------------------------------------------------------------------
def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _column_index(spec, names: list[str] | None, n_cols: int, path: Path, what: str) -> int:
    spec = str(spec).strip()
    if names is not None:
        lowered = [n.strip().lower() for n in names]
        if spec.lower() in lowered:
            return lowered.index(spec.lower())
    if spec.lstrip('-').isdigit():
        index = int(spec)
        if 0 <= index < n_cols:
            return index
    raise HeartImportError(
        f'{path}: {what} {spec!r} is neither a column name ({names}) nor an index in 0..{n_cols - 1}'
    )


def _read_csv(path: Path):
    """(names or None, data (n, k) float) of a comma/semicolon/whitespace separated table."""
    try:
        lines = [ln.strip() for ln in path.read_text().splitlines()]
    except OSError as exc:
        raise HeartImportError(f'{path}: cannot read ({exc.strerror or exc})') from None
    except UnicodeDecodeError:
        raise HeartImportError(f'{path}: not a text (CSV) file') from None
    lines = [ln for ln in lines if ln and not ln.startswith('#')]
    if not lines:
        raise HeartImportError(f'{path}: no data rows')
    sep = ',' if ',' in lines[0] else (';' if ';' in lines[0] else None)

    def split(line):
        return [c.strip() for c in (line.split(sep) if sep else line.split())]

    first = split(lines[0])
    names = None
    if not all(_is_number(c) for c in first):
        names = first
        lines = lines[1:]
    rows = []
    for number, line in enumerate(lines, start=2 if names else 1):
        cells = split(line)
        if len(cells) != len(first):
            raise HeartImportError(f'{path}: row {number} has {len(cells)} columns, expected {len(first)}')
        try:
            rows.append([float(c) if c.lower() not in ('nan', '') else math.nan for c in cells])
        except ValueError:
            raise HeartImportError(f'{path}: row {number} holds a non-numeric value: {line!r}') from None
    if not rows:
        raise HeartImportError(f'{path}: no data rows')
    return names, np.array(rows, dtype=float)


def _read_mat(path: Path, variable: str | None, time_column: str | None):
    """(positions (n, 3), times (n,) or None) from a MATLAB .mat (v4 - v7.2)."""
    from scipy.io import loadmat

    try:
        data = loadmat(str(path))
    except NotImplementedError:
        raise HeartImportError(f'{path}: MATLAB v7.3 (HDF5) files are not supported; save with -v7') from None
    except Exception as exc:  # scipy raises ValueError/TypeError/... on damaged files
        raise HeartImportError(f'{path}: not a readable MATLAB file ({type(exc).__name__}: {exc})') from None
    arrays = {
        k: np.asarray(v)
        for k, v in data.items()
        if not k.startswith('__') and isinstance(v, np.ndarray) and v.dtype.kind in 'fiu'
    }

    def take(name: str) -> np.ndarray:
        if name not in arrays:
            raise HeartImportError(f'{path}: no numeric variable {name!r} (variables: {sorted(arrays)})')
        return arrays[name]

    times = None
    if time_column is not None:
        times = take(time_column).reshape(-1).astype(float)
    else:
        for name in _TIME_NAMES:
            if name in arrays:
                times = arrays[name].reshape(-1).astype(float)
                break
    if variable is not None:
        positions = take(variable).astype(float)
    elif all(k in arrays for k in ('x', 'y', 'z')):
        positions = np.column_stack([arrays[k].reshape(-1) for k in ('x', 'y', 'z')]).astype(float)
    else:
        candidates = [k for k, v in arrays.items() if v.ndim == 2 and 3 in v.shape and v.size > 3]
        if len(candidates) != 1:
            raise HeartImportError(
                f'{path}: cannot tell which variable holds the (n, 3) positions '
                f'(candidates: {candidates}); pass --variable NAME'
            )
        positions = arrays[candidates[0]].astype(float)
    if positions.ndim == 2 and positions.shape[1] != 3 and positions.shape[0] == 3:
        positions = positions.T
    if positions.ndim != 2 or positions.shape[1] != 3:
        raise HeartImportError(f'{path}: positions must be an (n, 3) array, got shape {positions.shape}')
    if times is not None and times.shape[0] != positions.shape[0]:
        raise HeartImportError(
            f'{path}: time variable has {times.shape[0]} entries, positions {positions.shape[0]}'
        )
    return positions, times


def import_series(
    path,
    units: str = 'm',
    rate_hz: float | None = None,
    time_column: str | None = None,
    time_units: str = 's',
    columns: str | None = None,
    variable: str | None = None,
) -> HeartRecording:
    """Turn a user's POI series (CSV or .mat) into a ``HeartRecording`` (no truth).

    Positions are scaled by ``units`` ('m' or 'mm') to metres. Stamps come from the time column
    (``time_column`` or a column/variable named t/time/...; in ``time_units``), shifted to start
    at 0, or from ``rate_hz`` (stamp_j = round(j * 1e9 / rate)). Rows with NaN/inf are dropped and
    counted (``dropped_non_finite``).
    """
    path = Path(path)
    if units not in UNIT_SCALE:
        raise HeartImportError(f'--units must be one of {sorted(UNIT_SCALE)}, got {units!r}')
    if time_units not in TIME_SCALE_NS:
        raise HeartImportError(f'--time-units must be one of {sorted(TIME_SCALE_NS)}, got {time_units!r}')
    if rate_hz is not None and not (math.isfinite(rate_hz) and rate_hz > 0):
        raise HeartImportError(f'--rate must be a positive number of Hz, got {rate_hz!r}')
    if not path.is_file():
        raise HeartImportError(f'{path}: no such file')
    suffix = path.suffix.lower()
    if suffix == '.mat':
        positions, times = _read_mat(path, variable, time_column)
    elif suffix in ('.csv', '.txt', '.tsv'):
        names, table = _read_csv(path)
        n_cols = table.shape[1]
        t_index = None
        if time_column is not None:
            t_index = _column_index(time_column, names, n_cols, path, '--time-column')
        elif names is not None:
            lowered = [n.lower() for n in names]
            t_index = next((lowered.index(n) for n in _TIME_NAMES if n in lowered), None)
        if columns is not None:
            specs = [c for c in columns.split(',') if c.strip()]
            if len(specs) != 3:
                raise HeartImportError(f'--columns must name three columns X,Y,Z, got {columns!r}')
            p_index = [_column_index(c, names, n_cols, path, '--columns entry') for c in specs]
        elif names is not None and all(k in [n.lower() for n in names] for k in ('x', 'y', 'z')):
            lowered = [n.lower() for n in names]
            p_index = [lowered.index(k) for k in ('x', 'y', 'z')]
        else:
            p_index = [i for i in range(n_cols) if i != t_index]
            if len(p_index) != 3:
                raise HeartImportError(
                    f'{path}: {len(p_index)} position columns found (need 3); pass '
                    '--columns X,Y,Z and/or --time-column'
                )
        positions = table[:, p_index]
        times = None if t_index is None else table[:, t_index]
    else:
        raise HeartImportError(f'{path}: unknown file type {suffix!r} (expected .csv or .mat)')
    if times is not None and rate_hz is not None:
        raise HeartImportError(f'{path}: has a time column and --rate was given; pass only one')
    if times is None and rate_hz is None:
        raise HeartImportError(f'{path}: no time column found; pass --time-column or --rate HZ')
    positions = positions * UNIT_SCALE[units]
    n = positions.shape[0]
    if times is not None:
        if not np.all(np.isfinite(times)):
            raise HeartImportError(f'{path}: the time column holds NaN or infinite values')
        stamps = np.round((times - times[0]) * TIME_SCALE_NS[time_units]).astype(np.int64)
        bad = np.flatnonzero(np.diff(stamps) <= 0)
        if bad.size:
            i = int(bad[0]) + 1
            raise HeartImportError(
                f'{path}: time is not strictly increasing at row {i} '
                f'({times[i - 1]!r} then {times[i]!r} {time_units})'
            )
    else:
        stamps = sample_stamps_ns(n, float(rate_hz))
    finite = np.all(np.isfinite(positions), axis=1)
    dropped = int(np.count_nonzero(~finite))
    if np.count_nonzero(finite) < 2:
        raise HeartImportError(f'{path}: fewer than two finite samples')
    rec = HeartRecording(
        stamps[finite],
        positions[finite],
        metadata={
            'source': 'imported',
            'original_file': path.name,
            'units': units,
            'sample_rate_hz': repr(float(rate_hz)) if rate_hz else 'from time column',
            'provenance': f'heart_bag_tool import {path.name}',
        },
    )
    rec.dropped_non_finite = dropped
    return rec


def import_to_bag(path, out_bag, **kwargs) -> HeartRecording:
    """``import_series`` then ``write_heart_bag``."""
    recording = import_series(path, **kwargs)
    write_heart_bag(out_bag, recording)
    return recording


def bag_info(path) -> str:
    """A human-readable summary of a heart bag."""
    rec = read_heart_bag(path)
    lines = [
        f'bag: {path}',
        f'samples: {len(rec)} on /heart/poi ({rec.dropped_non_finite} non-finite dropped)',
        f'duration: {rec.duration_s:.6f} s, mean rate {rec.sample_rate_hz:.3f} Hz',
        f'first stamp: {int(rec.stamps_ns[0])} ns, frame: {rec.frame_id}',
        'peak-to-peak [mm] x/y/z: ' + ' / '.join(f'{v:.3f}' for v in np.ptp(rec.positions, axis=0) * 1e3),
        f'truth positions: {"yes" if rec.truth_positions is not None else "no"}',
    ]
    if rec.truth_frequencies is not None:
        lo = rec.truth_frequencies.min(axis=0)
        hi = rec.truth_frequencies.max(axis=0)
        lines.append(f'truth w_r: {lo[0]:.4f} .. {hi[0]:.4f} rad/s, w_c: {lo[1]:.4f} .. {hi[1]:.4f} rad/s')
    for key, value in sorted(rec.metadata.items()):
        lines.append(f'{key}: {value}')
    return '\n'.join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='heart_bag_tool', description=__doc__.split('\n\n')[0])
    sub = parser.add_subparsers(dest='command', required=True)
    gen = sub.add_parser('generate', help='synthesize a scenario YAML into a heart bag')
    gen.add_argument('scenario')
    gen.add_argument('out_bag')
    imp = sub.add_parser('import', help='turn a CSV or MATLAB .mat POI series into a heart bag')
    imp.add_argument('input')
    imp.add_argument('out_bag')
    imp.add_argument('--units', choices=sorted(UNIT_SCALE), default='m', help='position units in the file')
    imp.add_argument('--rate', type=float, default=None, help='sample rate [Hz] if there is no time column')
    imp.add_argument('--time-column', default=None, help='time column name/index (CSV) or variable (.mat)')
    imp.add_argument('--time-units', choices=sorted(TIME_SCALE_NS), default='s')
    imp.add_argument('--columns', default=None, help='position columns X,Y,Z (names or indices)')
    imp.add_argument('--variable', default=None, help='.mat variable holding the (n, 3) positions')
    info = sub.add_parser('info', help='summarize a heart bag')
    info.add_argument('bag')
    args = parser.parse_args(argv)
    try:
        if args.command == 'generate':
            rec = generate_bag(args.scenario, args.out_bag)
            print(f'wrote {args.out_bag}: {len(rec)} samples, {rec.duration_s:.3f} s')
        elif args.command == 'import':
            rec = import_to_bag(
                args.input,
                args.out_bag,
                units=args.units,
                rate_hz=args.rate,
                time_column=args.time_column,
                time_units=args.time_units,
                columns=args.columns,
                variable=args.variable,
            )
            print(
                f'wrote {args.out_bag}: {len(rec)} samples, {rec.duration_s:.3f} s, '
                f'{rec.sample_rate_hz:.3f} Hz, {rec.dropped_non_finite} non-finite rows dropped'
            )
        else:
            print(bag_info(args.bag))
    except (HeartBagError, HeartImportError, ValueError) as exc:
        print(f'heart_bag_tool {args.command}: error: {exc}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
