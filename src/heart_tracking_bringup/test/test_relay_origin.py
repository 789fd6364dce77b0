"""The fault relay's window with ``origin_topic`` (core.relay_faults): counted from the later of
the first relayed message and the first origin stamp (robot_sim's first step), so a wall-clock
fault at 1 s strikes 1 s into a run whose heart and robot started seconds apart, in either order."""

from heart_tracking_bringup.core.relay_faults import RelayFaultParams, RelaySchedule

S = 1_000_000_000


def _schedule(**kw) -> RelaySchedule:
    return RelaySchedule(RelayFaultParams(kind='stamp_jump', start_s=1.0, **kw))


def test_without_origin_the_window_counts_from_the_first_message():
    s = _schedule()
    assert [s.faulty(t) for t in (5 * S, 5 * S + S - 1, 6 * S)] == [False, False, True]


def test_the_robot_starting_after_the_heart_moves_the_window():
    s = _schedule(origin_topic='/joint_states')
    assert s.faulty(5 * S) is False  # the robot has not started yet: never faulty
    s.origin(8 * S)
    assert [s.faulty(t) for t in (8 * S, 9 * S - 1, 9 * S)] == [False, False, True]


def test_the_heart_starting_after_the_robot_moves_the_window():
    s = _schedule(origin_topic='/joint_states')
    s.origin(2 * S)
    s.origin(3 * S)  # later origin stamps are ignored
    assert [s.faulty(t) for t in (5 * S, 6 * S - 1, 6 * S)] == [False, False, True]
