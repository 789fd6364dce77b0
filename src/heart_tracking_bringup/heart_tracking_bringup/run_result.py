"""What a graph run ends with (``runner``): the exit codes, ``RunResult``, and the checks on the
nodes' stats files (``<out>/stats/<node>.json``): what the publishers counted against what the
recorder holds, waiting for the recorder to catch up, and the verdict on the counts."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
import json
import math
from pathlib import Path
import time

from tracking_common_pkg.stats import read_stats

from .experiment import Experiment

EXIT_OK, EXIT_BAD_INPUT, EXIT_NODE_FAILED, EXIT_LOST_MESSAGES, EXIT_INTERRUPTED = 0, 2, 3, 4, 130
EXIT_SAFETY = 6


@dataclass
class RunResult:
    """What happened. ``counts``: per topic (published, recorded)."""

    exit_code: int
    message: str
    out_dir: Path
    controller: str
    sim_duration_s: float = math.nan
    wall_time_s: float = math.nan
    real_time_factor: float = math.nan
    domain_id: int | None = None
    counts: dict[str, tuple[int, int]] = field(default_factory=dict)
    node_exit_codes: dict[str, int] = field(default_factory=dict)
    pids: dict[str, int] = field(default_factory=dict)
    safety_events: int = 0
    safety_causes: dict[str, int] = field(default_factory=dict)
    max_tip_poi_distance_mm: float = math.nan
    #: how the recorded tip left the safety envelope ('' if it did not; ``safety_outcome``)
    divergence: str = ''
    actions: list[dict] = field(default_factory=list)

    @property
    def diverged(self) -> bool:
        return bool(self.divergence)

    @property
    def bag(self) -> Path:
        return self.out_dir / 'bag'

    def to_json(self) -> dict:
        out = asdict(self)
        out['out_dir'] = str(self.out_dir)
        return out


class NodeFailureError(RuntimeError):
    """A node misbehaved in a way its exit code does not show (e.g. no stats written)."""


class RunInterrupted(Exception):  # noqa: N818 - a signal, not an error
    """SIGINT/SIGTERM to the runner."""


class RunStats:
    """The stats files of one run's nodes: ``published_counts`` (the publishers' counters, summed
    per topic) and ``recorder_counts`` (bag_recorder's ``received``), and waiting up to
    ``drain_timeout`` [s] for the recorder to hold what was published."""

    def __init__(self, stats_dir: Path, controller: str, drain_timeout: float) -> None:
        self.stats_dir = stats_dir
        self.controller = controller
        self.drain_timeout = drain_timeout

    def recorder_counts(self) -> dict[str, int]:
        try:
            return read_stats(self.stats_dir / 'bag_recorder.json').get('received', {})
        except (OSError, ValueError):
            return {}

    def wait_recorder_quiet(self, quiet_s: float = 1.0) -> None:
        deadline = time.monotonic() + self.drain_timeout
        last, since = None, time.monotonic()
        while time.monotonic() < deadline:
            counts = self.recorder_counts()
            if counts != last:
                last, since = counts, time.monotonic()
            elif time.monotonic() - since >= quiet_s:
                return
            time.sleep(0.1)

    def wait_recorder_has(self, counts: dict[str, int]) -> None:
        deadline = time.monotonic() + self.drain_timeout
        while time.monotonic() < deadline:
            have = self.recorder_counts()
            if all(have.get(t, 0) >= n for t, n in counts.items()):
                return
            time.sleep(0.1)

    def published_counts(self, nodes: tuple[str, ...] = ()) -> dict[str, int]:
        total: dict[str, int] = {}
        for node in nodes or ('heart_source', 'frequency_estimator', 'robot_sim', self.controller):
            path = self.stats_dir / f'{node}.json'
            try:
                stats = read_stats(path)
            except (OSError, ValueError):
                raise NodeFailureError(f'{node} wrote no stats_file ({path}) when stopped') from None
            for topic, n in stats.get('published', {}).items():
                total[topic] = total.get(topic, 0) + int(n)
        return total


def judge_counts(result: RunResult, duration: float) -> None:
    """Exit 4 (``EXIT_LOST_MESSAGES``) when the recorder's counts in ``result.counts`` differ from
    the publishers', else the run's summary message (every node having exited 0)."""
    lost = {t: c for t, c in result.counts.items() if c[0] != c[1]}
    if lost:  # both modes: every publisher waits for the recorder (start-up gates)
        result.exit_code = EXIT_LOST_MESSAGES
        result.message = 'recorder counts differ from publishers: ' + ', '.join(
            f'{t} published {p} recorded {r}' for t, (p, r) in lost.items()
        )
    else:
        total = sum(p for p, _ in result.counts.values())
        result.message = (
            f'{result.controller}: {duration:.2f} s simulated in {result.wall_time_s:.1f} s '
            f'({result.real_time_factor:.2f}x real time), {total} messages recorded'
        )


def write_run_json(path: Path, exp: Experiment, result: RunResult) -> None:
    """``<out>/run.json``: the experiment and the result."""
    experiment = asdict(exp)
    experiment['bag'] = str(exp.bag)
    path.write_text(json.dumps({'experiment': experiment, 'result': result.to_json()}, indent=1, default=str))
