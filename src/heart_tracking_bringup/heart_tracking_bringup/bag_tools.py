"""``cardiac bag info | play``: what ``ros2 bag info`` and ``ros2 bag play`` would do here.

``info`` reads only the summary section of the bag's MCAP file(s) with the ``mcap`` library
(schemas, channels and the statistics record: per-channel message counts, first and last log
time), so it takes milliseconds on any bag: no message is read or decoded.

``play`` republishes every topic of the bag (serialized bytes, as recorded) at the recorded pace
of its log times, scaled by ``rate``, with each topic's QoS from the graph contract (or reliable
keep-all for other topics). Needs ROS_DOMAIN_ID of the graph you want to feed.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
import sys

from mcap.exceptions import McapError
from mcap.reader import make_reader


class BagError(ValueError):
    """A bag that cannot be summarized; the message names the bag and what is wrong."""


@dataclass(frozen=True)
class ChannelSummary:
    topic: str
    msgtype: str
    message_count: int


@dataclass(frozen=True)
class BagSummary:
    """What the MCAP summary sections of a bag say (log times in ns)."""

    path: Path
    message_count: int
    start_ns: int
    last_ns: int
    channels: tuple[ChannelSummary, ...]


def mcap_files(path: Path) -> list[Path]:
    """The MCAP file(s) of a rosbag2 bag directory, or ``path`` itself if it is an MCAP file."""
    if not path.exists():
        raise BagError(f'bag {path} does not exist')
    files = [path] if path.is_file() else sorted(path.glob('*.mcap'))
    if not files:
        raise BagError(f'bag {path} holds no .mcap file')
    return files


def _file_summary(file: Path):
    try:
        with file.open('rb') as stream:
            reader = make_reader(stream)
            reader.get_header()  # checks the leading magic
            summary = reader.get_summary()
    except (McapError, ValueError, OSError) as exc:
        raise BagError(f'{file} is not a readable MCAP file (truncated, or not closed?): {exc}') from None
    if summary is None or summary.statistics is None:
        raise BagError(f'{file} has no MCAP summary/statistics section (recording not closed?)')
    return summary


def read_summary(path: Path) -> BagSummary:
    """Summarize a bag from the summary sections of its MCAP file(s), without reading messages.

    Raises:
        BagError: the bag does not exist, holds no MCAP file, or a file is corrupt or unfinished.
    """
    channels: list[ChannelSummary] = []
    total, start, last = 0, None, None
    for file in mcap_files(path):
        summary = _file_summary(file)
        stats = summary.statistics
        for channel in summary.channels.values():
            schema = summary.schemas.get(channel.schema_id)
            channels.append(
                ChannelSummary(
                    channel.topic,
                    schema.name if schema is not None else '?',
                    int(stats.channel_message_counts.get(channel.id, 0)),
                )
            )
        if stats.message_count:
            total += stats.message_count
            start = stats.message_start_time if start is None else min(start, stats.message_start_time)
            last = stats.message_end_time if last is None else max(last, stats.message_end_time)
    start = 0 if start is None else start
    return BagSummary(path, total, start, start if last is None else last, tuple(channels))


def bag_info(path: Path) -> str:
    """The ``ros2 bag info``-like text of a bag (see :func:`read_summary`).

    Duration and end follow rosbag2's metadata (as ``rosbags`` reports them): the end is 1 ns
    after the last message, so a bag of messages at 0 .. 8 s lasts 8.000000001 s.
    """
    info = read_summary(path)
    end_ns = info.last_ns + 1 if info.message_count else info.start_ns
    lines = [
        f'bag:       {path}',
        f'messages:  {info.message_count}',
        f'duration:  {(end_ns - info.start_ns) * 1e-9:.3f} s',
        f'start:     {info.start_ns * 1e-9:.9f} s',
        f'end:       {end_ns * 1e-9:.9f} s',
        'topics:',
    ]
    width = max((len(c.topic) for c in info.channels), default=0)
    for channel in sorted(info.channels, key=lambda c: c.topic):
        lines.append(f'  {channel.topic.ljust(width)}  {channel.message_count:8d}  {channel.msgtype}')
    return '\n'.join(lines)


def play(
    path: Path,
    rate: float = 1.0,
    topics: list[str] | None = None,
    loop: bool = False,
    clock: float = 0.0,
) -> int:
    """``cardiac bag play``: the ``bag_player`` node run as ``ros2 bag play`` runs: each message's
    recorded bytes at the pace of its log time x ``rate``, ``loop`` until Ctrl-C / SIGTERM,
    ``clock`` [Hz] > 0 also the bag's time on /clock; exits 0 after the last message (or on
    Ctrl-C / SIGTERM), 2 for a bad bag or option."""
    if not path.exists():
        print(f'cardiac bag play: bag {path} does not exist', file=sys.stderr)
        return 2
    if not rate > 0.0:
        print(f'cardiac bag play: --rate must be positive, got {rate}', file=sys.stderr)
        return 2
    if not clock >= 0.0:
        print(f'cardiac bag play: --clock must be >= 0 Hz, got {clock}', file=sys.stderr)
        return 2
    from .bag_player import main as player_main

    args = ['--ros-args', '-p', f'bag_path:={path}', '-p', f'rate:={float(rate)!r}']
    args += [
        '-p',
        f'clock_rate:={float(clock)!r}',
        '-p',
        f'loop:={str(loop).lower()}',
        '-p',
        'exit_when_done:=true',
    ]
    if topics:
        args += ['-p', f'topics:={",".join(topics)}']
    return player_main(['cardiac_bag_play', *args])
