# Source this file to use the built workspace in a shell:  . scripts/env.sh
# It activates the venv, sources the colcon install space and keeps DDS on loopback.
_ws_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)"
# shellcheck disable=SC1091
. "$_ws_root/.venv/bin/activate"
# colcon's setup scripts reference unset variables; source them leniently.
_ws_had_u=0; case $- in *u*) _ws_had_u=1; set +u;; esac
# shellcheck disable=SC1091
. "$_ws_root/install/local_setup.bash"
[ "$_ws_had_u" = 1 ] && set -u
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST  # always: nothing we start leaves this machine
unset ROS_STATIC_PEERS
export OMP_NUM_THREADS="${OMP_NUM_THREADS:-1}"
unset _ws_had_u
