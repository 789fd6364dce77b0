"""The runner's documented hooks: substitute a node's executable, add nodes, act on a process.

Used by the fault campaign (``fault_campaign``) and available to any experiment script:

* ``NodeLaunch``: how to start one node. Given to ``GraphRunner(launches={name: ...})`` it
  replaces the executable of one of the graph's nodes (the node keeps its name, so its
  ``config/<name>.yaml`` and the runner's parameters still apply; ``ros_arguments`` are appended,
  for example ``('-r', '/heart/poi:=/heart/poi_raw')`` to remap one of its topics); given as
  ``extra_nodes={name: ...}`` it starts one more node, named ``name`` (``-r __node:=name``), with
  the runner's ``stats_file`` and ``parameters``, stopped with the others at the end.
* ``ProcessAction``: at a simulated time (the runner's progress, from the recorder's
  ``/joint_states`` count) send a signal to the process group of a node the runner started
  (``SIGKILL``: a crash; ``SIGSTOP``: a hang; ``SIGTERM``: an orderly stop). Stopped processes
  are continued before the runner stops them, so they shut down by their own path.
* ``StallWatch``: the graph made no progress for ``timeout`` wall seconds: the run ends with a
  message naming the processes that are stopped (state ``T`` in /proc) or not running.
* ``ProgressReport``: the progress line the runner prints every ``period_s`` wall seconds.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
import os
from pathlib import Path
import signal
import time


@dataclass(frozen=True)
class NodeLaunch:
    """Executable and extras of one node (module docstring).

    Attributes:
        package, executable: found through the ament index, as ``ros2 run`` does.
        ros_arguments: appended after the runner's ``--ros-args`` (remaps, ``-p``).
        parameters: written into the node's runner params file (after the runner's own values).
    """

    package: str
    executable: str
    ros_arguments: tuple[str, ...] = ()
    parameters: Mapping[str, object] = field(default_factory=dict)


@dataclass(frozen=True)
class ProcessAction:
    """Send ``signal`` to ``node``'s process group once ``at_s`` of simulated time have run."""

    at_s: float
    node: str
    signal: int = signal.SIGKILL

    def describe(self) -> str:
        return f'{signal.Signals(self.signal).name} to {self.node} at t = {self.at_s:g} s'


class ActionScheduler:
    """Fires ``ProcessAction``s in time order; remembers what it stopped (to continue it)."""

    def __init__(self, actions: Sequence[ProcessAction]) -> None:
        self.pending = sorted(actions, key=lambda a: a.at_s)
        self.done: list[dict[str, object]] = []
        self.stopped: list[int] = []

    def fire(self, sim_s: float, pids: Mapping[str, int]) -> list[str]:
        """Act on every action due at ``sim_s`` [s]; returns what was done (for the progress log)."""
        said = []
        while self.pending and sim_s >= self.pending[0].at_s:
            action = self.pending.pop(0)
            pid = pids.get(action.node)
            if pid is None:
                raise ValueError(f'process action {action.describe()}: the runner started no {action.node}')
            try:
                os.killpg(pid, action.signal)
            except ProcessLookupError:
                said.append(f'{action.describe()}: already gone')
                continue
            if action.signal == signal.SIGSTOP:
                self.stopped.append(pid)
            self.done.append(
                {
                    'node': action.node,
                    'signal': signal.Signals(action.signal).name,
                    'sim_s': sim_s,
                    'pid': pid,
                }
            )
            said.append(f'  fault: {action.describe()} (progress {sim_s:.2f} s)')
        return said

    def resume_stopped(self) -> None:
        """SIGCONT to every group this scheduler stopped, so each can shut down by its own path."""
        for pid in self.stopped:
            try:
                os.killpg(pid, signal.SIGCONT)
            except ProcessLookupError:
                pass
        self.stopped.clear()


def process_state(pid: int) -> str:
    """The kernel's one-letter state of ``pid`` (R, S, T, Z, ...), or '-' if it is gone."""
    try:
        text = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return '-'
    return text.rsplit(')', 1)[1].split()[0]


class StallWatch:
    """``check(progress)`` returns a message once ``progress`` has not changed for ``timeout`` s."""

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout
        self._last: object = None
        self._since = time.monotonic()

    def check(self, progress: object, pids: Mapping[str, int]) -> str | None:
        now = time.monotonic()
        if progress != self._last:
            self._last, self._since = progress, now
            return None
        if self.timeout <= 0.0 or now - self._since < self.timeout:
            return None
        states = {name: process_state(pid) for name, pid in pids.items()}
        hung = [name for name, s in states.items() if s == 'T']
        gone = [name for name, s in states.items() if s in ('-', 'Z')]
        why = (f'; stopped (not answering): {", ".join(hung)}' if hung else '') + (
            f'; not running: {", ".join(gone)}' if gone else ''
        )
        return f'the graph stalled: no progress for {self.timeout:g} s (last progress {self._last}){why or "; every node is running"}'


class ProgressReport:
    """The run's progress line, every ``period_s`` wall seconds once the graph steps.

    ``update(now, steps)`` takes the wall time [s, monotonic] and the recorder's ``/joint_states``
    count; it returns the line (simulated seconds, and the real-time factor since the first step)
    or None. The first line comes one period after the first step: printed as the first step
    was seen, it divided one step by no time at all and read 2.7e8x real time.
    ``first_step_s`` is the wall time the first step was seen (None before it).
    """

    def __init__(self, controller: str, duration_s: float, control_rate_hz: float, period_s: float) -> None:
        self.controller, self.duration_s = controller, duration_s
        self.control_rate_hz, self.period_s = control_rate_hz, period_s
        self.first_step_s: float | None = None
        self._last_s = 0.0

    def update(self, now: float, steps: int) -> str | None:
        if not steps:
            return None
        if self.first_step_s is None:
            self.first_step_s = self._last_s = now
            return None
        if now - self._last_s < self.period_s:
            return None
        self._last_s = now
        sim = steps / self.control_rate_hz
        rtf = sim / (now - self.first_step_s)
        return f'  {self.controller}: {sim:6.1f} / {self.duration_s:.1f} s simulated, {rtf:4.2f}x real time'
