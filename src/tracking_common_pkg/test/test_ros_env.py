"""Domain leases are exclusive (a user-given id too); the environment keeps DDS on loopback,
checked on the processes a ProcessGroup starts."""

import os
import subprocess
import sys
import time

import pytest

from tracking_common_pkg.ros_env import (
    LEASE_HOLDER_ENV,
    DomainTakenError,
    ProcessGroup,
    claim_domain,
    lease_domain_id,
    loopback_env,
    process_environment,
    ros_args,
)


def test_leases_are_exclusive_until_released():
    a = lease_domain_id(start=5)
    b = lease_domain_id(start=5)
    try:
        assert a.domain_id != b.domain_id
    finally:
        a.release()
        b.release()


def test_loopback_env_forces_localhost_with_a_domain():
    env = loopback_env(42, '/tmp/x', base={'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'PATH': '/bin'})
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['ROS_DOMAIN_ID'] == '42' and env['ROS_LOG_DIR'] == '/tmp/x'
    user = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET', 'ROS_DOMAIN_ID': '3', 'ROS_STATIC_PEERS': '10.0.0.2'}
    kept = loopback_env(None, base=user)
    # The user's domain is kept; their SUBNET and static peers are not (LOCALHOST always).
    assert kept['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST' and kept['ROS_DOMAIN_ID'] == '3'
    assert 'ROS_STATIC_PEERS' not in kept


def test_user_given_domain_is_leased_and_refused_when_taken():
    lease, domain = claim_domain('231', env={})
    try:
        assert lease is not None and domain == lease.domain_id == 231
        with pytest.raises(DomainTakenError, match='ROS_DOMAIN_ID 231 is in use by another run'):
            claim_domain(231, env={})
        # A child of the holder (the holder wrote the marker) uses it without a second lease.
        marked = lease.mark({})
        assert marked[LEASE_HOLDER_ENV] == f'231:{os.getpid()}'
        assert claim_domain('231', env=marked) == (None, 231)
        # ... but not a marker naming another process or another id.
        assert claim_domain('230', env={LEASE_HOLDER_ENV: '230:1'})[0] is not None
    finally:
        lease.release()
    with pytest.raises(ValueError, match=r'0\.\.232'):
        claim_domain('233', env={})
    with pytest.raises(ValueError, match=r'0\.\.232'):
        claim_domain('-1', env={})
    auto, domain = claim_domain('', env={})
    assert auto is not None and domain in range(1, 102)
    auto.release()


def test_lease_is_exclusive_across_processes():
    """Another process of ours holding a user's id refuses it here (flock across processes)."""
    holder = subprocess.Popen(
        [
            sys.executable,
            '-c',
            'import sys, time; from tracking_common_pkg.ros_env import lease_domain_id as l; '
            'x = l(domain_id=229); print("held", flush=True); time.sleep(30)',
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == 'held'
        with pytest.raises(DomainTakenError):
            lease_domain_id(domain_id=229)
    finally:
        holder.kill()
        holder.wait()
    lease_domain_id(domain_id=229).release()  # free once the holder is gone


@pytest.mark.ros
def test_started_processes_run_on_localhost_with_the_events_executor(tmp_path):
    """Read /proc/<pid>/environ of a node a ProcessGroup started from a user environment with
    SUBNET and static peers: LOCALHOST, no peers, the leased domain; its log names the
    EventsExecutor, and HEART_TRACKING_EXECUTOR=single really changes it (the line is not canned)."""
    lease = lease_domain_id()
    base = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='SUBNET', ROS_STATIC_PEERS='192.168.1.7')
    try:
        for executor, env_extra in (
            ('EventsExecutor', {}),
            ('SingleThreadedExecutor', {'HEART_TRACKING_EXECUTOR': 'single'}),
        ):
            env = loopback_env(lease.domain_id, tmp_path / 'ros_log', base={**base, **env_extra})
            with ProcessGroup(env, tmp_path / executor) as group:
                proc = group.start_node('heart_motion_pkg', 'frequency_estimator')
                deadline = time.monotonic() + 30.0
                while 'executor:' not in proc.log_tail():
                    assert proc.poll() is None and time.monotonic() < deadline, proc.log_tail()
                    time.sleep(0.1)
                started = process_environment(proc.pid)
                assert f'executor: {executor}' in proc.log_tail()
                assert started['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
                assert 'ROS_STATIC_PEERS' not in started
                assert started['ROS_DOMAIN_ID'] == str(lease.domain_id)
                assert group.stop(proc) == 0
    finally:
        lease.release()


def test_ros_args_render_parameters():
    args = ros_args('n', {'a': 1.0, 'b': True, 'c': [0.0, 1.5], 'd': '', 'e': 'x y'}, ['p.yaml'])
    assert args == [
        '--ros-args',
        '-r',
        '__node:=n',
        '--params-file',
        'p.yaml',
        '-p',
        'a:=1.0',
        '-p',
        'b:=true',
        '-p',
        'c:=[0.0,1.5]',
        '-p',
        "d:=''",
        '-p',
        "e:='x y'",
    ]
