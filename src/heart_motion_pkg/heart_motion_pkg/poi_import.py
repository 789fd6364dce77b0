"""Import a user's POI series (CSV or MATLAB .mat, one or several tracked points) as a recording.

Layouts accepted, one point chosen with ``point`` (``--point P``) when the file holds several:

- CSV with a header: a time column (t/time/... or ``--time-column``) and x,y,z, or several points
  as x0,y0,z0,x1,y1,z1,... (also x_0 ...), or ``--columns X,Y,Z``; one row per sample.
- CSV without a header, or a .mat array: a 2-D table whose coordinate axis holds 3 values per
  point (x, y, z of point p at 3p, 3p+1, 3p+2) and whose other axis is time. The time axis is
  found from the shape (``time_axis='auto'``): the coordinate axis is the one whose length is a
  multiple of 3 and not longer than the other; if both qualify, the shorter (fewer coordinates than
  samples). ``time_axis='rows'`` (one sample per row) or ``'columns'`` (one per column) overrides
  it. What was chosen, and why, is recorded in the metadata (``layout``) and printed by the CLI.
- .mat with variables x, y, z (vectors), or ``--variable NAME``; a time vector t/time/... or
  ``--time-column NAME``.

The sample rate comes from the time column, or from ``rate_hz`` (``--rate``); it is never
assumed. Positions are scaled to metres. Heart bags hold positions relative to the POI's rest
position (``heart_source`` adds ``rest_position``): ``centre='mean'`` subtracts the mean
position, ``'none'`` keeps the file's values, ``'auto'`` (default) subtracts the mean only if it
lies farther than ``ABSOLUTE_OFFSET_M`` from the origin (absolute tracker coordinates; heart
motion about its rest position is a few millimetres). The subtracted offset is recorded
(``rest_offset_m``). Rows with NaN/inf positions are dropped and counted.
"""

from __future__ import annotations

import math
from pathlib import Path
import re

import numpy as np

from .core.synthesizer import sample_stamps_ns
from .heart_bag import HeartRecording

UNIT_SCALE = {'m': 1.0, 'mm': 1e-3}
TIME_SCALE_NS = {'s': 1e9, 'ms': 1e6, 'us': 1e3, 'ns': 1.0}
TIME_AXES = ('auto', 'rows', 'columns')
CENTRING = ('auto', 'mean', 'none')
#: 'auto' centring: a mean position farther than this from the origin is absolute [m].
ABSOLUTE_OFFSET_M = 0.02
_TIME_NAMES = ('t', 'time', 'time_s', 'timestamp', 'stamp', 't_s')
_POINT_COLUMN = re.compile(r'^([xyz])_?(\d+)$')


class HeartImportError(ValueError):
    """A user data file that cannot be imported; the message names the file and what is wrong."""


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
    """(names or None, data (n, k) float, file line number of each data row)."""
    try:
        raw = path.read_text().splitlines()
    except OSError as exc:
        raise HeartImportError(f'{path}: cannot read ({exc.strerror or exc})') from None
    except UnicodeDecodeError:
        raise HeartImportError(f'{path}: not a text (CSV) file') from None
    lines = [(i, ln.strip()) for i, ln in enumerate(raw, start=1)]
    lines = [(i, ln) for i, ln in lines if ln and not ln.startswith('#')]
    if not lines:
        raise HeartImportError(f'{path}: no data rows')
    sep = ',' if ',' in lines[0][1] else (';' if ';' in lines[0][1] else None)

    def split(line):
        return [c.strip() for c in (line.split(sep) if sep else line.split())]

    first = split(lines[0][1])
    names = None
    if not all(_is_number(c) for c in first):
        names = first
        lines = lines[1:]
    rows = []
    for number, line in lines:
        cells = split(line)
        if len(cells) != len(first):
            raise HeartImportError(f'{path}: row {number} has {len(cells)} columns, expected {len(first)}')
        try:
            rows.append([float(c) if c.lower() not in ('nan', '') else math.nan for c in cells])
        except ValueError:
            raise HeartImportError(f'{path}: row {number} holds a non-numeric value: {line!r}') from None
    if not rows:
        raise HeartImportError(f'{path}: no data rows')
    return names, np.array(rows, dtype=float), [number for number, _ in lines]


def _orient(table: np.ndarray, path: Path, what: str, time_axis: str) -> tuple[np.ndarray, str]:
    """(samples x coordinates array, sentence saying which axis is time and why)."""
    if table.ndim != 2:
        raise HeartImportError(f'{path}: {what} must be a 2-D array, got shape {table.shape}')
    rows, cols = table.shape
    if time_axis == 'rows':
        coords_in_rows, why = False, 'as --time-axis rows says'
    elif time_axis == 'columns':
        coords_in_rows, why = True, 'as --time-axis columns says'
    else:
        rows3, cols3 = rows % 3 == 0, cols % 3 == 0
        if rows3 and cols3 and rows == cols:
            coords_in_rows, why = False, 'square array: assumed one sample per row (else pass --time-axis)'
        elif rows3 and (not cols3 or rows < cols):
            coords_in_rows = True
            why = f'the {rows} rows are 3 coordinates x {rows // 3} point(s)' + (
                f' ({cols} is a multiple of 3 too, but longer: time)'
                if cols3
                else f' ({cols} is not a multiple of 3)'
            )
        elif cols3:
            coords_in_rows = False
            why = f'the {cols} columns are 3 coordinates x {cols // 3} point(s)' + (
                f' ({rows} is a multiple of 3 too, but longer: time)'
                if rows3
                else f' ({rows} is not a multiple of 3)'
            )
        else:
            raise HeartImportError(
                f'{path}: {what} has shape {table.shape}: neither axis holds x, y, z per point (a length '
                'that is a multiple of 3); pass --columns/--time-column or --time-axis rows|columns'
            )
        n_coords, n_samples = (rows, cols) if coords_in_rows else (cols, rows)
        if n_coords > 3 and n_coords > n_samples:
            raise HeartImportError(
                f'{path}: {what} has shape {table.shape}: {why}, which leaves only {n_samples} samples of '
                f'{n_coords // 3} points; ambiguous, pass --time-axis rows|columns'
            )
    samples = table.T if coords_in_rows else table
    if samples.shape[1] % 3:
        raise HeartImportError(
            f'{path}: {what} has shape {table.shape}: {samples.shape[1]} coordinates per sample is not '
            '3 per point (x, y, z)'
        )
    layout = (
        f'{what} {table.shape}: time along the {"columns" if coords_in_rows else "rows"} '
        f'({samples.shape[0]} samples, one per {"column" if coords_in_rows else "row"}), '
        f'{samples.shape[1] // 3} point(s) x (x, y, z) along the {"rows" if coords_in_rows else "columns"}: {why}'
    )
    return samples, layout


def _select_point(samples: np.ndarray, point: int | None, path: Path, unit: str) -> tuple[np.ndarray, int]:
    """The (n, 3) positions of one point of an (n, 3k) array and the number of points k."""
    k = samples.shape[1] // 3
    if point is None:
        if k == 1:
            return samples, 1
        ptp = [
            np.linalg.norm(
                np.nanmax(samples[:, 3 * p : 3 * p + 3], 0) - np.nanmin(samples[:, 3 * p : 3 * p + 3], 0)
            )
            for p in range(k)
        ]
        listing = ', '.join(f'{p}: {v:.3g} {unit}' for p, v in enumerate(ptp))
        raise HeartImportError(
            f'{path}: holds {k} points; choose one with --point 0..{k - 1} '
            f'(3-D peak-to-peak per point, file units: {listing})'
        )
    if not 0 <= point < k:
        raise HeartImportError(
            f'{path}: --point {point} is out of range: the file holds {k} point(s), 0..{k - 1}'
        )
    return samples[:, 3 * point : 3 * point + 3], k


def _read_mat(path: Path, variable: str | None, time_column: str | None, time_axis: str):
    """(samples (n, 3k), times (n,) or None, layout sentence) from a MATLAB .mat (v4 - v7.2)."""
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
        times = next((arrays[n].reshape(-1).astype(float) for n in _TIME_NAMES if n in arrays), None)
    if variable is not None:
        name = variable
    elif all(k in arrays for k in ('x', 'y', 'z')):
        samples = np.column_stack([arrays[k].reshape(-1) for k in ('x', 'y', 'z')]).astype(float)
        return samples, times, f'variables x, y, z ({samples.shape[0]} samples)'
    else:
        candidates = [
            k
            for k, v in arrays.items()
            if v.ndim == 2 and min(v.shape) >= 3 and (v.shape[0] % 3 == 0 or v.shape[1] % 3 == 0)
        ]
        if not candidates:  # one table that fits no layout: let _orient say why
            candidates = [k for k, v in arrays.items() if v.ndim == 2 and min(v.shape) > 1]
        if len(candidates) != 1:
            raise HeartImportError(
                f'{path}: cannot tell which variable holds the positions (candidates: {candidates}); '
                'pass --variable NAME'
            )
        name = candidates[0]
    samples, layout = _orient(take(name).astype(float), path, f'variable {name!r}', time_axis)
    if times is not None and times.shape[0] != samples.shape[0]:
        raise HeartImportError(
            f'{path}: time variable has {times.shape[0]} entries, positions {samples.shape[0]}'
        )
    return samples, times, layout


def _read_table(path: Path, time_column, columns, time_axis: str, point: int | None):
    """(samples (n, 3k) or (n, 3) if a point was picked by name, times or None, lines, layout, point used)."""
    names, table, lines = _read_csv(path)
    n_cols = table.shape[1]
    t_index = None
    if time_column is not None:
        t_index = _column_index(time_column, names, n_cols, path, '--time-column')
    elif names is not None:
        lowered = [n.lower() for n in names]
        t_index = next((lowered.index(n) for n in _TIME_NAMES if n in lowered), None)
    times = None if t_index is None else table[:, t_index]
    lowered = [n.strip().lower() for n in names] if names is not None else None
    if columns is not None:
        specs = [c for c in columns.split(',') if c.strip()]
        if len(specs) != 3:
            raise HeartImportError(f'--columns must name three columns X,Y,Z, got {columns!r}')
        index = [_column_index(c, names, n_cols, path, '--columns entry') for c in specs]
        return table[:, index], times, lines, f'columns {specs} (--columns)', None
    if lowered is not None and all(k in lowered for k in ('x', 'y', 'z')):
        return table[:, [lowered.index(k) for k in ('x', 'y', 'z')]], times, lines, 'columns x, y, z', None
    if lowered is not None:
        numbered = {}
        for i, n in enumerate(lowered):
            m = _POINT_COLUMN.match(n)
            if m:
                numbered[(m.group(1), int(m.group(2)))] = i
        points = sorted({p for _, p in numbered})
        if points:
            missing = [f'{a}{p}' for p in points for a in 'xyz' if (a, p) not in numbered]
            if missing:
                raise HeartImportError(f'{path}: point columns incomplete, missing {missing}')
            if point is None and len(points) > 1:
                raise HeartImportError(
                    f'{path}: holds {len(points)} points (columns x<P>,y<P>,z<P> for P in {points}); '
                    'choose one with --point P'
                )
            chosen = points[0] if point is None else point
            if chosen not in points:
                raise HeartImportError(
                    f'{path}: --point {point} is out of range: the file holds points {points}'
                )
            index = [numbered[(a, chosen)] for a in 'xyz']
            layout = f'columns x{chosen}, y{chosen}, z{chosen} of {len(points)} point(s), one sample per row'
            return table[:, index], times, lines, layout, chosen
    if names is None and t_index is None:
        samples, layout = _orient(table, path, 'table', time_axis)
        return samples, None, lines if samples.shape[0] == len(lines) else None, layout, None
    index = [i for i in range(n_cols) if i != t_index]
    if len(index) % 3:
        raise HeartImportError(
            f'{path}: {len(index)} position columns found (need 3, or 3 per point); pass '
            '--columns X,Y,Z and/or --time-column'
        )
    return table[:, index], times, lines, f'{len(index)} position columns, one sample per row', None


def _stamps_from_times(times, time_units: str, lines, path: Path) -> np.ndarray:
    bad = np.flatnonzero(~np.isfinite(times))
    if bad.size:
        raise HeartImportError(
            f'{path}: the time column holds NaN or infinite values (first at row {int(bad[0])})'
        )
    stamps = np.round((times - times[0]) * TIME_SCALE_NS[time_units]).astype(np.int64)
    bad = np.flatnonzero(np.diff(stamps) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        where = f' (line {lines[i]} of the file)' if lines is not None else ''
        raise HeartImportError(
            f'{path}: time is not strictly increasing at row {i}{where} '
            f'({float(times[i - 1])!r} then {float(times[i])!r} {time_units})'
        )
    return stamps


def _centre(positions: np.ndarray, centre: str) -> tuple[np.ndarray, np.ndarray | None, str]:
    """(centred positions [m], subtracted offset [m] or None, what was done)."""
    mean = np.nanmean(positions, axis=0)
    distance = float(np.linalg.norm(mean))
    if centre == 'none' or (centre == 'auto' and distance <= ABSOLUTE_OFFSET_M):
        why = ' (auto: mean within 20 mm of the origin, taken as relative)' if centre == 'auto' else ''
        return positions, None, f'none: positions as in the file{why}'
    why = (
        f'auto: mean position {distance * 1e3:.1f} mm from the origin > {ABSOLUTE_OFFSET_M * 1e3:.0f} mm, absolute coordinates'
        if centre == 'auto'
        else 'requested'
    )
    offset_mm = ', '.join(f'{v * 1e3:.4f}' for v in mean)
    return (
        positions - mean,
        mean,
        f'mean: subtracted the mean position [{offset_mm}] mm as the rest position ({why})',
    )


def import_series(
    path,
    units: str = 'm',
    rate_hz: float | None = None,
    time_column: str | None = None,
    time_units: str = 's',
    columns: str | None = None,
    variable: str | None = None,
    point: int | None = None,
    time_axis: str = 'auto',
    centre: str = 'auto',
    description: str = '',
) -> HeartRecording:
    """Turn a user's POI series (CSV or .mat) into a ``HeartRecording`` (no truth); module docstring.

    Stamps come from the time column (shifted to start at 0, in ``time_units``) or from
    ``rate_hz`` (stamp_j = round(j * 1e9 / rate)).
    """
    path = Path(path)
    if units not in UNIT_SCALE:
        raise HeartImportError(f'--units must be one of {sorted(UNIT_SCALE)}, got {units!r}')
    if time_units not in TIME_SCALE_NS:
        raise HeartImportError(f'--time-units must be one of {sorted(TIME_SCALE_NS)}, got {time_units!r}')
    if time_axis not in TIME_AXES:
        raise HeartImportError(f'--time-axis must be one of {list(TIME_AXES)}, got {time_axis!r}')
    if centre not in CENTRING:
        raise HeartImportError(f'--centre must be one of {list(CENTRING)}, got {centre!r}')
    if rate_hz is not None and not (math.isfinite(rate_hz) and rate_hz > 0):
        raise HeartImportError(f'--rate must be a positive number of Hz, got {rate_hz!r}')
    if point is not None and (isinstance(point, bool) or not isinstance(point, int) or point < 0):
        raise HeartImportError(f'--point must be a point index >= 0, got {point!r}')
    if not path.is_file():
        raise HeartImportError(f'{path}: no such file')
    suffix = path.suffix.lower()
    lines = None
    if suffix == '.mat':
        samples, times, layout = _read_mat(path, variable, time_column, time_axis)
        named_point = None
    elif suffix in ('.csv', '.txt', '.tsv'):
        samples, times, lines, layout, named_point = _read_table(path, time_column, columns, time_axis, point)
    else:
        raise HeartImportError(f'{path}: unknown file type {suffix!r} (expected .csv or .mat)')
    if named_point is None:
        positions, n_points = _select_point(samples, point, path, units)
        chosen = 0 if point is None else point
    else:
        positions, n_points, chosen = samples, None, named_point
    if times is not None and rate_hz is not None:
        raise HeartImportError(f'{path}: has a time column and --rate was given; pass only one')
    if times is None and rate_hz is None:
        raise HeartImportError(
            f'{path}: no time column found and no --rate given: the sample rate is not in the file '
            '(it is never assumed); pass --time-column or --rate HZ'
        )
    positions = positions * UNIT_SCALE[units]
    if times is not None:
        stamps = _stamps_from_times(times, time_units, lines, path)
    else:
        stamps = sample_stamps_ns(positions.shape[0], float(rate_hz))
    finite = np.all(np.isfinite(positions), axis=1)
    dropped = int(np.count_nonzero(~finite))
    if np.count_nonzero(finite) < 2:
        raise HeartImportError(
            f'{path}: fewer than two finite samples ({dropped} of {finite.size} hold NaN/inf)'
        )
    positions, offset, centring = _centre(positions[finite], centre)
    metadata = {
        'source': 'imported',
        'original_file': path.name,
        'units': units,
        'sample_rate_hz': repr(float(rate_hz)) if rate_hz else 'from time column',
        'layout': layout,
        'point': str(chosen),
        'centring': centring,
        'provenance': ' '.join(
            [f'heart_bag_tool import {path.name}']
            + [
                f'--{flag} {value}'
                for flag, value, default in (
                    ('variable', variable, None),
                    ('time-column', time_column, None),
                    ('time-units', time_units, 's'),
                    ('columns', columns, None),
                    ('time-axis', time_axis, 'auto'),
                    ('point', point, None),
                    ('rate', rate_hz, None),
                    ('units', units, 'm'),
                    ('centre', centre, 'auto'),
                )
                if value != default
            ]
        ),
    }
    if n_points is not None:
        metadata['points_in_file'] = str(n_points)
    if offset is not None:
        metadata['rest_offset_m'] = '[' + ', '.join(repr(float(v)) for v in offset) + ']'
    if dropped:
        rows = np.flatnonzero(~finite)
        metadata['dropped_non_finite'] = f'{dropped} sample(s) with NaN/inf, first at row {int(rows[0])}'
    if description:
        metadata['description'] = description
    rec = HeartRecording(stamps[finite], positions, metadata=metadata)
    rec.dropped_non_finite = dropped
    return rec
