"""``node_main``: what ``run_node`` does before spinning, checked in a fresh interpreter (no rclpy
context is created here)."""

import subprocess
import sys

PROBE = """
import gc, time
import numpy, rclpy, scipy.linalg  # what every node imports
from tracking_common_pkg.node_main import freeze_setup_objects
start = time.perf_counter(); gc.collect(); before = time.perf_counter() - start
frozen = freeze_setup_objects()
start = time.perf_counter(); gc.collect(); after = time.perf_counter() - start
print(frozen, len(gc.get_objects()), before, after)
"""


def test_the_setup_objects_leave_the_collectors_scans():
    """The imports alone make tens of thousands of tracked objects, which every full collection
    scanned (17-23 ms measured); frozen, the collector tracks almost none of them and a full
    collection scans only what comes after (timings printed, not asserted: a shared machine)."""
    out = subprocess.run(
        [sys.executable, '-c', PROBE], capture_output=True, text=True, timeout=120, check=True
    )
    frozen, tracked, before, after = out.stdout.split()
    assert int(frozen) > 20_000, out.stdout
    assert int(tracked) < 0.05 * int(frozen), out.stdout
    print(
        f'full collection {float(before) * 1e3:.1f} ms before the freeze, {float(after) * 1e3:.2f} ms after'
    )
