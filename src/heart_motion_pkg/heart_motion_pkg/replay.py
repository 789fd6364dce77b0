"""What ``heart_source`` publishes, without ROS: for the offline core loop and tests.

``load_recording`` picks the bag or the scenario exactly as the node's parameters do, and
``source_stream`` applies the node's transformations (stamps shifted so the first sample is at
t = 0, rest position added), so an offline loop fed from here sees the node's samples bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tracking_common_pkg.core import HeartSamples

from .heart_bag import HeartBagError, HeartRecording, read_heart_bag
from .heart_bag_tool import recording_from_scenario
from .scenario_file import load_scenario


class HeartSourceError(RuntimeError):
    """A bag, scenario or parameter the source cannot run with (the node exits non-zero)."""


@dataclass(frozen=True)
class SourceStream:
    """The samples as published: stamps [ns] from 0, positions in the base frame [m].

    Attributes:
        stamps_ns: (n,) int64, first = 0.
        positions: (n, 3) measured POI = recording + rest position [m].
        truth_positions: (n, 3) or None, noise-free POI + rest position [m].
        truth_frequencies: (n, 2) or None, true [w_r, w_c] [rad/s].
        name: source name (bag directory name or scenario file stem), /heart/end_of_data frame_id.
        dropped_non_finite: samples the bag reader dropped (NaN/inf).
    """

    stamps_ns: np.ndarray
    positions: np.ndarray
    truth_positions: np.ndarray | None
    truth_frequencies: np.ndarray | None
    name: str
    dropped_non_finite: int = 0

    @property
    def samples(self) -> HeartSamples:
        return HeartSamples(self.stamps_ns, self.positions)


DEFAULT_BAG = 'benchmark_heart'


def bundled_bags_dir() -> Path | None:
    """share/heart_motion_pkg/bags, the heart bags installed with this package (None if not installed)."""
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory('heart_motion_pkg')) / 'bags'
    except (ImportError, LookupError):
        return None


def resolve_bag_path(bag_path: str) -> str:
    """``bag_path`` as given if it exists (relative to the working directory), else the bundled
    bag of that name (``bags/short_heart`` or ``short_heart`` -> share/heart_motion_pkg/bags/...);
    '' is the bundled benchmark bag. Unchanged when neither exists (the reader names it)."""
    path = Path(bag_path or DEFAULT_BAG).expanduser()
    if bag_path and (path.is_absolute() or path.exists()):
        return bag_path
    share = bundled_bags_dir()
    parts = path.parts
    if share is not None and parts and (len(parts) == 1 or (len(parts) == 2 and parts[0] == 'bags')):
        candidate = share / parts[-1]
        if (candidate / 'metadata.yaml').is_file():
            return str(candidate)
    return bag_path or str(path)


def load_recording(bag_path: str = '', scenario_path: str = '') -> HeartRecording:
    """The recording named by at most one of the two (``HeartSourceError`` names the parameter);
    neither: the bundled benchmark bag; a relative bag path not found in the working directory:
    the bundled bag of that name (``resolve_bag_path``)."""
    if bag_path and scenario_path:
        raise HeartSourceError(
            "set exactly one of the parameters 'bag_path' and 'scenario_path' "
            f'(got bag_path={bag_path!r}, scenario_path={scenario_path!r})'
        )
    if not scenario_path:
        bag_path = resolve_bag_path(bag_path)
        try:
            return read_heart_bag(bag_path)
        except HeartBagError as exc:
            raise HeartSourceError(f"parameter 'bag_path': {exc}") from None
    try:
        return recording_from_scenario(load_scenario(scenario_path))
    except ValueError as exc:
        raise HeartSourceError(f"parameter 'scenario_path': {exc}") from None


def source_stream(bag_path: str = '', scenario_path: str = '', rest_position=(0.0, 0.0, 0.0)) -> SourceStream:
    """Load as ``heart_source`` does and return what it publishes."""
    rest = np.asarray(rest_position, dtype=float)
    if rest.shape != (3,) or not np.all(np.isfinite(rest)):
        raise HeartSourceError(
            f"parameter 'rest_position' must be three finite numbers [m], got {np.asarray(rest_position).tolist()}"
        )
    rec = load_recording(bag_path, scenario_path)
    name = Path(resolve_bag_path(bag_path)).name if not scenario_path else Path(scenario_path).stem
    return SourceStream(
        stamps_ns=rec.stamps_ns - rec.stamps_ns[0],
        positions=rec.positions + rest,
        truth_positions=None if rec.truth_positions is None else rec.truth_positions + rest,
        truth_frequencies=rec.truth_frequencies,
        name=name,
        dropped_non_finite=int(rec.dropped_non_finite),
    )
