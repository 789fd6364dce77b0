"""Presets, overrides and the runner's parameter files (no ROS processes)."""

import argparse
from pathlib import Path

import pytest
import yaml

from heart_tracking_bringup.experiment import (
    ExperimentError,
    gating_parameters,
    heart_bag_duration,
    load_preset,
    parse_override,
)
from heart_tracking_bringup.runner import GraphRunner

WORKSPACE = Path(__file__).resolve().parents[3]


def test_every_bundled_preset_loads():
    names = sorted(p.stem for p in (WORKSPACE / 'config' / 'experiments').glob('*.yaml'))
    assert 'benchmark' in names and 'short' in names
    for name in names:
        exp = load_preset(name)
        assert exp.bag.is_absolute() and exp.bag.exists(), (name, exp.bag)


def test_override_parsing_uses_yaml_types():
    assert parse_override('output_regulator.observer_decay_rate=40.0') == (
        'output_regulator',
        'observer_decay_rate',
        40.0,
    )
    assert parse_override('robot_sim.initial_position=[0.1, 0.0, 0.0]')[2] == [0.1, 0.0, 0.0]
    assert parse_override('output_regulator.phantom.gravity_form=paper_table')[1] == 'phantom.gravity_form'
    with pytest.raises(ExperimentError, match='unknown node'):
        parse_override('nosuchnode.x=1')
    with pytest.raises(ExperimentError, match=r'NODE\.PARAMETER=VALUE'):
        parse_override('observer_decay_rate')


def test_bad_preset_names_the_problem(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_text('experiment: {bag: bags/short_heart, controler: output_regulator}\n')
    with pytest.raises(ExperimentError, match='controler'):
        load_preset(str(bad))
    bad.write_text('experiment: {bag: bags/short_heart, control_rate: -5.0}\n')
    with pytest.raises(ExperimentError, match='control_rate'):
        load_preset(str(bad))
    with pytest.raises(ExperimentError, match='no experiment preset'):
        load_preset('no_such_preset')


def test_runner_params_file_is_node_specific_and_user_wins(tmp_path):
    """The runner's parameters go under the node's own key, in a file given after the config
    files (later wins), gating matches the graph, and --set comes last."""
    exp = load_preset('short').with_overrides(['robot_sim.duration=1.5', 'output_regulator.phantom.l1=0.2'])
    runner = GraphRunner(exp, tmp_path / 'run')
    doc = yaml.safe_load(runner.write_node_params('robot_sim', 8.0).read_text())
    params = doc['robot_sim']['ros__parameters']
    assert params['duration'] == 1.5  # user override beats the bag's duration
    assert params['min_joint_state_subscribers'] == 2 and params['min_clock_subscribers'] == 2
    assert params['min_tip_subscribers'] == 1
    ctrl = yaml.safe_load(runner.write_node_params('output_regulator', 8.0).read_text())
    assert ctrl['output_regulator']['ros__parameters']['phantom'] == {'l1': 0.2}
    assert ctrl['output_regulator']['ros__parameters']['min_command_subscribers'] == 2
    files = runner.node_params_files('output_regulator')
    assert [f.name for f in files] == ['phantom.yaml', 'output_regulator.yaml']


def test_gating_counts_the_recorder():
    gates = gating_parameters('mpc_controller')
    assert gates['heart_source'] == {  # /heart/poi: + robot_sim's supervisor
        'min_poi_subscribers': 4,
        'min_truth_subscribers': 1,
        'min_end_subscribers': 3,
    }
    assert gates['frequency_estimator'] == {'min_estimate_subscribers': 2}
    assert gating_parameters('mpc_controller', with_recorder=False)['frequency_estimator'] == {
        'min_estimate_subscribers': 1
    }
    # a recorder of some topics counts on those only
    some = gating_parameters('mpc_controller', recorded_topics=('/heart/poi', '/heart/poi_truth', '/clock'))
    assert some['heart_source'] == {
        'min_poi_subscribers': 4,
        'min_truth_subscribers': 0,  # /heart/frequencies_truth not recorded
        'min_end_subscribers': 2,
    }
    assert some['frequency_estimator'] == {'min_estimate_subscribers': 1}
    assert some['robot_sim']['min_clock_subscribers'] == 2 and some['robot_sim']['min_tip_subscribers'] == 0
    assert gating_parameters('mpc_controller', with_recorder=False)['mpc_controller'] == {
        'min_command_subscribers': 1,
        'min_error_subscribers': 0,
    }


def test_heart_bag_duration_and_bad_bags(tmp_path):
    assert heart_bag_duration(WORKSPACE / 'bags' / 'short_heart') == pytest.approx(8.0)
    with pytest.raises(ExperimentError, match='does not exist'):
        heart_bag_duration(tmp_path / 'missing')
    (tmp_path / 'empty').mkdir()
    with pytest.raises(ExperimentError, match=r'metadata\.yaml'):
        heart_bag_duration(tmp_path / 'empty')


def test_launch_files_compile():
    for path in sorted((WORKSPACE / 'src' / 'heart_tracking_bringup' / 'launch').glob('*.launch.py')):
        compile(path.read_text(), str(path), 'exec')
    assert (WORKSPACE / 'src' / 'heart_tracking_bringup' / 'launch' / 'tracking.launch.py').exists()


def test_cardiac_help_lists_every_subcommand(capsys):
    from heart_tracking_bringup.cardiac import build_parser

    parser = build_parser()
    text = parser.format_help()
    (commands,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    listed = {c.dest for c in commands._choices_actions}  # the subcommands the help lists, with a line each
    expected = {'run', 'compare', 'suite', 'sweep', 'faults', 'report', 'params', 'bag', 'topic', 'import'}
    assert set(commands.choices) == listed == expected
    for action in commands._choices_actions:
        assert action.help and f'    {action.dest} ' in text  # each on its own line, with its help
    assert 'ROS_DOMAIN_ID' in text and 'Exit codes' in text


def _rewrite_poi(bag: Path, out: Path, change) -> Path:
    """``bag`` copied raw to ``out`` (log times kept), each /heart/poi message passed to
    ``change(index, msg)``, which returns the message to write instead or None to keep it."""
    from rosbags.rosbag2 import Reader, Writer
    from rosbags.rosbag2.enums import StoragePlugin

    from heart_motion_pkg.heart_bag import typestore

    ts = typestore()
    with Reader(bag) as reader, Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {c.id: writer.add_connection(c.topic, c.msgtype, typestore=ts) for c in reader.connections}
        index = 0
        for conn, log_ns, raw in reader.messages():
            if conn.topic == '/heart/poi':
                changed = change(index, ts.deserialize_cdr(raw, conn.msgtype))
                if changed is not None:
                    raw = ts.serialize_cdr(changed, conn.msgtype)
                index += 1
            writer.write(conns[conn.id], log_ns, raw)
    return out


def test_a_run_says_which_heart_samples_are_not_finite_and_so_not_published(tmp_path):
    import math

    from heart_motion_pkg.heart_bag import read_heart_bag, write_heart_bag
    from heart_tracking_bringup.experiment import dropped_samples_note, heart_bag_recording

    short = read_heart_bag(WORKSPACE / 'bags' / 'short_heart')
    assert dropped_samples_note(WORKSPACE / 'bags' / 'short_heart', short) == ''
    bag = write_heart_bag(tmp_path / 'gappy', short)

    def nan(index, msg):  # NaN samples 500-699 (written raw: write_heart_bag refuses non-finite values)
        if 500 <= index < 700:
            msg.point.x = math.nan
            return msg
        return None

    out = _rewrite_poi(bag, tmp_path / 'nan', nan)
    note = dropped_samples_note(out, heart_bag_recording(out))
    t0, t1 = (short.stamps_ns[[500, 699]] - short.stamps_ns[0]) * 1e-9
    assert note.startswith(
        f'heart bag nan: 200 sample(s) with NaN/inf are not published (heart_source drops them), stamped {t0:.3f}-{t1:.3f} s into the bag'
    )


def test_a_heart_bag_whose_stamps_go_back_is_refused_naming_the_bag_once_and_the_message(tmp_path):
    """A sensor clock that steps back (header stamp 10 ms before the previous one, log times in
    order): refused with the message index and both stamps; the path once (it came twice)."""
    from heart_motion_pkg.heart_bag import read_heart_bag, write_heart_bag
    from heart_tracking_bringup.experiment import heart_bag_recording

    bag = write_heart_bag(tmp_path / 'source', read_heart_bag(WORKSPACE / 'bags' / 'short_heart'))

    def clock_back(index, msg):
        if index != 1000:
            return None
        msg.header.stamp.nanosec -= 10_000_000 if msg.header.stamp.nanosec >= 10_000_000 else 0
        return msg

    out = _rewrite_poi(bag, tmp_path / 'clock_back', clock_back)
    with pytest.raises(ExperimentError) as err:
        heart_bag_recording(out)
    text = str(err.value)
    assert text.startswith(
        f"heart bag {out}: topic '/heart/poi' stamps not strictly increasing at message 1000 ("
    ), text
    assert text.count(str(out)) == 1, text


def test_a_set_for_a_node_the_run_does_not_start_is_refused(tmp_path, capsys):
    from heart_tracking_bringup import cardiac

    argv = ['run', '--controller', 'computed_torque_pd', '--duration', '1', '--out', str(tmp_path / 'run')]
    assert cardiac.main([*argv, '--set', 'output_regulator.default.observer_decay_rate=nan']) == 2
    err = capsys.readouterr().err
    assert (
        'error: --set output_regulator.default.observer_decay_rate=nan: output_regulator is not in this run'
        in err
    )
    assert 'computed_torque_pd' in err.split('it starts', 1)[1] and not (tmp_path / 'run').exists()
    compare = ['compare', '--controllers', 'mpc_controller', '--out', str(tmp_path / 'cmp')]
    assert cardiac.main([*compare, '--set', 'computed_torque_pd.feedback_natural_frequency=1.0']) == 2
