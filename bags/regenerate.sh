#!/usr/bin/env bash
# Regenerate the bundled heart bags from their scenarios (deterministic: same bytes every time).
# Usage (from anywhere):  bash bags/regenerate.sh
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
. "$root/scripts/env.sh"
for name in benchmark_heart short_heart; do
  rm -rf "$root/bags/$name"
  python -m heart_motion_pkg.heart_bag_tool generate "$root/config/scenarios/$name.yaml" "$root/bags/$name"
done
