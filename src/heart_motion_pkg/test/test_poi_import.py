"""Import of recorded multi-point data as it is: the phantom's (12, N) .mat layout, either time
axis, CSV with several points, centring on the rest position, the rate never assumed, and every
bad input named. Fixtures are small slices written to tmp_path, from the copy in bags/sources."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from heart_motion_pkg.heart_bag import read_heart_bag
from heart_motion_pkg.heart_bag_tool import import_to_bag, main
from heart_motion_pkg.poi_import import HeartImportError, import_series

BAGS = Path(__file__).resolve().parents[3] / 'bags'


@pytest.fixture(scope='module')
def measures() -> np.ndarray:
    """The first 60 samples of the bundled phantom recording (12 rows: x, y, z of 4 points, mm)."""
    data = scipy.io.loadmat(BAGS / 'sources' / 'measuresPhantom.mat')['measures']
    assert data.shape == (12, 750)
    return np.array(data[:, :60])


def mat(tmp_path, name, **variables) -> Path:
    path = tmp_path / name
    scipy.io.savemat(path, variables)
    return path


def expected_point(measures, p):
    xyz = measures[3 * p : 3 * p + 3].T * 1e-3
    return xyz - xyz.mean(axis=0), xyz.mean(axis=0)


def test_phantom_layout_rows_are_points_columns_are_time(tmp_path, measures):
    path = mat(tmp_path, 'phantom.mat', measures=measures)
    rec = import_series(path, units='mm', rate_hz=25.0, point=2)
    centred, mean = expected_point(measures, 2)
    np.testing.assert_allclose(rec.positions, centred, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(rec.stamps_ns, np.round(np.arange(60) * 1e9 / 25).astype(np.int64))
    md = rec.metadata
    assert md['point'] == '2' and md['points_in_file'] == '4' and md['sample_rate_hz'] == '25.0'
    assert 'time along the columns (60 samples, one per column)' in md['layout']
    assert 'the 12 rows are 3 coordinates x 4 point(s) (60 is a multiple of 3 too, but longer' in md['layout']
    assert md['centring'].startswith('mean: subtracted the mean position') and 'auto' in md['centring']
    np.testing.assert_allclose(eval(md['rest_offset_m']), mean, rtol=1e-15)
    assert md['provenance'] == 'heart_bag_tool import phantom.mat --point 2 --rate 25.0 --units mm'
    # The same array saved the other way round (one row per sample) gives the same point.
    flipped = import_series(
        mat(tmp_path, 'flipped.mat', measures=measures.T), units='mm', rate_hz=25.0, point=2
    )
    np.testing.assert_array_equal(flipped.positions, rec.positions)
    assert 'time along the rows (60 samples, one per row)' in flipped.metadata['layout']


def test_time_axis_override_and_bag_round_trip(tmp_path, measures):
    path = mat(tmp_path, 'phantom.mat', measures=measures)
    with pytest.raises(
        HeartImportError, match=r'phantom\.mat: --point 25 is out of range: the file holds 20 point'
    ):
        import_series(path, units='mm', rate_hz=25.0, point=25, time_axis='rows')
    rec = import_series(path, units='mm', rate_hz=25.0, point=1, time_axis='rows', centre='none')
    np.testing.assert_allclose(rec.positions, measures[:, 3:6] * 1e-3, rtol=0, atol=1e-15)
    assert 'as --time-axis rows says' in rec.metadata['layout'] and 'rest_offset_m' not in rec.metadata
    import_to_bag(path, tmp_path / 'bag', units='mm', rate_hz=25.0, point=3, description='phantom slice')
    back = read_heart_bag(tmp_path / 'bag')
    np.testing.assert_allclose(back.positions, expected_point(measures, 3)[0], rtol=0, atol=1e-15)
    assert back.metadata['description'] == 'phantom slice' and back.metadata['point'] == '3'
    assert back.truth_positions is None and back.truth_frequencies is None


def test_multi_point_csv_with_header_and_as_exported_matrix(tmp_path, measures):
    t = np.arange(60) * 0.04
    header = 't,' + ','.join(f'{a}{p}' for p in range(4) for a in 'xyz')
    rows = [','.join(repr(float(v)) for v in (t[j], *measures[:, j])) for j in range(60)]
    csv = tmp_path / 'points.csv'
    csv.write_text('\n'.join([header, *rows]) + '\n')
    rec = import_series(csv, units='mm', point=1)
    np.testing.assert_allclose(rec.positions, expected_point(measures, 1)[0], rtol=0, atol=1e-15)
    assert rec.metadata['layout'].startswith('columns x1, y1, z1 of 4 point(s)')
    assert rec.stamps_ns[1] == 40_000_000
    with pytest.raises(HeartImportError, match=r'points\.csv: holds 4 points .*choose one with --point'):
        import_series(csv, units='mm')
    with pytest.raises(
        HeartImportError, match=r'--point 7 is out of range: the file holds points \[0, 1, 2, 3\]'
    ):
        import_series(csv, units='mm', point=7)
    # writematrix(measures): 12 rows x 60 columns, no header, no time: the rate must be given.
    plain = tmp_path / 'matrix.csv'
    plain.write_text('\n'.join(','.join(repr(float(v)) for v in row) for row in measures))
    with pytest.raises(
        HeartImportError, match=r'matrix\.csv: no time column found and no --rate given.*never assumed'
    ):
        import_series(plain, units='mm', point=0)
    rec = import_series(plain, units='mm', point=0, rate_hz=30.0)
    np.testing.assert_allclose(rec.positions, expected_point(measures, 0)[0], rtol=0, atol=1e-15)
    assert 'time along the columns' in rec.metadata['layout']


def test_centring_auto_keeps_relative_data_and_is_recorded(tmp_path):
    t = np.arange(200) / 100.0
    p = np.column_stack([3 * np.sin(7 * t) + 1.0, 5 * np.cos(7 * t), np.sin(1.3 * t)])  # mm, near 0
    path = mat(tmp_path, 'rel.mat', poi=p)
    rec = import_series(path, units='mm', rate_hz=100.0)
    np.testing.assert_allclose(rec.positions, p * 1e-3, rtol=0, atol=1e-15)
    assert rec.metadata['centring'].startswith('none') and 'rest_offset_m' not in rec.metadata
    forced = import_series(path, units='mm', rate_hz=100.0, centre='mean')
    np.testing.assert_allclose(forced.positions.mean(axis=0), 0.0, atol=1e-18)
    assert 'requested' in forced.metadata['centring']


def test_nan_samples_are_dropped_counted_and_named(tmp_path, measures):
    data = measures.copy()
    data[7, 5] = math.nan  # point 2, y, sample 5
    data[0, 9] = math.nan  # point 0 only: point 2 keeps sample 9
    rec = import_series(mat(tmp_path, 'nan.mat', measures=data), units='mm', rate_hz=25.0, point=2)
    assert rec.dropped_non_finite == 1 and len(rec) == 59
    assert rec.metadata['dropped_non_finite'] == '1 sample(s) with NaN/inf, first at row 5'
    assert rec.stamps_ns[5] == round(6 * 1e9 / 25)  # the stamps keep their sample times
    data[6:9, 1:] = math.nan
    with pytest.raises(HeartImportError, match=r'nan\.mat: fewer than two finite samples \(59 of 60'):
        import_series(mat(tmp_path, 'nan.mat', measures=data), units='mm', rate_hz=25.0, point=2)


@pytest.mark.parametrize(
    ('variables', 'kwargs', 'message'),
    [
        (
            {'measures': np.zeros((12, 60))},
            {'variable': 'poi'},
            r"no numeric variable 'poi' \(variables: \['measures'\]\)",
        ),
        ({'measures': np.zeros((12, 60))}, {}, r'holds 4 points; choose one with --point 0\.\.3'),
        (
            {'measures': np.zeros((12, 60))},
            {'point': 4},
            r'--point 4 is out of range: the file holds 4 point\(s\), 0\.\.3',
        ),
        ({'measures': np.zeros((10, 7))}, {}, r'shape \(10, 7\): neither axis holds x, y, z per point'),
        ({'measures': np.zeros((12, 5))}, {}, r'shape \(12, 5\).*only 5 samples of 4 points; ambiguous'),
        (
            {'measures': np.zeros((12, 60))},
            {'point': 0, 'rate_hz': None},
            r'no time column found and no --rate',
        ),
        (
            {'measures': np.zeros((12, 60)), 't': np.arange(59.0)},
            {'point': 0, 'rate_hz': None},
            'time variable has 59 entries',
        ),
        ({'measures': np.zeros((12, 60))}, {'point': -1}, r'--point must be a point index >= 0'),
        (
            {'measures': np.zeros((12, 60))},
            {'point': 0, 'time_axis': 'diagonal'},
            r'--time-axis must be one of',
        ),
        ({'measures': np.zeros((12, 60))}, {'point': 0, 'centre': 'median'}, r'--centre must be one of'),
    ],
)
def test_bad_mat_inputs_name_the_file_and_the_problem(tmp_path, variables, kwargs, message):
    path = mat(tmp_path, 'bad.mat', **variables)
    kwargs = {'rate_hz': 25.0, **kwargs}
    with pytest.raises(HeartImportError, match=message) as exc:
        import_series(path, **kwargs)
    if 'must be' not in message:
        assert 'bad.mat' in str(exc.value)


@pytest.mark.parametrize(
    ('content', 'kwargs', 'message'),
    [
        ('t,x0,y0,z0,x1,y1\n0,1,2,3,4,5\n1,1,2,3,4,5\n', {}, r"point columns incomplete, missing \['z1'\]"),
        (
            't,x0,y0,z0\n0,1,2,3\n0.1,1,2,3\n0.1,1,2,3\n',
            {},
            r'not strictly increasing at row 2 \(line 4 of the file\) \(0\.1 then 0\.1 s\)',  # floats, not np.float64(...)
        ),
        ('t,x0,y0,z0\n0,1,2,3\nnan,1,2,3\n', {}, 'time column holds NaN or infinite values'),
        ('t,a,b,c,d,e\n0,1,2,3,4,5\n', {}, '5 position columns found'),
        (
            't,a,b,c,d,e,f\n0,1,2,3,4,5,6\n1,1,2,3,4,5,6\n',
            {},
            r'holds 2 points; choose one with --point 0\.\.1',
        ),
    ],
)
def test_bad_multi_point_csv_names_the_problem(tmp_path, content, kwargs, message):
    csv = tmp_path / 'bad.csv'
    csv.write_text(content)
    with pytest.raises(HeartImportError, match=message) as exc:
        import_series(csv, **kwargs)
    assert 'bad.csv' in str(exc.value)


def test_cli_says_which_axis_is_time_and_what_was_centred(tmp_path, measures, capsys):
    path = mat(tmp_path, 'phantom.mat', measures=measures)
    out = tmp_path / 'bag'
    assert main(['import', str(path), str(out), '--units', 'mm', '--point', '0', '--rate', '25']) == 0
    text = capsys.readouterr().out
    assert 'layout: variable' in text and 'time along the columns' in text and 'point 0' in text
    assert 'centring: mean: subtracted the mean position' in text
    assert main(['import', str(path), str(tmp_path / 'other'), '--units', 'mm', '--point', '0']) == 1
    err = capsys.readouterr().err
    assert 'phantom.mat' in err and 'no --rate' in err
