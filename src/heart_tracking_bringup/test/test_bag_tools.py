"""cardiac bag info from the MCAP summary: the same text rosbags' metadata gives, clear errors."""

from pathlib import Path

import pytest
from rosbags.rosbag2 import Reader

from heart_tracking_bringup import cardiac
from heart_tracking_bringup.bag_tools import bag_info, read_summary

WORKSPACE = Path(__file__).resolve().parents[3]
SHORT = WORKSPACE / 'bags' / 'short_heart'


def test_summary_agrees_with_the_rosbag2_metadata():
    info = read_summary(SHORT)
    with Reader(SHORT) as reader:
        assert info.message_count == reader.message_count
        assert info.start_ns == reader.start_time
        assert info.last_ns + 1 == reader.end_time
        expected = sorted((c.topic, c.msgcount, c.msgtype) for c in reader.connections)
    assert sorted((c.topic, c.message_count, c.msgtype) for c in info.channels) == expected


def test_bag_info_text():
    assert bag_info(SHORT).splitlines() == [
        f'bag:       {SHORT}',
        'messages:  6171',
        'duration:  8.000 s',
        'start:     0.000000000 s',
        'end:       8.000000001 s',
        'topics:',
        '  /heart/frequencies_truth      2057  geometry_msgs/msg/Vector3Stamped',
        '  /heart/poi                    2057  geometry_msgs/msg/PointStamped',
        '  /heart/poi_truth              2057  geometry_msgs/msg/PointStamped',
    ]


def test_bag_info_reads_a_single_mcap_file(capsys):
    assert cardiac.main(['bag', 'info', str(SHORT / 'short_heart.mcap')]) == 0
    assert 'messages:  6171' in capsys.readouterr().out


def _truncated(tmp_path):
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'metadata.yaml').write_bytes((SHORT / 'metadata.yaml').read_bytes())
    (bag / 'short_heart.mcap').write_bytes((SHORT / 'short_heart.mcap').read_bytes()[:5000])
    return bag, 'is not a readable MCAP file'


def _not_mcap(tmp_path):
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'data.mcap').write_text('not an mcap file, just text\n' * 10)
    return bag, 'is not a readable MCAP file'


def _no_mcap(tmp_path):
    (tmp_path / 'bag').mkdir()
    return tmp_path / 'bag', 'holds no .mcap file'


def _missing(tmp_path):
    return tmp_path / 'nothing_here', 'does not exist'


@pytest.mark.parametrize('make_bag', [_missing, _no_mcap, _truncated, _not_mcap])
def test_bad_bag_is_a_clear_bad_input_error(tmp_path, capsys, make_bag):
    bag, text = make_bag(tmp_path)
    assert cardiac.main(['bag', 'info', str(bag)]) == 2
    err = capsys.readouterr().err
    assert err.startswith('cardiac bag info: error: ') and text in err and 'Traceback' not in err


@pytest.mark.parametrize(
    ('make_bag', 'text'),
    [
        (_missing, 'no run bag (expected a bag directory'),
        (_truncated, 'cannot read bag (ReaderError'),
        (lambda tmp_path: (SHORT, ''), 'not a run bag: 0 /joint_states message(s) (it holds /heart/'),
    ],
    ids=['missing', 'truncated', 'heart_bag'],
)
def test_report_of_a_bad_or_wrong_bag_is_a_clear_bad_input_error(tmp_path, capsys, make_bag, text):
    bag, _ = make_bag(tmp_path)
    assert cardiac.main(['report', str(bag), '--out', str(tmp_path / 'report')]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f'cardiac report: error: {bag}') and text in err and 'Traceback' not in err


def test_faults_refuse_a_bad_bag_or_a_run_that_ends_before_the_faults_without_running(tmp_path, capsys):
    out = tmp_path / 'out'
    assert (
        cardiac.main(['faults', '--fault', 'dropout', '--bag', str(tmp_path / 'nothing'), '--out', str(out)])
        == 2
    )
    assert f'cardiac faults: error: {tmp_path / "nothing"}: no such bag directory' in capsys.readouterr().err
    assert cardiac.main(['faults', '--fault', 'dropout', '--duration', '1', '--out', str(out)]) == 2
    err = capsys.readouterr().err
    assert 'cardiac faults: error: --duration 1 s: the faults strike at 1.5 s of the run' in err
    assert not out.exists()  # nothing started
