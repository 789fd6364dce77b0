"""The graph fed by a bag player instead of heart_source (wall clock), as `ros2 bag play BAG
--clock 1000` feeds `ros2 launch heart_tracking_bringup tracking.launch.py heart_source:=false
lockstep:=false`.

The player is the `bag_player` node that `cardiac bag play` runs (here with start-up gates, so the
recording can be checked count for count); robot_sim runs with use_sim_time on the player's
/clock, as ``graph.node_parameters`` sets it for ``heart_source=False``. 4 s of the 8 s short bag at 257 Hz.
"""

from dataclasses import replace

import numpy as np
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from heart_motion_pkg.heart_bag import read_heart_bag
from heart_tracking_bringup import graph
from heart_tracking_bringup.experiment import load_preset
from heart_tracking_bringup.runner import EXIT_OK, EXIT_SAFETY, GraphRunner
from heart_tracking_bringup.runner_hooks import NodeLaunch
from heart_tracking_bringup.scoring import score_run
from tracking_common_pkg import topics
from tracking_common_pkg.ros_env import lease_domain_id
from tracking_common_pkg.stats import read_stats

pytestmark = pytest.mark.ros

DURATION_S = 4.0
RATE_HZ = 257.0  # the video-rate robot loop: slack for wall-clock scheduling on a loaded machine


def _stamps(bag, topic):
    store = get_typestore(Stores.ROS2_JAZZY)
    out = []
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, _, raw in reader.messages(connections=conns):
            stamp = store.deserialize_cdr(raw, conn.msgtype).header.stamp
            out.append(stamp.sec * 1_000_000_000 + stamp.nanosec)
    return np.array(out, dtype=np.int64)


def test_a_played_heart_bag_drives_the_wall_clock_graph(tmp_path):
    base = replace(
        load_preset('wall_clock'), bag=load_preset('short').bag, duration=DURATION_S, control_rate=RATE_HZ
    )
    settings = graph.GraphSettings(bag=str(base.bag), lockstep=False, heart_source=False, bag_out='x')
    assert 'heart_source' not in graph.node_order(settings.controller, heart_source=False)
    robot = graph.node_parameters('robot_sim', settings)
    recorder = graph.node_parameters('bag_recorder', settings)
    assert robot['use_sim_time'] is True and recorder['log_time'] == 'stamp'
    # What the launch gives robot_sim and the recorder without heart_source; the supervisor may
    # act on a late wall-clock command under load, then hands back to the controller.
    exp = base.with_overrides(
        [
            'robot_sim.use_sim_time=true',
            'bag_recorder.log_time=stamp',
            'robot_sim.safety.resumption=automatic',
        ]
    )
    player = NodeLaunch(
        'heart_tracking_bringup',
        'bag_player',
        ros_arguments=('-r', '__node:=heart_source'),  # in heart_source's place (its params, stats)
        # Gates: /clock matched by robot_sim and the recorder; then 1 s for the rest of discovery
        # (cardiac bag play's default), as a user starts ros2 bag play once the graph is up.
        parameters={'clock_rate': 1000.0, 'min_clock_subscribers': 2, 'start_delay': 1.0},
    )
    lease = lease_domain_id()
    try:
        result = GraphRunner(
            exp, tmp_path / 'run', domain_id=lease.domain_id, launches={'heart_source': player}
        ).run()
    finally:
        lease.release()
    assert result.exit_code in (EXIT_OK, EXIT_SAFETY), result.message
    assert all(p == r for p, r in result.counts.values()), result.counts  # nothing lost
    published = {t: p for t, (p, _) in result.counts.items()}
    assert published[topics.JOINT_STATES] == round(DURATION_S * RATE_HZ)
    assert published[topics.CLOCK] > 0 and topics.HEART_END_OF_DATA not in published
    # The heart samples are the bag's, with their recorded stamps (not restamped on the wall clock).
    source = read_heart_bag(base.bag)
    poi = _stamps(result.bag, topics.HEART_POI)
    assert len(poi) >= DURATION_S * 257 and np.array_equal(poi, source.stamps_ns[: len(poi)])
    # robot_sim stepped on the player's clock: its stamps are the bag's time (not the epoch's),
    # within the samples played, one period apart but for the steps it counted as skipped when starved
    # (wall-clock mode drops wall time beyond 0.1 s of catching up).
    joints = _stamps(result.bag, topics.JOINT_STATES)
    assert joints[0] >= 0 and joints[-1] <= poi[-1] + 50_000_000
    period = 1e9 / RATE_HZ
    steps = np.diff(joints) / period
    assert np.all(np.abs(steps - np.round(steps)) < 1e-3) and np.all(np.round(steps) >= 1)
    skipped = read_stats(result.out_dir / 'stats' / 'robot_sim.json')['counters'].get('wall_steps_skipped', 0)
    assert int(np.round(steps).sum()) - len(steps) == skipped
    print(f'robot_sim started at {joints[0] * 1e-9:.3f} s of the bag')
    # The controller tracked the bag: its error after the transient is well under the heart's own
    # motion (what a robot standing still would score: 4.1 mm RMS over 2-4 s of this bag); measured
    # 0.47-0.87 mm RMS on this 2-core machine under load (wall clock: not deterministic), so the bar
    # is 1.5 mm (it was half the still robot's, 2.05 mm).
    row = score_run(result.bag, exp.transient_s, result.real_time_factor, exp.controller)
    t = (source.stamps_ns - source.stamps_ns[0]) * 1e-9
    window = (t >= exp.transient_s) & (t <= DURATION_S)
    still_mm = 1e3 * np.sqrt(np.mean(np.sum(source.truth_positions[window] ** 2, axis=1)))
    print(
        f'RMS after {row.tracking.rms_after_mm:.3f} mm (standing still: {still_mm:.2f} mm), exit {result.exit_code}'
    )
    assert 3.5 < still_mm < 4.5
    assert row.tracking.rms_after_mm < 1.5
