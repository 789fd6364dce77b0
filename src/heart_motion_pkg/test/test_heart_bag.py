"""Heart bag I/O: byte-for-byte round trip, bundled bags, every bad input, data import and the CLI."""

from __future__ import annotations

import math
from pathlib import Path
import re

import numpy as np
import pytest
from rosbags.rosbag2 import Writer
from rosbags.rosbag2.enums import StoragePlugin
import scipy.io

from heart_motion_pkg.heart_bag import (
    HeartBagError,
    HeartRecording,
    read_heart_bag,
    typestore,
    write_heart_bag,
)
from heart_motion_pkg.heart_bag_tool import (
    HeartImportError,
    bag_info,
    generate_bag,
    import_series,
    import_to_bag,
    main,
)

WORKSPACE = Path(__file__).resolve().parents[3]
BAGS = WORKSPACE / 'bags'
SCENARIOS = WORKSPACE / 'config' / 'scenarios'


def small_recording(n=50, seed=0) -> HeartRecording:
    rng = np.random.default_rng(seed)
    stamps = np.arange(n, dtype=np.int64) * 3_891_051 + 17
    truth = rng.normal(0, 5e-3, (n, 3))
    return HeartRecording(
        stamps,
        truth + rng.normal(0, 1e-4, (n, 3)),
        truth,
        np.column_stack([np.full(n, 2.1), np.full(n, 12.6)]),
        metadata={'source': 'test', 'provenance': 'small_recording()'},
    )


def test_round_trip_is_byte_for_byte(tmp_path):
    """write -> read -> write (same bag name, other directory): identical .mcap and metadata.yaml."""
    rec = small_recording()
    first = write_heart_bag(tmp_path / 'a' / 'heart', rec)
    back = read_heart_bag(first)
    np.testing.assert_array_equal(back.stamps_ns, rec.stamps_ns)
    np.testing.assert_array_equal(back.positions, rec.positions)
    np.testing.assert_array_equal(back.truth_positions, rec.truth_positions)
    np.testing.assert_array_equal(back.truth_frequencies, rec.truth_frequencies)
    assert back.metadata == rec.metadata and back.dropped_non_finite == 0
    second = write_heart_bag(tmp_path / 'b' / 'heart', back)
    for name in ('heart.mcap', 'metadata.yaml'):
        assert (first / name).read_bytes() == (second / name).read_bytes(), name


def test_bundled_bags_are_reproducible_from_their_scenarios(tmp_path):
    for name, duration_s in (('benchmark_heart', 30.0), ('short_heart', 8.0)):
        bundled = BAGS / name
        regenerated = generate_bag(SCENARIOS / f'{name}.yaml', tmp_path / name)
        assert (bundled / f'{name}.mcap').read_bytes() == (tmp_path / name / f'{name}.mcap').read_bytes()
        assert sum(f.stat().st_size for f in bundled.iterdir()) < 5_000_000
        rec = read_heart_bag(bundled)
        assert rec.duration_s == duration_s and rec.sample_rate_hz == 257.0
        assert rec.truth_positions is not None and rec.truth_frequencies is not None
        assert rec.metadata['scenario'] == name and rec.metadata['source'] == 'synthesized'
        np.testing.assert_array_equal(rec.positions, regenerated.positions)


def test_bag_info_summarizes():
    text = bag_info(BAGS / 'short_heart')
    assert 'samples: 2057' in text and '257.000 Hz' in text and 'scenario: short_heart' in text


# -- bad bags ---------------------------------------------------------------------------------
def raw_bag(path: Path, topics: dict, stamps_ns, values, log_times_ns=None) -> Path:
    """A bag written with rosbags directly: {topic: msgtype}, one message per stamp and topic
    (log time = header stamp unless ``log_times_ns`` is given)."""
    ts = typestore()
    T = ts.types
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {
            topic: writer.add_connection(topic, msgtype, typestore=ts) for topic, msgtype in topics.items()
        }
        log_times = stamps_ns if log_times_ns is None else log_times_ns
        for stamp, v, log_time in zip(stamps_ns, values, log_times, strict=True):
            sec, nsec = divmod(int(stamp), 1_000_000_000)
            header = T['std_msgs/msg/Header'](
                stamp=T['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec), frame_id='base_link'
            )
            for topic, msgtype in topics.items():
                if msgtype == 'geometry_msgs/msg/PointStamped':
                    msg = T[msgtype](
                        header=header, point=T['geometry_msgs/msg/Point'](x=v[0], y=v[1], z=v[2])
                    )
                else:
                    msg = T[msgtype](
                        header=header, vector=T['geometry_msgs/msg/Vector3'](x=v[0], y=v[1], z=v[2])
                    )
                writer.write(conns[topic], int(log_time), ts.serialize_cdr(msg, msgtype))
    return path


POINT = 'geometry_msgs/msg/PointStamped'
VECTOR = 'geometry_msgs/msg/Vector3Stamped'


def test_missing_bag(tmp_path):
    with pytest.raises(HeartBagError, match=r'no_such_bag.*no such bag directory'):
        read_heart_bag(tmp_path / 'no_such_bag')
    (tmp_path / 'empty_dir').mkdir()
    with pytest.raises(HeartBagError, match=r'empty_dir.*cannot open bag'):
        read_heart_bag(tmp_path / 'empty_dir')
    (tmp_path / 'a_file').write_text('x')
    with pytest.raises(HeartBagError, match=r'a_file.*not a rosbag2 directory'):
        read_heart_bag(tmp_path / 'a_file')


@pytest.mark.parametrize('damage', ['truncated', 'garbage', 'empty'])
def test_truncated_or_corrupt_mcap(tmp_path, damage):
    bag = write_heart_bag(tmp_path / 'bag', small_recording())
    mcap = bag / 'bag.mcap'
    data = mcap.read_bytes()
    if damage == 'truncated':
        mcap.write_bytes(data[: len(data) * 2 // 3])
    elif damage == 'garbage':
        rng = np.random.default_rng(3)
        mid = bytearray(data)
        mid[200:1200] = rng.integers(0, 256, 1000, dtype=np.uint8).tobytes()
        mcap.write_bytes(bytes(mid))
    else:
        mcap.write_bytes(b'')
    with pytest.raises(HeartBagError, match=re.escape(str(bag))):
        read_heart_bag(bag)


def test_topic_missing_and_wrong_type(tmp_path):
    stamps = np.arange(5) * 1000
    values = np.zeros((5, 3))
    other = raw_bag(tmp_path / 'other', {'/other/poi': POINT}, stamps, values)
    with pytest.raises(
        HeartBagError, match=r"topic '/heart/poi' not in the bag \(topics: \['/other/poi'\]\)"
    ):
        read_heart_bag(other)
    wrong = raw_bag(tmp_path / 'wrong', {'/heart/poi': VECTOR}, stamps, values)
    with pytest.raises(HeartBagError, match="'/heart/poi' has type 'geometry_msgs/msg/Vector3Stamped'"):
        read_heart_bag(wrong)
    # A custom topic name is honoured.
    assert len(read_heart_bag(other, topic='/other/poi')) == 5


def test_non_finite_samples_are_dropped_and_counted(tmp_path):
    stamps = np.arange(10) * 1_000_000
    values = np.arange(30, dtype=float).reshape(10, 3) * 1e-3
    values[2, 1] = math.nan
    values[7, 0] = math.inf
    bag = raw_bag(tmp_path / 'nan', {'/heart/poi': POINT}, stamps, values)
    rec = read_heart_bag(bag)
    assert rec.dropped_non_finite == 2 and len(rec) == 8
    np.testing.assert_array_equal(rec.stamps_ns, np.delete(stamps, [2, 7]))
    np.testing.assert_array_equal(rec.positions, np.delete(values, [2, 7], axis=0))
    all_nan = raw_bag(tmp_path / 'all_nan', {'/heart/poi': POINT}, stamps[:2], np.full((2, 3), math.nan))
    with pytest.raises(HeartBagError, match='no finite sample'):
        read_heart_bag(all_nan)


@pytest.mark.parametrize('stamps', [[0, 10, 10, 30], [0, 20, 10, 30]])
def test_non_monotonic_stamps(tmp_path, stamps):
    """Header stamps that repeat or go back (log times, e.g. receive times, still increasing)."""
    bag = raw_bag(
        tmp_path / 'nonmono', {'/heart/poi': POINT}, stamps, np.zeros((4, 3)), log_times_ns=[1, 2, 3, 4]
    )
    with pytest.raises(HeartBagError, match="'/heart/poi' stamps not strictly increasing at message 2"):
        read_heart_bag(bag)


def test_truth_topic_not_matching_the_samples(tmp_path):
    bag = raw_bag(tmp_path / 'bag', {'/heart/poi': POINT}, [0, 10, 20], np.zeros((3, 3)))
    # Re-write with a truth topic of other stamps.
    ts = typestore()
    bag2 = tmp_path / 'bag2'
    with Writer(bag2, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        a = writer.add_connection('/heart/poi', POINT, typestore=ts)
        b = writer.add_connection('/heart/poi_truth', POINT, typestore=ts)
        T = ts.types
        for conn, stamps in ((a, [0, 10, 20]), (b, [0, 10])):
            for s in stamps:
                header = T['std_msgs/msg/Header'](
                    stamp=T['builtin_interfaces/msg/Time'](sec=0, nanosec=s), frame_id='base_link'
                )
                msg = T[POINT](header=header, point=T['geometry_msgs/msg/Point'](x=0.0, y=0.0, z=0.0))
                writer.write(conn, s, ts.serialize_cdr(msg, POINT))
    assert len(read_heart_bag(bag)) == 3
    with pytest.raises(HeartBagError, match="'/heart/poi_truth' stamps do not match"):
        read_heart_bag(bag2)


def test_writer_refuses_bad_recordings(tmp_path):
    rec = small_recording()
    rec.positions[3, 0] = math.nan
    with pytest.raises(HeartBagError, match='NaN'):
        write_heart_bag(tmp_path / 'x', rec)
    rec = small_recording()
    rec.stamps_ns[5] = rec.stamps_ns[4]
    with pytest.raises(HeartBagError, match='not strictly increasing at sample 5'):
        write_heart_bag(tmp_path / 'y', rec)
    write_heart_bag(tmp_path / 'z', small_recording())
    with pytest.raises(HeartBagError, match='exists already'):
        write_heart_bag(tmp_path / 'z', small_recording())


# -- import -----------------------------------------------------------------------------------
def motion(n=600, rate=200.0):
    t = np.arange(n) / rate
    return t, np.column_stack([4 * np.sin(2.1 * t), 7 * np.sin(12.6 * t), 2 * np.cos(2.1 * t)])  # mm


def test_import_csv_with_time_column_in_mm(tmp_path):
    t, p_mm = motion()
    csv = tmp_path / 'poi.csv'
    rows = ['time,x,y,z'] + [
        ','.join(repr(float(v)) for v in (a, *row)) for a, row in zip(t + 100.0, p_mm, strict=True)
    ]
    csv.write_text('\n'.join(rows) + '\n')
    rec = import_to_bag(csv, tmp_path / 'bag', units='mm')
    back = read_heart_bag(tmp_path / 'bag')
    np.testing.assert_array_equal(back.stamps_ns, np.round((t + 100.0 - 100.0) * 1e9).astype(np.int64))
    np.testing.assert_allclose(back.positions, p_mm * 1e-3, rtol=0, atol=1e-15)
    assert rec.metadata['source'] == 'imported' and back.metadata['original_file'] == 'poi.csv'
    assert back.truth_positions is None and abs(back.sample_rate_hz - 200.0) < 1e-6


def test_import_csv_without_header_given_rate_and_nan_rows(tmp_path):
    _, p = motion(100)
    p = p * 1e-3
    p[10, 2] = math.nan
    csv = tmp_path / 'plain.csv'
    csv.write_text('\n'.join(' '.join(repr(float(v)) for v in row) for row in p))
    rec = import_series(csv, rate_hz=257.0)
    assert rec.dropped_non_finite == 1 and len(rec) == 99
    # Row 10 is dropped; the stamps keep their sample times (index 10 is now row 11).
    assert rec.stamps_ns[1] == 3_891_051 and rec.stamps_ns[10] == round(11 * 1e9 / 257)


def test_import_csv_named_columns_and_time_units(tmp_path):
    t, p = motion(50)
    csv = tmp_path / 'cols.csv'
    lines = ['ms;px;py;pz;extra'] + [
        ';'.join(repr(float(v)) for v in (a * 1000, *row)) + ';1' for a, row in zip(t, p, strict=True)
    ]
    csv.write_text('\n'.join(lines))
    rec = import_series(csv, units='mm', time_column='ms', time_units='ms', columns='px,py,pz')
    np.testing.assert_allclose(rec.positions, p * 1e-3, rtol=0, atol=1e-15)
    assert rec.stamps_ns[1] == 5_000_000


def test_import_mat(tmp_path):
    t, p = motion(300, rate=100.0)
    scipy.io.savemat(tmp_path / 'poi.mat', {'t': t[:, None], 'poi': p.T})  # (3, n) also accepted
    rec = import_series(tmp_path / 'poi.mat', units='mm')
    np.testing.assert_allclose(rec.positions, p * 1e-3, rtol=0, atol=1e-15)
    assert abs(rec.sample_rate_hz - 100.0) < 1e-6
    scipy.io.savemat(tmp_path / 'xyz.mat', {'x': p[:, 0], 'y': p[:, 1], 'z': p[:, 2]})
    rec = import_series(tmp_path / 'xyz.mat', rate_hz=100.0, units='mm')
    np.testing.assert_allclose(rec.positions, p * 1e-3, rtol=0, atol=1e-15)


@pytest.mark.parametrize(
    ('content', 'kwargs', 'message'),
    [
        ('t,x,y,z\n0,1,2,3\n0.1,1,2,3\n0.05,1,2,3\n', {}, 'not strictly increasing at row 2'),
        ('t,x,y,z\n0,1,2,3\n0.1,1,2,3\n', {'rate_hz': 100.0}, 'pass only one'),
        ('1,2,3\n4,5,6\n', {}, 'no time column'),
        ('t,x,y\n0,1,2\n1,1,2\n', {}, '2 position columns'),
        ('t,x,y,z\n0,1,2,3\n1,1,two,3\n', {}, 'row 3 holds a non-numeric value'),
        ('t,x,y,z\n0,1,2,3\n1,1,2\n', {}, 'row 3 has 3 columns'),
        ('t,x,y,z\n0,1,2,3\n', {'time_column': 'when'}, "--time-column 'when'"),
        ('1,2,3\n4,5,6\n', {'rate_hz': -3.0}, '--rate'),
        ('1,2,3\n4,5,6\n', {'rate_hz': 10.0, 'units': 'cm'}, '--units'),
    ],
)
def test_import_bad_inputs_name_the_problem(tmp_path, content, kwargs, message):
    csv = tmp_path / 'bad.csv'
    csv.write_text(content)
    with pytest.raises(HeartImportError, match=message):
        import_series(csv, **kwargs)


def test_import_bad_files(tmp_path):
    with pytest.raises(HeartImportError, match=r'missing\.csv: no such file'):
        import_series(tmp_path / 'missing.csv', rate_hz=10.0)
    (tmp_path / 'data.xlsx').write_text('x')
    with pytest.raises(HeartImportError, match='unknown file type'):
        import_series(tmp_path / 'data.xlsx', rate_hz=10.0)
    (tmp_path / 'broken.mat').write_bytes(b'not a mat file at all' * 10)
    with pytest.raises(HeartImportError, match=r'broken\.mat'):
        import_series(tmp_path / 'broken.mat', rate_hz=10.0)
    scipy.io.savemat(tmp_path / 'two.mat', {'a': np.zeros((10, 3)), 'b': np.ones((10, 3))})
    with pytest.raises(HeartImportError, match='--variable'):
        import_series(tmp_path / 'two.mat', rate_hz=10.0)


def test_cli_generate_import_info_and_errors(tmp_path, capsys):
    assert main(['generate', str(SCENARIOS / 'short_heart.yaml'), str(tmp_path / 'gen')]) == 0
    assert main(['info', str(tmp_path / 'gen')]) == 0
    assert 'samples: 2057' in capsys.readouterr().out
    csv = tmp_path / 'in.csv'
    csv.write_text('x,y,z\n1,2,3\n2,3,4\n3,4,5\n')
    assert main(['import', str(csv), str(tmp_path / 'imp'), '--units', 'mm', '--rate', '50']) == 0
    assert len(read_heart_bag(tmp_path / 'imp')) == 3
    assert main(['info', str(tmp_path / 'nope')]) == 1
    assert 'nope' in capsys.readouterr().err
    bad = tmp_path / 'bad.yaml'
    bad.write_text(
        (SCENARIOS / 'short_heart.yaml').read_text().replace('noise_std_m: 1.0e-4', 'noise_std_m: -1.0')
    )
    assert main(['generate', str(bad), str(tmp_path / 'bad_bag')]) == 1
    assert 'noise_std_m' in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        main(['import', str(csv)])
    assert exc.value.code == 2
