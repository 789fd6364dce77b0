"""A sweep's result cache: a case's key (SHA-256 of its resolved experiment, its heart bag's
content, the run mode and the code version) and the store of one JSON file per key
(``sweep``'s module docstring, "Cache")."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import fields
import functools
import hashlib
import importlib.util
import json
import os
from pathlib import Path
from typing import Any

from .experiment import ExperimentError, config_dir
from .suite import Suite, SuiteCase

#: The workspace packages whose source is the code version of a result.
CODE_PACKAGES = (
    'heart_motion_pkg',
    'heart_tracking_bringup',
    'mpc_pkg',
    'regulator_pkg',
    'robot_sim_pkg',
    'tracking_common_pkg',
    'tracking_controller_pkg',
)
#: Bump when the record's layout changes (old cache entries then miss).
RECORD_VERSION = 2


def _hash_files(digest: Any, files: Iterable[Path], root: Path) -> None:
    for file in sorted(files):
        digest.update(str(file.relative_to(root)).encode())
        digest.update(b'\0')
        digest.update(hashlib.sha256(file.read_bytes()).digest())


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """SHA-256 over the source of every workspace package (as imported) and config/'s parameter
    and scenario files: a result computed by other code or other defaults never matches."""
    digest = hashlib.sha256()
    for package in CODE_PACKAGES:
        spec = importlib.util.find_spec(package)
        if spec is None or not spec.submodule_search_locations:
            raise ExperimentError(f'cannot find package {package} (source the workspace: . scripts/env.sh)')
        root = Path(next(iter(spec.submodule_search_locations)))
        digest.update(package.encode())
        _hash_files(digest, (p for p in root.rglob('*.py') if '__pycache__' not in p.parts), root)
    config = config_dir()
    _hash_files(digest, [*config.glob('*.yaml'), *config.glob('scenarios/*.yaml')], config)
    return digest.hexdigest()


@functools.lru_cache(maxsize=64)
def _bag_digest(bag: str, stamp: tuple[tuple[str, int, int], ...]) -> str:
    digest = hashlib.sha256()
    root = Path(bag)
    _hash_files(digest, (root / name for name, _, _ in stamp), root)
    return digest.hexdigest()


def bag_digest(bag: Path) -> str:
    """SHA-256 of a heart bag's files (names and content; memoized by size and mtime)."""
    if not bag.is_dir():
        raise ExperimentError(f'heart bag {bag} does not exist')
    stamp = tuple(
        (p.name, p.stat().st_size, p.stat().st_mtime_ns) for p in sorted(bag.iterdir()) if p.is_file()
    )
    return _bag_digest(str(bag), stamp)


def case_inputs(suite: Suite, case: SuiteCase, duration: float | None, overrides=()) -> dict[str, Any]:
    """Everything a case's result depends on, as a JSON-able mapping (what its key hashes)."""
    exp = suite.experiment(case, duration, overrides)
    experiment = {
        f.name: getattr(exp, f.name) for f in fields(exp) if f.name not in ('bag', 'name', 'controllers')
    }
    return {
        'record_version': RECORD_VERSION,
        'experiment': experiment,
        'bag_sha256': bag_digest(exp.bag),
        'run': 'graph' if case.graph else 'offline',
        'code': code_version(),
    }


def case_key(inputs: Mapping[str, Any]) -> str:
    return hashlib.sha256(json.dumps(inputs, sort_keys=True, default=str).encode()).hexdigest()


class Cache:
    """Results by key, one JSON file each (``None``: no cache)."""

    def __init__(self, root: Path | None):
        self.root = root

    def _path(self, key: str) -> Path:
        assert self.root is not None
        return self.root / key[:2] / f'{key}.json'

    def get(self, key: str) -> dict[str, Any] | None:
        if self.root is None:
            return None
        try:
            document = json.loads(self._path(key).read_text())
        except (OSError, ValueError):
            return None
        record = document.get('record') if isinstance(document, dict) else None
        return record if isinstance(record, dict) and record.get('key') == key else None

    def put(self, key: str, inputs: Mapping[str, Any], record: Mapping[str, Any]) -> None:
        if self.root is None:
            return
        path = self._path(key)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f'.tmp{os.getpid()}')
        tmp.write_text(json.dumps({'inputs': inputs, 'record': record}, indent=1, default=str))
        os.replace(tmp, path)  # atomic: an interrupted write leaves no half entry


def default_cache_dir() -> Path:
    """$CARDIAC_CACHE_DIR, else ~/.cache/cardiac/cases."""
    env = os.environ.get('CARDIAC_CACHE_DIR')
    return Path(env) if env else Path.home() / '.cache' / 'cardiac' / 'cases'
