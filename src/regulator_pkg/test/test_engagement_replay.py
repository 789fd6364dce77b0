"""The replayed Kalman start at engagement (``core.engagement_replay``), no rclpy: the copies and
the samples it keeps, the replay run a few samples per step, what it forwards of a replay's
counts, and a replay that is discarded, on a recording observer (the regulator with and without
the replay: test_engagement.py)."""

import numpy as np

from regulator_pkg.core.engagement_replay import REPLAY_BATCHES_PER_STEP, ObserverReplay
from tracking_common_pkg.core.types import FrequencyEstimate, HeartSamples

W_C = 8.0


class FakeObserver:
    """Records what it was fed; ``feed`` counts each sample, and a reset where a sample is NaN."""

    designed_for_interval = True  # copies are taken

    def __init__(self, count, design_at=()):
        self._count = count
        self.fed: list[int] = []
        self.applied: list[int] = []
        self.designs = 0
        self.design_at = set(design_at)  # sample indices whose feed needs a design

    def apply_estimate(self, estimate, t_ns, restart=False):
        if not np.isfinite(estimate.w_c):
            self._count('unusable_estimates', 'no w_c')
            return False
        self.applied.append(t_ns)
        self._count('estimates_applied')
        return True

    def feed(self, heart, on_sample=None):
        for stamp_ns, y in zip(heart.stamps_ns.tolist(), heart.positions):
            self.fed.append(stamp_ns)
            if stamp_ns // 40_000_000 in self.design_at:
                self.designs += 1
            self._count('heart_samples_used')
            if not np.all(np.isfinite(y)):
                self._count('observer_resets', f'sample {stamp_ns} ns')


def samples(first, n, bad=None):
    stamps = np.arange(first, first + n, dtype=np.int64) * 40_000_000
    y = np.zeros((n, 3))
    if bad is not None:
        y[bad - first] = np.nan
    return HeartSamples(stamps, y)


def fitted(t_s, w_c=W_C):
    return FrequencyEstimate(int(t_s * 1e9), 0.0, w_c, 0.0, 'ok', 'absent', 'fitted')


def feed_live(replay, live, steps):
    """Feed ``live`` one sample per step (k = 0..steps-1), as the regulator does before engaging."""
    for k in range(steps):
        heart_k = samples(k, 1)
        replay.before_feed(live, k * 40_000_000, heart_k)
        live.feed(heart_k)


def replayed(replay, estimate, count):
    """Start the replay and advance it to the end: (observer or None, steps it took)."""
    if not replay.start(estimate):
        return None, 0
    steps = 0
    while (finished := replay.advance(count)) is None:
        steps += 1
    return finished[0], steps + 1


def test_a_replay_spans_one_to_two_windows_and_forwards_only_new_counts():
    """Window 4: copies before samples 0, 4, 8 (two kept); at sample 10 the replay starts from
    the copy before sample 4 (6 samples: between 4 and 8) with the estimate applied at that copy's
    step; of its counts only the estimate's are forwarded (the live observer counted what the
    samples did)."""
    live_counts, forwarded = [], []
    live = FakeObserver(lambda name, message=None: live_counts.append(name))
    replay = ObserverReplay(4, ())
    feed_live(replay, live, 10)
    result, steps = replayed(replay, fitted(0.4), lambda name, message=None: forwarded.append(name))
    assert result is not None and result is not live
    assert steps == 2, f'6 samples at {REPLAY_BATCHES_PER_STEP} per step'
    replayed_ = result
    assert replayed_.applied == [4 * 40_000_000]
    assert replayed_.fed == [k * 40_000_000 for k in range(10)]  # the copy had 0-3, the replay 4-9
    assert forwarded == ['estimates_applied']  # not 6 x 'heart_samples_used'
    assert live_counts == ['heart_samples_used'] * 10
    # the replayed observer counts to the owner from now on
    replayed_.feed(samples(10, 1))
    assert forwarded == ['estimates_applied', 'heart_samples_used']
    # until the owner engages (``clear``) the copies stay: a second replay (the margin selection's
    # other model) starts from the same copy and feeds the same 6 samples
    assert replay.samples == 6
    again, _ = replayed(replay, fitted(0.4), lambda *a: None)
    assert again is not None and again is not replayed_ and again.fed == replayed_.fed[:10]
    replay.clear()
    assert replay.samples == 0
    assert replayed(replay, fitted(0.5), lambda *a: None) == (None, 0)  # the copies are gone


def test_samples_fed_while_the_replay_runs_are_replayed_too_and_nothing_is_forwarded_before_the_end():
    """Window 4, 8 samples kept: the replay feeds 4 per step; a sample the live observer gets
    meanwhile is appended, so the replay ends caught up with it; the estimate's counts reach the
    owner only when the replay has caught up."""
    forwarded = []
    live = FakeObserver(lambda name, message=None: None)
    replay = ObserverReplay(4, ())
    feed_live(replay, live, 9)  # copies before 4 and 8; a replay from 4 feeds 4..8 (5 samples)
    assert replay.start(fitted(0.4)) and replay.running
    assert replay.advance(lambda name, message=None: forwarded.append(name)) is None  # 4 of 5
    replay.before_feed(live, 9 * 40_000_000, samples(9, 1))
    assert forwarded == []
    result = replay.advance(lambda name, message=None: forwarded.append(name))
    assert result is not None and result[1] == 6 and not replay.running
    assert result[0].fed == [k * 40_000_000 for k in range(10)]
    assert forwarded == ['estimates_applied']


def test_a_step_of_the_replay_feeds_no_more_samples_after_one_that_needed_a_design():
    """Samples 4..9 replayed, a design at sample 5 (the decay ramp's, say): the first step feeds
    4 and 5 and stops; the next feeds 6..9; a design per step at most, beside 4 batches."""
    live = FakeObserver(lambda name, message=None: None, design_at={5})
    replay = ObserverReplay(4, ())
    feed_live(replay, live, 10)
    assert replay.start(fitted(0.4))
    trial = replay._run.trial
    fed_before = len(trial.fed)  # the copy was fed samples 0-3 before it was taken
    assert replay.advance(lambda *a: None) is None
    assert trial.fed[fed_before:] == [4 * 40_000_000, 5 * 40_000_000]
    result = replay.advance(lambda *a: None)
    assert result is not None and result[0].fed[-4:] == [k * 40_000_000 for k in range(6, 10)]


def test_a_newer_estimate_restarts_a_running_replay_and_a_rejected_one_does_not():
    live = FakeObserver(lambda name, message=None: None)
    replay = ObserverReplay(4, ())
    feed_live(replay, live, 10)
    assert replay.start(fitted(0.4))
    replay.advance(lambda *a: None)
    assert replay.start(fitted(0.5)) and replay.estimate.stamp_ns == 500_000_000
    assert not replay.start(fitted(0.55, w_c=float('nan')))  # rejected: the running one goes on
    assert replay.estimate.stamp_ns == 500_000_000
    observer, _ = replayed(replay, fitted(0.6), lambda *a: None)
    assert observer.applied == [4 * 40_000_000] and len(observer.fed) == 10


def test_an_estimate_the_copy_rejects_keeps_the_copies_and_forwards_nothing():
    forwarded = []
    live = FakeObserver(lambda name, message=None: None)
    replay = ObserverReplay(4, ())
    feed_live(replay, live, 6)
    assert not replay.start(fitted(0.2, w_c=float('nan'))) and not replay.running
    assert forwarded == []
    assert replayed(replay, fitted(0.3), lambda name, message=None: forwarded.append(name))[0] is not None


def test_a_replay_that_loses_the_heart_is_discarded_and_counted():
    """A sample the replayed observer restarts on: nothing of the replay is forwarded but the
    discard itself, and the caller applies the estimate to the live observer."""
    forwarded = []
    live = FakeObserver(lambda name, message=None: None)
    replay = ObserverReplay(4, ())
    for k in range(6):
        heart_k = samples(k, 1, bad=5 if k == 5 else None)
        replay.before_feed(live, k * 40_000_000, heart_k)
    result, _ = replayed(replay, fitted(0.3), lambda name, message=None: forwarded.append((name, message)))
    assert result is None and not replay.running and replay.samples == 0
    assert [name for name, _ in forwarded] == ['engagement_replays_discarded']
    assert 'lost the heart' in forwarded[0][1] and 'sample 200000000 ns' in forwarded[0][1]


def test_window_0_or_an_unmeasured_sensor_interval_keeps_nothing():
    live = FakeObserver(lambda name, message=None: None)
    replay = ObserverReplay(0, ())
    feed_live(replay, live, 5)
    assert not replay.start(fitted(0.2))
    live.designed_for_interval = False  # before the observer measured its sensor interval
    replay = ObserverReplay(4, ())
    feed_live(replay, live, 5)
    assert not replay.start(fitted(0.2))
