#!/usr/bin/env bash
# Regenerate the bundled heart bags (deterministic: same bytes every time): the synthetic ones from
# their scenarios, the recorded phantom from bags/sources/measuresPhantom.mat (MIT, see README.md).
# Usage (from anywhere):  bash bags/regenerate.sh
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
. "$root/scripts/env.sh"
for name in benchmark_heart short_heart human_rest pig_ventilated tachycardia apnoea video_rate_25hz; do
  rm -rf "$root/bags/$name"
  python -m heart_motion_pkg.heart_bag_tool generate "$root/config/scenarios/$name.yaml" "$root/bags/$name"
done
rm -rf "$root/bags/phantom_heart_p0_25hz"
python -m heart_motion_pkg.heart_bag_tool import "$root/bags/sources/measuresPhantom.mat" \
  "$root/bags/phantom_heart_p0_25hz" --variable measures --point 0 --rate 25 --units mm --centre mean \
  --description "$(cat "$root/bags/sources/phantom_heart_p0_25hz.txt")"
