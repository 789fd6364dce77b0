"""``margin_selection.MarginSelection``'s switch on scripted scores (no rclpy): the candidate takes
over once its RMS one-sample miss has stayed below ``ratio`` x the observer's for ``dwell_s``,
counted once, and the two swap roles. The regulator with it on recorded and synthetic hearts:
test_regulator_suite.py and heart_tracking_bringup's test_low_rate_tracking.py."""

from types import SimpleNamespace

import pytest

from regulator_pkg.core.margin_selection import MarginSelection
from regulator_pkg.core.regulator_modes import preset_params

PARAMS = preset_params('default')
STEP_NS = 40_000_000  # a 25 Hz sensor: the comparison runs at every sample


class ScriptedObserver:
    """What ``MarginSelection.chosen`` reads of an observer: its score, its model, its parameters."""

    def __init__(self, mean_square, wide):
        self.score = SimpleNamespace(mean_square=mean_square)
        self.wide_margin = wide
        self.params = PARAMS
        self._count = None


def switch_time(candidate_mean_squares, ratio=0.9, dwell_s=0.5, scored_from_ns=0):
    """The candidate scored ``candidate_mean_squares[k]`` [mm^2] at step k (every 40 ms from 0),
    the observer 1 mm^2: (the step time [s] at which the candidate took over or None, the counts, the
    selection, the two observers)."""
    counts = []
    selection = MarginSelection(ratio, dwell_s, ())
    observer, candidate = ScriptedObserver(1e-6, False), ScriptedObserver(None, True)
    selection.watch(candidate, scored_from_ns)
    for k, mean_square in enumerate(candidate_mean_squares):
        candidate.score.mean_square = mean_square * 1e-6
        t_ns = k * STEP_NS
        chosen = selection.chosen(observer, t_ns, lambda name, message=None: counts.append((name, message)))
        if chosen is not observer:
            return t_ns * 1e-9, counts, selection, observer, candidate
    return None, counts, selection, observer, candidate


def test_the_candidate_takes_over_after_the_dwell_and_the_two_swap_roles():
    """Better from step 0: not at 0.48 s, at the first step >= 0.5 s (0.52 s), counted once with
    both RMS in the message; from then on the old observer is the candidate, its counts dropped."""
    t, counts, selection, observer, candidate = switch_time([0.7] * 40)
    assert t == pytest.approx(0.52)
    assert [name for name, _ in counts] == ['nyquist_margin_switches']
    assert 'the wide model' in counts[0][1] and '0.837 mm RMS against 1.000 mm' in counts[0][1]
    assert selection.candidate is observer and observer._count is not None
    observer._count('observer_resets', 'dropped')  # the candidate's counts go nowhere
    assert len(counts) == 1
    assert candidate._count is not None  # the new observer counts into the owner
    candidate._count('x', 'y')
    assert counts[-1] == ('x', 'y')


def test_a_lapse_restarts_the_dwell():
    """Better for 0.4 s, one sample not (0.85 > 0.81), better again from 0.48 s: taken over at
    0.48 + 0.5 s, not at 0.5 s."""
    t, *_ = switch_time([0.7] * 11 + [0.85] + [0.7] * 40)
    assert t == pytest.approx(0.48 + 0.52)


@pytest.mark.parametrize(
    'mean_square,switches', [(0.809, True), (0.811, False), (1.2, False)], ids=['below', 'at', 'worse']
)
def test_the_bar_is_ratio_times_the_observers_rms(mean_square, switches):
    """ratio 0.9 on the RMS: a mean square below 0.81 x the observer's takes over, 0.811 never (5 s)."""
    t, counts, *_ = switch_time([mean_square] * 125)
    assert (t is not None) == switches and len(counts) == int(switches)


def test_no_comparison_before_the_candidates_score_is_its_own():
    """``watch(candidate, scored_from_ns=1 s)``: better all along, taken over 0.5 s after 1 s."""
    t, *_ = switch_time([0.5] * 60, scored_from_ns=1_000_000_000)
    assert t == pytest.approx(1.52)


def test_without_a_candidate_the_observer_stays():
    selection = MarginSelection(0.9, 0.5, ())
    observer = ScriptedObserver(1.0, False)
    assert selection.chosen(observer, 0, lambda *a: None) is observer


class RecordingCandidate(ScriptedObserver):
    """A candidate that records at which step it was fed and given an estimate."""

    def __init__(self):
        super().__init__(1e-6, True)
        self.calls = []
        self.resets = 0
        self.active = None

    def feed(self, heart, on_sample=None):
        self.calls.append(('feed', self.t_ns))

    def apply_estimate(self, estimate, t_ns, restart=False):
        self.calls.append(('estimate', t_ns))
        return True


def test_the_candidates_work_never_shares_a_step_with_the_observers():
    """Samples fed to the observer at step 0 reach the candidate at the next step the owner asks
    (``busy``), not in step 0; after an estimate applied to the observer at 1 s the candidate
    waits 20 ms (``WORK_GAP_NS``), then gets that step's samples and, a step later, the estimate
    (the observer's order): one piece of work per step."""
    from regulator_pkg.core.margin_selection import WORK_GAP_NS

    selection = MarginSelection(0.9, 0.5, ())
    observer, candidate = ScriptedObserver(1e-6, False), RecordingCandidate()
    observer.margins_differ = lambda: True
    observer.active = None
    selection.watch(candidate, 0)

    def step(t_ns, heart=False, estimate=None):
        candidate.t_ns = t_ns
        if heart:
            selection.feed([0], t_ns)  # a one-sample batch
        if estimate is not None:
            selection.apply_estimate(estimate, t_ns)
        if heart or selection.busy:
            selection.chosen(observer, t_ns, lambda *a: None)

    step(0, heart=True)
    assert candidate.calls == []
    step(1_000_000)
    assert candidate.calls == [('feed', 1_000_000)]
    step(2_000_000)
    assert not selection.busy
    step(1_000_000_000, heart=True, estimate='w_c')
    for k in range(1, 30):
        step(1_000_000_000 + k * 1_000_000)
    gap = 1_000_000_000 + WORK_GAP_NS
    assert candidate.calls[1:] == [('feed', gap), ('estimate', gap + 1_000_000)]
