"""Keep every ROS process on loopback with its own domain, and start/stop node processes by PID.

Used by the runner (``cardiac``) and by the pytest fixtures in ``tracking_common_pkg.testing``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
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
_LOCK_DIR = Path(os.environ.get('TMPDIR', '/tmp')) / 'heart_tracking_domain_locks'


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


def lease_domain_id(start: int | None = None) -> DomainLease:
    """Take a ROS_DOMAIN_ID no other process of ours holds (tests and runs may go concurrently)."""
    _LOCK_DIR.mkdir(parents=True, exist_ok=True)
    ids = list(DOMAIN_RANGE)
    offset = (os.getpid() if start is None else start) % len(ids)
    for domain_id in ids[offset:] + ids[:offset]:
        handle = open(_LOCK_DIR / f'{domain_id}.lock', 'w')  # noqa: SIM115 - held until release()
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        return DomainLease(domain_id, handle)
    raise RuntimeError(f'no free ROS_DOMAIN_ID in {DOMAIN_RANGE} (locks in {_LOCK_DIR})')


def loopback_env(
    domain_id: int | None, log_dir: str | os.PathLike | None = None, base: Mapping[str, str] | None = None
) -> dict[str, str]:
    """An environment for ROS processes: loopback discovery, the given domain, unbuffered output.

    A ``ROS_AUTOMATIC_DISCOVERY_RANGE`` or ``ROS_DOMAIN_ID`` already in ``base`` is kept only when
    ``domain_id`` is None (the user chose them).
    """
    env = dict(os.environ if base is None else base)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if domain_id is not None:
        env['ROS_DOMAIN_ID'] = str(domain_id)
        env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env.pop('ROS_STATIC_PEERS', None) if env.get('ROS_AUTOMATIC_DISCOVERY_RANGE') == 'LOCALHOST' else None
    env.setdefault('OMP_NUM_THREADS', '1')
    env['PYTHONUNBUFFERED'] = '1'
    env.setdefault('RCUTILS_COLORIZED_OUTPUT', '0')
    if log_dir is not None:
        env['ROS_LOG_DIR'] = str(log_dir)
    return env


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

    def stop(self, proc: ManagedProcess, timeout: float = 5.0) -> int:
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

    def stop_all(self, timeout: float = 5.0) -> dict[str, int]:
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
