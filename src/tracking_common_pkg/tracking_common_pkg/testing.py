"""pytest plugin (loaded by the workspace's pyproject.toml): ROS processes on loopback, always stopped.

Fixtures:
    ros_env      -- environment dict with a leased ROS_DOMAIN_ID, LOCALHOST discovery and a
                    temporary ROS_LOG_DIR; also applied to this process's os.environ. It names
                    this process as the lease's holder (``LEASE_HOLDER_ENV``), so a runner or
                    ``cardiac`` started by the test uses the domain without leasing it again.
    ros_processes -- a ``ProcessGroup`` whose processes are stopped at teardown whatever happens.
"""

from __future__ import annotations

import os

import pytest

from .ros_env import LEASE_HOLDER_ENV, ProcessGroup, lease_domain_id, loopback_env

# Nothing in a test session may leave loopback, even code that never asks for a fixture.
os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.setdefault('OMP_NUM_THREADS', '1')


@pytest.fixture(scope='session', autouse=True)
def _session_domain():
    """A domain for in-process rclpy use during the whole session."""
    lease = lease_domain_id()
    os.environ['ROS_DOMAIN_ID'] = str(lease.domain_id)
    lease.mark(os.environ)
    yield lease.domain_id
    lease.release()


@pytest.fixture
def ros_env(tmp_path, monkeypatch):
    lease = lease_domain_id()
    log_dir = tmp_path / 'ros_log'
    log_dir.mkdir()
    env = loopback_env(lease.domain_id, log_dir)
    lease.mark(env)
    for key in ('ROS_DOMAIN_ID', 'ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_LOG_DIR', LEASE_HOLDER_ENV):
        monkeypatch.setenv(key, env[key])
    yield env
    lease.release()


@pytest.fixture
def ros_processes(ros_env, tmp_path):
    group = ProcessGroup(ros_env, tmp_path / 'process_logs')
    try:
        yield group
    finally:
        group.stop_all()


def assert_config_error(proc, node: str, *fragments: str, timeout: float = 30.0) -> str:
    """``proc`` (a started node) refused its configuration as ``run_node`` defines it: exit code
    exactly 2, ``[<node>] invalid configuration: ...`` naming every fragment (the parameter, the
    file), no traceback. Returns the log."""
    import time

    deadline = time.monotonic() + timeout
    while proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    log = proc.log_path.read_text(errors='replace')
    assert proc.poll() == 2, f'{node}: exit code {proc.poll()}, expected 2\n{log}'
    lines = [line for line in log.splitlines() if line.startswith(f'[{node}] invalid configuration: ')]
    assert len(lines) == 1, f'no "[{node}] invalid configuration:" line\n{log}'
    for fragment in fragments:
        assert fragment in lines[0], f'{fragment!r} not in {lines[0]!r}'
    assert 'Traceback' not in log, log
    return log
