"""replay.source_stream: the node's samples without ROS (offline loop input), and its errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from heart_motion_pkg.heart_bag import read_heart_bag
from heart_motion_pkg.replay import HeartSourceError, source_stream

WORKSPACE = Path(__file__).resolve().parents[3]
SHORT_BAG = WORKSPACE / 'bags' / 'short_heart'
SHORT_SCENARIO = WORKSPACE / 'config' / 'scenarios' / 'short_heart.yaml'


def test_bag_and_scenario_give_the_same_stream_shifted_and_offset():
    rest = (0.1, 0.2, -0.3)
    from_bag = source_stream(str(SHORT_BAG), '', rest)
    from_scenario = source_stream('', str(SHORT_SCENARIO), rest)
    rec = read_heart_bag(SHORT_BAG)
    assert (
        from_bag.stamps_ns[0] == 0 and from_bag.name == 'short_heart' and from_scenario.name == 'short_heart'
    )
    np.testing.assert_array_equal(from_bag.positions, rec.positions + np.array(rest))
    np.testing.assert_array_equal(from_bag.truth_positions, rec.truth_positions + np.array(rest))
    for field in ('stamps_ns', 'positions', 'truth_positions', 'truth_frequencies'):
        np.testing.assert_array_equal(getattr(from_bag, field), getattr(from_scenario, field))
    assert len(from_bag.samples) == 2057


@pytest.mark.parametrize(
    ('kwargs', 'message'),
    [
        ({'bag_path': str(SHORT_BAG), 'scenario_path': str(SHORT_SCENARIO)}, 'exactly one'),
        ({'bag_path': '/nonexistent/bag'}, "'bag_path': /nonexistent/bag: no such bag"),
        ({'scenario_path': '/nonexistent.yaml'}, "'scenario_path'"),
        ({'bag_path': str(SHORT_BAG), 'rest_position': (0.0, float('nan'), 0.0)}, 'rest_position'),
        ({'bag_path': str(SHORT_BAG), 'rest_position': (0.0, 1.0)}, 'rest_position'),
    ],
)
def test_bad_sources_name_the_parameter(kwargs, message):
    with pytest.raises(HeartSourceError, match=message):
        source_stream(**kwargs)


def test_no_source_is_the_bundled_benchmark_bag_and_relative_bags_fall_back_to_the_bundled_ones(
    tmp_path, monkeypatch
):
    """heart_source run alone with no argument replays share/heart_motion_pkg/bags/benchmark_heart;
    a relative bag_path is the working directory's first, else the bundled bag of that name."""
    from heart_motion_pkg.heart_bag import read_heart_bag
    from heart_motion_pkg.replay import bundled_bags_dir, resolve_bag_path

    monkeypatch.chdir(tmp_path)
    share = bundled_bags_dir()
    assert share is not None and share.name == 'bags' and 'share/heart_motion_pkg' in str(share)
    stream = source_stream()
    assert stream.name == 'benchmark_heart'
    assert len(stream.stamps_ns) == len(read_heart_bag(share / 'benchmark_heart').stamps_ns)
    assert resolve_bag_path('bags/short_heart') == str(share / 'short_heart')
    assert resolve_bag_path('short_heart') == str(share / 'short_heart')
    assert source_stream('bags/short_heart').name == 'short_heart'
    mine = tmp_path / 'bags' / 'short_heart'
    mine.parent.mkdir()
    mine.symlink_to(SHORT_BAG)
    assert resolve_bag_path('bags/short_heart') == 'bags/short_heart'  # the working directory's wins
    with pytest.raises(HeartSourceError, match="'bag_path': bags/no_such: no such bag"):
        source_stream('bags/no_such')
