"""Per-node message counters written to the node's ``stats_file`` at shutdown (JSON).

Format (docs/architecture.md, "Parameters shared across nodes")::

    {"node": "...", "published": {topic: n}, "received": {topic: n}, "counters": {name: n}}

The runner compares every publisher's counts with the recorder's to prove nothing was lost.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping
import json
import os
from pathlib import Path


class NodeStats:
    """Message and event counters of one node."""

    def __init__(self, node_name: str) -> None:
        self.node_name = node_name
        self.published: Counter[str] = Counter()
        self.received: Counter[str] = Counter()
        self.counters: Counter[str] = Counter()

    def as_dict(self, extra_counters: Mapping[str, int] | None = None) -> dict:
        counters = dict(self.counters)
        counters.update({k: int(v) for k, v in (extra_counters or {}).items()})
        return {
            'node': self.node_name,
            'published': dict(self.published),
            'received': dict(self.received),
            'counters': counters,
        }

    def write(self, path: str | os.PathLike, extra_counters: Mapping[str, int] | None = None) -> None:
        write_stats_file(path, self.as_dict(extra_counters))


def write_stats_file(path: str | os.PathLike, stats: Mapping) -> None:
    """Write a stats document atomically (a reader never sees half a file); no-op without a path."""
    if not path:
        return
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_suffix(target.suffix + '.tmp')
    tmp.write_text(json.dumps(stats, indent=1, sort_keys=True))
    os.replace(tmp, target)


def read_stats(path: str | os.PathLike) -> dict:
    """The stats document at ``path`` (the format above).

    Raises:
        OSError: no such file (yet); ``ValueError`` (``json.JSONDecodeError``): not a stats document.
    """
    return json.loads(Path(path).read_text())
