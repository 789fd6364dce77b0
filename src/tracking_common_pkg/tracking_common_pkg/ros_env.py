"""Keep every ROS process on loopback with its own domain, and start/stop node processes by PID.

Used by the runner (``cardiac``) and by the pytest fixtures in ``tracking_common_pkg.testing``.
"""

from __future__ import annotations

from collections.abc import Mapping, MutableMapping, Sequence
from dataclasses import dataclass, field
import fcntl
import os
from pathlib import Path
import signal
import subprocess
import time
from typing import IO

#: Domain ids handed out here (Linux port ranges allow 0..101 with the default participant range).
DOMAIN_RANGE = range(1, 102)
#: Every ROS_DOMAIN_ID a user may give (ROS 2 accepts 0..232 on Linux).
USER_DOMAIN_RANGE = range(0, 233)
_LOCK_DIR = Path(os.environ.get('TMPDIR', '/tmp')) / 'heart_tracking_domain_locks'
#: Where Fast DDS looks for its XML profiles: Fast DDS 2.x (ROS 2 Jazzy) reads the first, 3.x the second.
DDS_PROFILES_ENV = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')


class DomainTakenError(RuntimeError):
    """A user-given ROS_DOMAIN_ID is leased by another run or test of ours on this machine."""


class DomainLease:
    """An exclusive ROS_DOMAIN_ID on this machine, held through an flock until ``release()``."""

    def __init__(self, domain_id: int, handle: IO) -> None:
        self.domain_id = domain_id
        self._handle = handle

    def release(self) -> None:
        if self._handle is not None:
            fcntl.flock(self._handle, fcntl.LOCK_UN)
            self._handle.close()
            self._handle = None

    def mark(self, env: MutableMapping[str, str]) -> MutableMapping[str, str]:
        """Record in ``env`` that this process holds the lease (children then do not re-lease it)."""
        env[LEASE_HOLDER_ENV] = f'{self.domain_id}:{os.getpid()}'
        return env


def _try_lock(domain_id: int) -> DomainLease | None:
    _LOCK_DIR.mkdir(parents=True, exist_ok=True)
    handle = open(_LOCK_DIR / f'{domain_id}.lock', 'w')  # noqa: SIM115 - held until release()
    try:
        fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.close()
        return None
    return DomainLease(domain_id, handle)


def lease_domain_id(start: int | None = None, *, domain_id: int | str | None = None) -> DomainLease:
    """Take a ROS_DOMAIN_ID no other process of ours holds (tests and runs may go concurrently).

    With ``domain_id`` (a user's choice, e.g. their ``ROS_DOMAIN_ID``) exactly that id is leased:
    ``ValueError`` if it is not an integer in 0..232, ``DomainTakenError`` if another run or test
    of ours holds it (two experiments on one domain would answer each other's ``/clock``).
    """
    if domain_id is not None:
        text = str(domain_id).strip()
        if not text.isdigit() or int(text) not in USER_DOMAIN_RANGE:
            raise ValueError(f'ROS_DOMAIN_ID must be an integer in 0..232, got {domain_id!r}')
        lease = _try_lock(int(text))
        if lease is None:
            raise DomainTakenError(
                f'ROS_DOMAIN_ID {int(text)} is in use by another run or test of this workspace on this '
                f'machine (lock {_LOCK_DIR / f"{int(text)}.lock"}); choose another id, or unset '
                'ROS_DOMAIN_ID to get a free one'
            )
        return lease
    ids = list(DOMAIN_RANGE)
    offset = (os.getpid() if start is None else start) % len(ids)
    for candidate in ids[offset:] + ids[:offset]:
        lease = _try_lock(candidate)
        if lease is not None:
            return lease
    raise RuntimeError(f'no free ROS_DOMAIN_ID in {DOMAIN_RANGE} (locks in {_LOCK_DIR})')


#: ``<domain id>:<pid>``: the process ``pid`` (a pytest session, a runner) holds the lease of that
#: domain for the processes it starts; set by ``DomainLease.mark``.
LEASE_HOLDER_ENV = 'HEART_TRACKING_DOMAIN_LEASE'


def _ancestors(pid: int) -> list[int]:
    chain = []
    while pid > 1 and len(chain) < 64:
        chain.append(pid)
        try:
            pid = int(Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()[1])
        except (OSError, ValueError, IndexError):
            break
    return chain


def lease_held_for_us(domain_id: int, env: Mapping[str, str] | None = None) -> bool:
    """True if ``LEASE_HOLDER_ENV`` says this process or one of its ancestors leased ``domain_id``."""
    text = (os.environ if env is None else env).get(LEASE_HOLDER_ENV, '')
    domain, _, holder = text.partition(':')
    if not (domain.isdigit() and holder.isdigit()) or int(domain) != domain_id:
        return False
    return int(holder) in _ancestors(os.getpid())


def claim_domain(
    requested: int | str | None, env: Mapping[str, str] | None = None
) -> tuple[DomainLease | None, int]:
    """The domain for a run: ``(lease or None, domain_id)``.

    ``requested`` None or '' -> a free leased id. A user-given id is leased too, unless the
    environment says an ancestor of ours (the pytest fixture, a ``cardiac compare``) leased it
    for us; ``ValueError`` if it is not 0..232, ``DomainTakenError`` if another run holds it.
    """
    text = '' if requested is None else str(requested).strip()
    if not text:
        lease = lease_domain_id()
        return lease, lease.domain_id
    if text.isdigit() and lease_held_for_us(int(text), env):
        return None, int(text)
    lease = lease_domain_id(domain_id=text)
    return lease, lease.domain_id


def dds_profiles_file() -> Path:
    """The graph's Fast DDS profiles: share/tracking_common_pkg/config/fastdds_profiles.xml (a
    100 ms writer heartbeat, so a sample a lagging reader lost is resent within 0.1 s, not 3 s)."""
    from ament_index_python.packages import get_package_share_directory

    path = Path(get_package_share_directory('tracking_common_pkg')) / 'config' / 'fastdds_profiles.xml'
    if not path.is_file():
        raise FileNotFoundError(f'{path}: the Fast DDS profiles are not installed (run scripts/setup.sh)')
    return path


def use_dds_profiles(env: MutableMapping[str, str]) -> MutableMapping[str, str]:
    """Point Fast DDS at ``dds_profiles_file()`` in ``env`` (``os.environ`` before ``rclpy.init``,
    or a child's environment), unless a profiles file of the user's is set there already."""
    if not any(env.get(name) for name in DDS_PROFILES_ENV):
        path = str(dds_profiles_file())
        for name in DDS_PROFILES_ENV:
            env[name] = path
    return env


def loopback_env(
    domain_id: int | None, log_dir: str | os.PathLike | None = None, base: Mapping[str, str] | None = None
) -> dict[str, str]:
    """An environment for ROS processes: loopback discovery, the given domain, unbuffered output.

    ``ROS_AUTOMATIC_DISCOVERY_RANGE`` is always ``LOCALHOST`` and ``ROS_STATIC_PEERS`` is removed,
    whatever ``base`` says (the developers' guide: every process we start stays on this machine;
    a user's ``SUBNET`` is not honoured). A ``ROS_DOMAIN_ID`` in ``base`` is kept only when
    ``domain_id`` is None. Fast DDS uses the graph's profiles (``use_dds_profiles``) unless
    ``base`` names a profiles file of its own.
    """
    env = dict(os.environ if base is None else base)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_STATIC_PEERS', None)
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('OMP_NUM_THREADS', '1')
    env['PYTHONUNBUFFERED'] = '1'
    use_dds_profiles(env)
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    if log_dir is not None:
        env['ROS_LOG_DIR'] = str(log_dir)
    return env


def process_environment(pid: int) -> dict[str, str]:
    """The environment a running process was started with (``/proc/<pid>/environ``, Linux)."""
    raw = Path(f'/proc/{pid}/environ').read_bytes()
    pairs = (item.split(b'=', 1) for item in raw.split(b'\0') if b'=' in item)
    return {k.decode(errors='replace'): v.decode(errors='replace') for k, v in pairs}


def ros_args(
    node_name: str | None = None,
    params: Mapping[str, object] | None = None,
    params_files: Sequence[str | os.PathLike] = (),
) -> list[str]:
    """``--ros-args`` for a node: parameter files first, then single overrides (``-p name:=value``)."""
    args = ['--ros-args']
    if node_name:
        args += ['-r', f'__node:={node_name}']
    for path in params_files:
        args += ['--params-file', str(path)]
    for name, value in (params or {}).items():
        args += ['-p', f'{name}:={_param_text(value)}']
    return args


def _param_text(value: object) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(_param_text(v) for v in value) + ']'
    if isinstance(value, str):
        return f"'{value}'" if value == '' or any(c in value for c in ' :,[]') else value
    return str(value)


def package_executable(package: str, executable: str) -> Path:
    """Path of ``lib/<package>/<executable>`` found through the ament index, as ``ros2 run`` does."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = Path(get_package_prefix(package))
    except PackageNotFoundError:
        raise FileNotFoundError(
            f"package '{package}' is not in the ament index (AMENT_PREFIX_PATH); "
            'build the workspace with scripts/setup.sh and source scripts/env.sh'
        ) from None
    path = prefix / 'lib' / package / executable
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f"no executable '{executable}' in package '{package}' ({path})")
    return path


@dataclass
class ManagedProcess:
    """One node process we started (its own process group, output to a log file)."""

    name: str
    argv: list[str]
    log_path: Path
    popen: subprocess.Popen = field(repr=False)

    @property
    def pid(self) -> int:
        return self.popen.pid

    def poll(self) -> int | None:
        return self.popen.poll()

    def log_tail(self, lines: int = 30) -> str:
        try:
            text = self.log_path.read_text(errors='replace').splitlines()
        except OSError:
            return ''
        return '\n'.join(text[-lines:])


# A stopped node's shutdown budget (``node_main.run_node``), here beside the runner's stop below,
# which must outlast it (this module does not import rclpy; node_main imports these).

#: At shutdown, longest wait (all publishers together) for the subscribers' acknowledgement [s].
#: A sample a lagging reader lost in transport is repaired after the writer's next periodic
#: heartbeat: 0.1 s with the graph's Fast DDS profiles (``use_dds_profiles``), 3 s with
#: Fast DDS's default (``WriterTimes.heartbeat_period``), which a user's own profiles file may
#: keep; longer than that. With 2 s and the default, heart_source exited first (seen: the niced
#: recorder of a lockstep run on a loaded 2-core machine lost the last 53 of 644 /heart/poi
#: samples, exit 4).
SHUTDOWN_ACK_TIMEOUT_S = 5.0

#: Longest time the teardown after it may take (the executor's shutdown, ``destroy_node``,
#: ``rclpy.try_shutdown``; normally well under 0.1 s) before every thread's traceback is written
#: to stderr and the process exits with code 1 [s]. The node's messages are acknowledged by then
#: (and its stats written, unless the executor's shutdown is what hangs); a middleware teardown
#: that hangs (seen once, on a 2-core machine running two graphs: the process ignored SIGINT and
#: SIGTERM until the runner's SIGKILL, 7 s, with nothing in its log) then fails its run at once
#: and says where it hung.
TEARDOWN_TIMEOUT_S = 2.0

#: How long a SIGINT'ed node may take to exit by itself before SIGTERM: its whole shutdown budget
#: (``SHUTDOWN_ACK_TIMEOUT_S`` for quotas and acknowledgements, then ``TEARDOWN_TIMEOUT_S``) and
#: 1 s to spare, 8 s. At 5 s (the acknowledgement budget alone) a node that waited it out was
#: SIGTERMed just before its warning and stats (CI-like load: the estimator's /heart/frequencies
#: quota, 'frequency_estimator failed at shutdown (exit code -15)').
STOP_TIMEOUT_S = SHUTDOWN_ACK_TIMEOUT_S + TEARDOWN_TIMEOUT_S + 1.0


class ProcessGroup:
    """Start node processes and always stop every one of them (by PID, nothing else)."""

    def __init__(self, env: Mapping[str, str], log_dir: str | os.PathLike) -> None:
        self.env = dict(env)
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.processes: list[ManagedProcess] = []

    def start(self, name: str, argv: Sequence[str | os.PathLike]) -> ManagedProcess:
        log_path = self.log_dir / f'{name}.log'
        log = open(log_path, 'wb')  # noqa: SIM115 - owned by the child
        argv = [str(a) for a in argv]
        popen = subprocess.Popen(
            argv,
            env=self.env,
            stdout=log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
        log.close()
        proc = ManagedProcess(name, argv, log_path, popen)
        self.processes.append(proc)
        return proc

    def start_node(
        self,
        package: str,
        executable: str,
        *,
        name: str | None = None,
        params: Mapping[str, object] | None = None,
        params_files: Sequence[str | os.PathLike] = (),
    ) -> ManagedProcess:
        argv = [package_executable(package, executable), *ros_args(name, params, params_files)]
        return self.start(name or executable, argv)

    def crashed(self) -> list[ManagedProcess]:
        """Processes that exited with a non-zero code."""
        return [p for p in self.processes if p.poll() not in (None, 0)]

    def stop(self, proc: ManagedProcess, timeout: float = STOP_TIMEOUT_S) -> int:
        """SIGINT (the node's own shutdown path), then SIGTERM, then SIGKILL; returns the exit code."""
        for sig, wait in ((signal.SIGINT, timeout), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
            if proc.poll() is not None:
                break
            try:
                os.killpg(proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                proc.popen.wait(wait)
            except subprocess.TimeoutExpired:
                continue
        # Reap anything of the node's own group (the wheels re-exec Python once at start-up).
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        code = proc.popen.wait()
        return code

    def stop_many(self, procs: Sequence[ManagedProcess], timeout: float = STOP_TIMEOUT_S) -> dict[str, int]:
        """``stop`` several processes at once: SIGINT to all first (they shut down in parallel,
        each waiting for its subscribers' acknowledgement), then ``stop`` each within what is left
        of ``timeout``; returns their exit codes by name."""
        for proc in procs:
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGINT)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + timeout
        for proc in procs:  # no second SIGINT: one during the interpreter's exit would kill it (-2)
            try:
                proc.popen.wait(max(deadline - time.monotonic(), 0.0))
            except subprocess.TimeoutExpired:
                pass
        return {p.name: self.stop(p, 0.1) for p in procs}  # reaps; escalates only what is still alive

    def stop_all(self, timeout: float = STOP_TIMEOUT_S) -> dict[str, int]:
        return {p.name: self.stop(p, timeout) for p in reversed(self.processes)}

    def wait(self, proc: ManagedProcess, timeout: float) -> int | None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            code = proc.poll()
            if code is not None:
                return code
            time.sleep(0.05)
        return None

    def __enter__(self) -> ProcessGroup:
        return self

    def __exit__(self, *exc) -> None:
        self.stop_all()
