"""Domain leases are exclusive (a user-given id too); the environment keeps DDS on loopback,
checked on the processes a ProcessGroup starts."""

import os
from pathlib import Path
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET

import pytest

from tracking_common_pkg.ros_env import (
    DDS_PROFILES_ENV,
    LEASE_HOLDER_ENV,
    DomainTakenError,
    ProcessGroup,
    claim_domain,
    dds_profiles_file,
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


def test_loopback_env_points_fast_dds_at_the_graphs_profiles_unless_the_user_has_one():
    env = loopback_env(42, base={'PATH': '/bin'})
    path = dds_profiles_file()
    assert all(env[name] == str(path) for name in DDS_PROFILES_ENV)
    # The installed file is Fast DDS XML whose default writer heartbeats every 100 ms.
    ns = {'dds': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    writer = ET.parse(path).getroot().find('dds:profiles/dds:data_writer', ns)
    assert writer is not None and writer.get('is_default_profile') == 'true'
    period = writer.find('dds:times/dds:heartbeatPeriod', ns)
    assert period is not None
    seconds = (
        int(period.findtext('dds:sec', namespaces=ns))
        + int(period.findtext('dds:nanosec', namespaces=ns)) * 1e-9
    )
    assert seconds == pytest.approx(0.1)
    for name in DDS_PROFILES_ENV:  # a profiles file of the user's (either variable) is kept as it is
        kept = loopback_env(42, base={name: '/home/me/my_profiles.xml'})
        assert kept[name] == '/home/me/my_profiles.xml'
        assert all(name == other or other not in kept for other in DDS_PROFILES_ENV)


# A reliable KEEP_ALL writer and reader as the graph's topics are (topics.STREAM_QOS); the writer
# calls use_dds_profiles(os.environ) before rclpy.init as every node's main does (node_main).
_WRITER = """
import os, sys, time
from pathlib import Path
import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from tracking_common_pkg.ros_env import use_dds_profiles
n, flags, profile = int(sys.argv[1]), Path(sys.argv[2]), sys.argv[3] == 'profile'
if profile:
    use_dds_profiles(os.environ)
rclpy.init()
node = rclpy.create_node('lossy_writer')
qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
pub = node.create_publisher(String, 'burst', qos)
while pub.get_subscription_count() == 0:
    time.sleep(0.02)
(flags / 'matched').touch()
while not (flags / 'go').exists():
    time.sleep(0.01)
for i in range(n):
    pub.publish(String(data=str(i)))
(flags / 'published').touch()
time.sleep(30.0)
"""
_READER = """
import signal, sys, time
import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
n = int(sys.argv[1])
rclpy.init()
node = rclpy.create_node('lagging_reader')
got = set()
qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
node.create_subscription(String, 'burst', lambda m: got.add(m.data), qos)
# Wall time spent waiting with nothing to take after SIGCONT: the repair, not our callbacks. (Not
# before: then the reader waits for the writer to start, seconds on a loaded machine, which once
# made this "3.6 s of" a 0.33 s repair and padded the default's wait.)
resumed = None
def on_continue(signum, frame):
    global resumed
    resumed = time.monotonic()
signal.signal(signal.SIGCONT, on_continue)
idle = 0.0
while len(got) < n:
    before, t = len(got), time.monotonic()
    rclpy.spin_once(node, timeout_sec=0.05)
    if resumed is not None and t >= resumed and len(got) == before:
        idle += time.monotonic() - t
print(f'all {n} idle {idle!r} at {time.time()!r}', flush=True)
"""


def _repair_delay_s(env: dict[str, str], flags: Path, profile: bool, n: int = 3000) -> tuple[float, float]:
    """Seconds from resuming a reader that was stopped (SIGSTOP) during a burst of ``n`` small
    samples until it holds all of them, and of those the seconds it waited with nothing to take:
    the samples its full shared-memory port dropped come back only when the writer's heartbeat
    makes it ask for them (the rest is its callbacks, as slow as the machine is loaded)."""
    flags.mkdir()
    reader = subprocess.Popen(
        [sys.executable, '-c', _READER, str(n)],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    writer = subprocess.Popen(
        [sys.executable, '-c', _WRITER, str(n), str(flags), 'profile' if profile else 'default'],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 30.0
        while not (flags / 'matched').exists():
            assert time.monotonic() < deadline and writer.poll() is None and reader.poll() is None
            time.sleep(0.05)
        time.sleep(0.3)
        reader.send_signal(signal.SIGSTOP)
        (flags / 'go').touch()
        while not (flags / 'published').exists():
            assert time.monotonic() < deadline and writer.poll() is None
            time.sleep(0.01)
        time.sleep(0.3)
        resumed = time.time()
        reader.send_signal(signal.SIGCONT)
        out, _ = reader.communicate(timeout=30.0)
        assert reader.returncode == 0 and out.startswith(f'all {n} idle '), out
        return float(out.split()[-1]) - resumed, float(out.split()[3])
    finally:
        for proc in (reader, writer):
            if proc.poll() is None:
                proc.send_signal(signal.SIGCONT)
                proc.kill()
                proc.wait()


@pytest.mark.ros
def test_a_lagging_reader_gets_every_lost_sample_back_within_a_second_or_two(tmp_path):
    """The graph's Fast DDS profiles at work: with them, a reader that stalled through a burst
    has every sample 0.4-0.8 s after it resumes, all of it its callbacks (it waited 0.0 s with
    nothing to take, measured); with Fast DDS's default 3 s heartbeat it had them after 5.7-6.1 s,
    5.2-5.5 s of it waiting for the writer's heartbeats, which is what stalled lockstep runs and
    shutdowns on a loaded machine."""
    lease = lease_domain_id()
    try:
        env = loopback_env(lease.domain_id, tmp_path / 'ros_log')
        for name in DDS_PROFILES_ENV:
            env.pop(name)  # the writer sets them itself, as node_main does, or keeps the default
        with_profiles = _repair_delay_s(env, tmp_path / 'profile', profile=True)
        default = _repair_delay_s(env, tmp_path / 'default', profile=False)
    finally:
        lease.release()
    # The waits, not the totals: on a loaded 2-core machine the reader's callbacks alone took
    # 2-3 s more (CI-like load: 4.15 s in all with the profiles, 7.61 s without).
    (total, waited), (default_total, default) = with_profiles, default
    report = f'waited {waited:.2f} s of {total:.2f} s with the profiles, {default:.2f} s of {default_total:.2f} s without'
    assert waited < 1.0, report  # ten of the profiles' 0.1 s heartbeats
    # Most of one default 3 s heartbeat at least (measured 5.0-5.5 s, once 2.57 s with three busy
    # loops on the two cores): fewer means the burst lost nothing and the check above proves nothing.
    assert default > 2.0, report + ': the burst lost nothing?'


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
                assert started['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(dds_profiles_file())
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
