#!/usr/bin/env bash
# Lint, type-check the ROS-free cores, then every test of the workspace (core, node and system tests), on loopback DDS.
# Extra arguments go to pytest, e.g. `scripts/run_tests.sh -m "not ros"` or `-k estimator`.
# pytest runs on 2 workers (pytest-xdist), each test file on one worker (its module fixtures, e.g.
# a graph run shared by its tests, run once); every DDS test leases its own ROS_DOMAIN_ID, so the
# workers never share a domain. `-n 0` runs them in this one process, `-n 4` on four workers.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
# shellcheck disable=SC1091
. "$root/scripts/env.sh"
echo "[tests] ruff check"
ruff check .
ruff format --check . > /dev/null || { ruff format --check . | tail -20; echo "[tests] run 'ruff format .'" >&2; exit 1; }
echo "[tests] mypy (cores, configured in pyproject.toml)"
mypy || { echo "[tests] mypy found type errors in the cores" >&2; exit 1; }
echo "[tests] pytest"
exec python -m pytest -q -ra --durations=12 -n 2 --dist loadfile "$@"  # the 12 slowest tests are listed: keep the command lean
