"""``node_main``: what ``run_node`` does before spinning, checked in a fresh interpreter (no rclpy
context is created here)."""

import subprocess
import sys
import time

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


TEARDOWN = """
import sys, time
import rclpy
from tracking_common_pkg import node_main
calls = []
class Executor:
    def shutdown(self, timeout_sec):
        calls.append('executor.shutdown')
        if sys.argv[1] == 'hang':
            time.sleep(30)  # a middleware teardown that never returns
class Node:
    def get_name(self):
        return 'probe'
    def destroy_node(self):
        calls.append('node.destroy_node')
rclpy.try_shutdown = lambda: calls.append('rclpy.try_shutdown')
node_main.teardown(Executor(), Node(), timeout_s=0.5)
time.sleep(1.0)  # the watchdog must not fire after a teardown that finished
print(' '.join(calls))
"""


def _teardown(mode: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-c', TEARDOWN, mode], capture_output=True, text=True, timeout=60)


def test_teardown_shuts_the_executor_down_before_the_node_then_the_context():
    """The executor unregisters its middleware callbacks while the node's entities exist: its
    shutdown comes first, then ``destroy_node``, then the context; exit 0 and no traceback."""
    out = _teardown('ok')
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ['executor.shutdown', 'node.destroy_node', 'rclpy.try_shutdown']
    assert 'Traceback' not in out.stderr and 'Thread' not in out.stderr, out.stderr


def test_a_hanging_teardown_exits_1_with_every_threads_traceback():
    """A teardown past its bound (0.5 s here) writes where it hung and exits 1 at once, instead
    of ignoring SIGINT and SIGTERM until a SIGKILL with nothing in the node's log."""
    start = time.monotonic()
    out = _teardown('hang')
    elapsed = time.monotonic() - start
    assert out.returncode == 1, (out.returncode, out.stderr)
    assert elapsed < 15.0, elapsed  # the hang would last 30 s
    assert 'Timeout (0:00:00.500000)!' in out.stderr, out.stderr
    assert 'in shutdown' in out.stderr and 'in teardown' in out.stderr, out.stderr
    assert out.stdout == '', out.stdout  # nothing after the hang ran
