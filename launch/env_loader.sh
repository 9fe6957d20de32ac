#!/bin/sh
# env-loader of the machines in launch/machines.launch: the environment of a roslaunch child
# that the launching host starts on this host over SSH.
#
#   env_loader.sh [--master URI] [--master-host HOST] [--address ADDRESS] COMMAND [ARGS...]
#
#   --master URI        the launching host's ROS_MASTER_URI (roslaunch also passes its own)
#   --master-host HOST  where the master runs, as this host reaches it: replaces a loopback
#                       host (localhost, 127.x) in the URI, so the child does not look for the
#                       master on itself
#   --address ADDRESS   this host's address as the others reach it: ROS_IP for an IPv4
#                       address, ROS_HOSTNAME for a name (unless already set in the environment)
#
# Sources the workspace this script belongs to, then runs COMMAND. When the SSH session ends
# (the launching roslaunch died or gave up), the command is stopped too: a failed remote start
# leaves nothing running here.
set -eu

master="${ROS_MASTER_URI:-http://localhost:11311}"
master_host=""
address=""
while [ $# -gt 0 ]; do
  case "$1" in
    --master) master="$2"; shift 2 ;;
    --master-host) master_host="$2"; shift 2 ;;
    --address) address="$2"; shift 2 ;;
    --) shift; break ;;
    *) break ;;
  esac
done
[ $# -gt 0 ] || { echo "env_loader.sh: no command to run" >&2; exit 2; }

workspace="$(cd "$(dirname "$0")/.." && pwd)"
# shellcheck source=launch/ros_address.sh
. "$workspace/launch/ros_address.sh"
export ROS_MASTER_URI="$master"
[ -z "$master_host" ] || ros_master_on "$master_host"
ros_own_address "$address"

if [ ! -f "$workspace/devel/setup.sh" ]; then
  echo "env_loader.sh: $workspace is not built (run ./catkin_ws.sh build there)" >&2
  exit 1
fi
# setup.sh reads unset variables.
set +u
# shellcheck disable=SC1091
. "$workspace/devel/setup.sh"
set -u
export TELEIMPEDANCE_ROOT="$workspace"
export PATH="$workspace/.venv/bin:$PATH"

# roslaunch keeps the session's stdin open while it runs: its end means the launching host is
# gone. (An asynchronous command's stdin is /dev/null unless redirected: hence fd 3.)
exec 3<&0
"$@" </dev/null &
child=$!
(cat <&3 >/dev/null 2>&1; kill -TERM "$child" 2>/dev/null) &
watcher=$!
rc=0
wait "$child" || rc=$?
kill "$watcher" 2>/dev/null || true
exit "$rc"
