#!/usr/bin/env bash
# Idempotent workspace setup: a venv in .venv with the pinned dependencies, then
# `colcon build --symlink-install` of every package in src/. Safe to run again.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
python_bin="${PYTHON:-python3}"
venv="$root/.venv"
stamp="$venv/.requirements.sha256"
want="$(cat requirements.txt constraints.txt | sha256sum | cut -d' ' -f1)"
if [ ! -x "$venv/bin/python" ]; then
  echo "[setup] creating venv in $venv"
  "$python_bin" -m venv "$venv"
fi
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "[setup] installing pinned requirements"
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check \
    -r requirements.txt -c constraints.txt
  echo "$want" > "$stamp"
fi
mkdir -p "$root/log"
echo "[setup] colcon build --symlink-install"
# colcon must run with the venv's Python so the installed entry points use it.
export PATH="$venv/bin:$PATH"
"$venv/bin/colcon" --log-base "$root/log" build --symlink-install \
  --base-paths "$root/src" --build-base "$root/build" --install-base "$root/install" \
  --event-handlers console_cohesion- summary- status- desktop_notification- terminal_title- \
  > "$root/log/colcon_build.txt" 2>&1 || { cat "$root/log/colcon_build.txt"; echo "[setup] colcon build failed" >&2; exit 1; }
# `cardiac` on the PATH of every shell that sources scripts/env.sh (it activates this venv);
# the node executables stay in install/<pkg>/lib/<pkg>, where `ros2 run` looks for them.
ln -sfn ../../install/heart_tracking_bringup/lib/heart_tracking_bringup/cardiac "$venv/bin/cardiac"
echo "[setup] ready: $(ls "$root/install" | grep -v -E '\.(sh|bash|zsh|ps1|py|dsv)$|COLCON_IGNORE' | tr '\n' ' ')"
