"""ControllerInputSync releases the same canonical batches whatever the arrival order."""

import numpy as np
import pytest

from tracking_common_pkg.core import (
    ControllerInputSync,
    EstimateSchedule,
    FrequencyEstimate,
    step_stamp_ns,
)

RATE = 1000.0
HEART_RATE = 257.0


def _estimate(n, schedule):
    return FrequencyEstimate(schedule.boundary_ns(n), 2.0 + n * 1e-3, 12.5, 1e-4, 'ok', 'fitted', 'fitted')


def _events(n_steps, n_samples, schedule, rng):
    """All inputs of a short run as (kind, payload) events."""
    stamps = [round(j * 1e9 / HEART_RATE) for j in range(n_samples)]
    events = [('heart', (s, rng.normal(size=3))) for s in stamps]
    events += [
        ('joint', (step_stamp_ns(k, RATE), rng.normal(size=3), rng.normal(size=3))) for k in range(n_steps)
    ]
    last_boundary = schedule.last_boundary_at_or_before(stamps[-1])
    events += [('estimate', _estimate(n, schedule)) for n in range(1, last_boundary + 1)]
    events.append(('end', stamps[-1]))
    return events


def _feed(sync, event):
    kind, payload = event
    if kind == 'heart':
        sync.add_heart_sample(*payload)
    elif kind == 'joint':
        sync.add_joint_state(*payload)
    elif kind == 'estimate':
        sync.add_estimate(payload)
    else:
        sync.set_end_of_data(payload)


def _run(events, schedule, order):
    """Feed events in ``order`` keeping each stream's own order, as DDS does per topic."""
    sync = ControllerInputSync(schedule, strict=True)
    steps = []
    for i in order:
        _feed(sync, events[i])
        while (inputs := sync.next_step()) is not None:
            steps.append(inputs)
    return steps


def _stream_order(events, rng):
    """A random interleaving of the per-topic streams (each stream stays in order)."""
    queues = {}
    for i, (kind, _) in enumerate(events):
        queues.setdefault(kind, []).append(i)
    order = []
    while queues:
        kind = rng.choice(sorted(queues))
        order.append(queues[kind].pop(0))
        if not queues[kind]:
            del queues[kind]
    return order


def test_batches_do_not_depend_on_arrival_order():
    schedule = EstimateSchedule(cycle_s=0.5, latency_s=0.01)
    rng = np.random.default_rng(7)
    events = _events(n_steps=1600, n_samples=400, schedule=schedule, rng=rng)  # data ends at 1.55 s
    reference = _run(events, schedule, range(len(events)))
    assert len(reference) == 1600
    for seed in range(3):
        other = _run(events, schedule, _stream_order(events, np.random.default_rng(seed)))
        assert len(other) == len(reference)
        for a, b in zip(reference, other, strict=True):
            assert a.stamp_ns == b.stamp_ns
            np.testing.assert_array_equal(a.theta, b.theta)
            np.testing.assert_array_equal(a.dtheta, b.dtheta)
            np.testing.assert_array_equal(a.heart.stamps_ns, b.heart.stamps_ns)
            np.testing.assert_array_equal(a.heart.positions, b.heart.positions)
            assert [e.stamp_ns for e in a.estimates] == [e.stamp_ns for e in b.estimates]


def test_each_sample_and_estimate_is_released_once_at_the_right_step():
    schedule = EstimateSchedule(cycle_s=0.5, latency_s=0.01)
    rng = np.random.default_rng(1)
    events = _events(n_steps=1600, n_samples=400, schedule=schedule, rng=rng)
    steps = _run(events, schedule, range(len(events)))
    released = np.concatenate([s.heart.stamps_ns for s in steps])
    np.testing.assert_array_equal(released, [round(j * 1e9 / HEART_RATE) for j in range(400)])
    # each step hands out its own joint state and the samples as they were put in
    joints = {payload[0]: payload[1:] for kind, payload in events if kind == 'joint'}
    assert [s.stamp_ns for s in steps] == list(joints)
    for s in steps:
        theta, dtheta = joints[s.stamp_ns]
        np.testing.assert_array_equal(s.theta, theta)
        np.testing.assert_array_equal(s.dtheta, dtheta)
    samples = np.array([payload[1] for kind, payload in events if kind == 'heart'])
    np.testing.assert_array_equal(np.concatenate([s.heart.positions for s in steps]), samples)
    for s in steps:
        assert np.all(s.heart.stamps_ns <= s.stamp_ns)
        for e in s.estimates:
            assert e.stamp_ns + 10_000_000 <= s.stamp_ns
    due_steps = {e.stamp_ns: s.stamp_ns for s in steps for e in s.estimates}
    # boundaries 0.5, 1.0, 1.5 s exist (data ends at 1.553 s); each applied 10 ms later
    assert due_steps == {500_000_000: 510_000_000, 1_000_000_000: 1_010_000_000, 1_500_000_000: 1_510_000_000}


def test_strict_mode_waits_for_the_watermark_and_for_due_estimates():
    schedule = EstimateSchedule(cycle_s=1.0, latency_s=0.0)
    sync = ControllerInputSync(schedule, strict=True)
    sync.add_joint_state(1_000_000_000, np.zeros(3), np.zeros(3))
    sync.add_heart_sample(1_000_000_000, np.ones(3))
    assert sync.next_step() is None  # no sample after t_k yet
    assert '/heart/poi' in sync.waiting_for()
    sync.add_heart_sample(1_003_891_051, np.ones(3))
    assert sync.next_step() is None  # boundary 1 s is due and missing
    assert 'boundary t_b=1000000000' in sync.waiting_for()
    sync.add_estimate(_estimate(1, schedule))
    inputs = sync.next_step()
    assert inputs is not None and len(inputs.heart) == 1 and len(inputs.estimates) == 1


def test_no_estimate_is_awaited_after_the_data_ended():
    schedule = EstimateSchedule(cycle_s=1.0, latency_s=0.0)
    sync = ControllerInputSync(schedule, strict=True)
    sync.add_heart_sample(0, np.zeros(3))
    sync.add_heart_sample(900_000_000, np.zeros(3))
    sync.set_end_of_data(900_000_000)
    sync.add_joint_state(2_000_000_000, np.zeros(3), np.zeros(3))
    inputs = sync.next_step()
    assert inputs is not None and inputs.estimates == () and len(inputs.heart) == 2


@pytest.mark.parametrize('bad', [np.array([np.nan, 0.0, 0.0]), np.array([0.0, np.inf, 0.0])])
def test_non_finite_and_non_monotonic_inputs_are_refused_and_counted(bad):
    sync = ControllerInputSync(EstimateSchedule(), strict=True)
    assert not sync.add_heart_sample(0, bad)
    assert sync.add_heart_sample(10, np.zeros(3))
    assert not sync.add_heart_sample(10, np.zeros(3))
    assert not sync.add_joint_state(0, bad, np.zeros(3))
    assert sync.add_joint_state(5, np.zeros(3), np.zeros(3))
    assert not sync.add_joint_state(5, np.zeros(3), np.zeros(3))
    c = sync.counters.as_dict()
    assert c['non_finite_heart'] == 1 and c['non_monotonic_heart'] == 1
    assert c['non_finite_joint_states'] == 1 and c['non_monotonic_joint_states'] == 1


def test_relaxed_mode_releases_immediately_and_drops_stale_states():
    sync = ControllerInputSync(EstimateSchedule(), strict=False)
    sync.add_joint_state(1, np.zeros(3), np.zeros(3))
    sync.add_joint_state(2, np.ones(3), np.zeros(3))
    assert sync.drop_stale_joint_states() == 1
    inputs = sync.next_step()
    assert inputs is not None and inputs.stamp_ns == 2 and len(inputs.heart) == 0


def test_a_non_finite_sample_is_refused_but_completes_the_step_before_it():
    """A NaN watermark sample (a sensor NaN burst) must not stall lockstep: its stamp still
    says every sample up to it has arrived."""
    sync = ControllerInputSync(EstimateSchedule(), strict=True)
    assert sync.add_joint_state(5, np.zeros(3), np.zeros(3))
    assert sync.add_heart_sample(3, np.ones(3))
    assert sync.next_step() is None  # the sample after t = 5 has not arrived yet
    assert not sync.add_heart_sample(7, np.array([np.nan, 0.0, 0.0]))
    inputs = sync.next_step()
    assert inputs is not None and inputs.stamp_ns == 5
    np.testing.assert_array_equal(inputs.heart.stamps_ns, [3])
    assert not sync.add_heart_sample(7, np.ones(3))  # not after the refused one
    assert sync.counters.as_dict()['non_finite_heart'] == 1


def test_batch_of_heart_samples_equals_one_by_one():
    """add_heart_samples (the offline loop's bulk feed) refuses and keeps exactly what
    add_heart_sample does one at a time, and the steps get the same batches."""
    schedule = EstimateSchedule()
    rng = np.random.default_rng(5)
    stamps = [round(j * 1e9 / HEART_RATE) for j in range(200)]
    stamps[50] = stamps[49]  # not increasing: refused
    positions = rng.normal(size=(200, 3))
    positions[80, 1] = np.nan  # non-finite: refused, its stamp still counts
    one, batch = ControllerInputSync(schedule), ControllerInputSync(schedule)
    accepted = [one.add_heart_sample(s, p) for s, p in zip(stamps, positions)]
    assert batch.add_heart_samples(stamps, positions.tolist()) == sum(accepted) == 198
    assert one.counters.as_dict() == batch.counters.as_dict()
    for sync in (one, batch):
        sync.set_end_of_data(stamps[-1])
        for estimate in (_estimate(n, schedule) for n in range(1, 8)):
            sync.add_estimate(estimate)
    for k in range(0, 780, 3):
        got = []
        for sync in (one, batch):
            sync.add_joint_state(step_stamp_ns(k, RATE), np.zeros(3), np.zeros(3))
            got.append(sync.next_step())
        a, b = got
        assert np.array_equal(a.heart.stamps_ns, b.heart.stamps_ns), k
        assert np.array_equal(a.heart.positions, b.heart.positions), k
        assert a.estimates == b.estimates, k


@pytest.mark.parametrize('latency_s', [0.0, 0.0123])
def test_memoized_due_index_equals_the_schedule(latency_s):
    """The synchroniser's memo of due_index agrees with EstimateSchedule.due_index at every step
    time, forwards and at arbitrary (out of order) times."""
    schedule = EstimateSchedule(latency_s=latency_s)
    sync = ControllerInputSync(schedule)
    times = [step_stamp_ns(k, 997.0) for k in range(3000)]
    times += np.random.default_rng(3).integers(-(10**7), 4 * 10**9, 500).tolist()
    for t in times:
        assert sync._due_index(t) == schedule.due_index(t), t
