"""DDS isolation of a run: a user-given ROS_DOMAIN_ID is leased (a second run on it is refused), a
foreign publisher on the run's topics stops the run naming it, and every process the runner
starts runs on LOCALHOST with the EventsExecutor (read from the started processes themselves)."""

from dataclasses import replace
import os
from pathlib import Path
import subprocess
import sys
import threading
import time

import pytest

from heart_tracking_bringup.experiment import load_preset
from heart_tracking_bringup.runner import EXIT_BAD_INPUT, GraphRunner
from tracking_common_pkg.ros_env import (
    LEASE_HOLDER_ENV,
    DomainTakenError,
    lease_domain_id,
    process_environment,
)
from tracking_common_pkg.stats import read_stats

pytestmark = pytest.mark.ros

WORKSPACE = Path(__file__).resolve().parents[1]
SHORT = WORKSPACE / 'bags' / 'short_heart'
CARDIAC = [sys.executable, '-m', 'heart_tracking_bringup.cardiac']


def _alive(pid: int) -> bool:
    try:
        return Path(f'/proc/{pid}/stat').read_text().split()[2] != 'Z'
    except OSError:
        return False


def _free_user_domain() -> int:
    """A free id outside the range leases hand out (215..232 are valid on Linux), as a user would pick."""
    for domain in range(215, 233):
        try:
            lease_domain_id(domain_id=domain).release()
        except DomainTakenError:
            continue
        return domain
    raise AssertionError('no free domain id in 215..232')


def test_foreign_heart_source_on_the_domain_stops_the_run(ros_processes, tmp_path):
    """A heart_source started by hand on the run's domain: exit 2, the message names the node, its
    topic and its pid; the run's own nodes are stopped, the foreign one is left alone, and the run
    did not go on to its end. The guard's participant discovers one that was there first 0.3-3.5 s
    after it starts (measured; DDS discovery), usually before the graph's first step: a 2 s run
    once recorded all its 2000 steps first on a loaded machine, so the run lasts 6 s here."""
    foreign = ros_processes.start_node('heart_motion_pkg', 'heart_source', params={'bag_path': str(SHORT)})
    deadline = time.monotonic() + 30.0
    while 'executor: EventsExecutor' not in foreign.log_tail():
        assert foreign.poll() is None and time.monotonic() < deadline, foreign.log_tail()
        time.sleep(0.1)
    out = tmp_path / 'run'
    result = GraphRunner(replace(load_preset('short'), duration=6.0), out).run()
    assert result.exit_code == EXIT_BAD_INPUT, result.message
    assert result.message.startswith(f'foreign participant on ROS_DOMAIN_ID {result.domain_id}:')
    assert "node '/heart_source' publishes /heart/poi" in result.message
    assert f'pid {foreign.pid}' in result.message
    assert result.pids and not any(_alive(pid) for pid in result.pids.values())
    assert foreign.pid not in result.pids.values() and foreign.poll() is None
    # Stopped early: the 6 s run (6000 steps) did not go on with the foreign source.
    try:
        recorded = read_stats(out / 'stats' / 'bag_recorder.json')['received'].get('/joint_states', 0)
    except OSError:  # stopped before the recorder wrote its first stats
        recorded = 0
    assert recorded < 6000


def test_user_domain_is_leased_second_run_refused_and_nodes_run_on_localhost(tmp_path, monkeypatch):
    """ROS_DOMAIN_ID given by the user (and SUBNET + static peers in their environment): the run
    leases that id; `cardiac run` on the same id meanwhile exits 2 naming it; every started node
    has LOCALHOST, no ROS_STATIC_PEERS, the user's id, and logs the EventsExecutor."""
    domain = _free_user_domain()
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain))
    monkeypatch.delenv(LEASE_HOLDER_ENV, raising=False)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
    monkeypatch.setenv('ROS_STATIC_PEERS', '192.168.1.7')
    out = tmp_path / 'run'
    runner = GraphRunner(replace(load_preset('short'), duration=1.0), out)
    seen: dict = {}

    def inspect_while_stepping():
        # The second run starts as soon as the first has started a node (it holds the lease from
        # before its first node): started only once the first was stepping, a second interpreter
        # on the loaded machine (two test workers) reached its lease after the 1 s run had ended.
        deadline = time.monotonic() + 120.0
        while not getattr(getattr(runner, 'group', None), 'processes', None):
            assert time.monotonic() < deadline, 'the run started no node'
            time.sleep(0.01)
        env = {k: v for k, v in os.environ.items() if k != LEASE_HOLDER_ENV}
        second = subprocess.Popen(
            [*CARDIAC, 'run', '--preset', 'short', '--out', str(tmp_path / 'second')],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )
        stats = out / 'stats' / 'bag_recorder.json'
        while time.monotonic() < deadline:
            try:
                if read_stats(stats)['received'].get('/joint_states', 0) >= 100:
                    break
            except (OSError, ValueError, KeyError):
                pass
            time.sleep(0.05)
        seen['env'] = {p.name: process_environment(p.pid) for p in runner.group.processes}
        try:
            lease_domain_id(domain_id=domain).release()
            seen['leased'] = False
        except DomainTakenError:
            seen['leased'] = True
        _, stderr = second.communicate(timeout=120)
        seen['second'] = subprocess.CompletedProcess(second.args, second.returncode, '', stderr)

    thread = threading.Thread(target=inspect_while_stepping, daemon=True)
    thread.start()
    result = runner.run()
    thread.join(150.0)
    assert result.exit_code == 0, result.message
    assert result.domain_id == domain
    assert seen['leased'], f'ROS_DOMAIN_ID {domain} was not leased during the run'
    second = seen['second']
    assert second.returncode == EXIT_BAD_INPUT, second.stderr
    assert f'ROS_DOMAIN_ID {domain} is in use by another run' in second.stderr
    assert not (tmp_path / 'second').exists()  # refused before anything was written or started
    assert set(seen['env']) == set(result.pids)
    for name, env in seen['env'].items():
        assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST', name
        assert 'ROS_STATIC_PEERS' not in env, name
        assert env['ROS_DOMAIN_ID'] == str(domain), name
    for name in result.pids:
        log = (out / 'logs' / f'{name}.log').read_text()
        assert 'executor: EventsExecutor' in log, name
    lease_domain_id(domain_id=domain).release()  # released after the run


def test_invalid_user_domain_is_refused(tmp_path, monkeypatch):
    monkeypatch.setenv('ROS_DOMAIN_ID', 'seven')
    result = GraphRunner(replace(load_preset('short'), duration=1.0), tmp_path / 'run').run()
    assert result.exit_code == EXIT_BAD_INPUT
    assert "ROS_DOMAIN_ID must be an integer in 0..232, got 'seven'" in result.message
    assert result.pids == {} and not (tmp_path / 'run').exists()
