# shellcheck shell=sh
# Sourced by launch/env_loader.sh and catkin_ws.sh: where the master is and what this host is
# called, for nodes on two machines (launch/machines.launch).

# is_loopback ADDRESS: true for "", localhost and 127.x.
is_loopback() {
  case "$1" in "" | localhost | 127.*) return 0 ;; *) return 1 ;; esac
}

# ros_master_on HOST: export ROS_MASTER_URI (default http://localhost:11311) with a loopback
# host replaced by HOST, so another host does not look for the master on itself.
ros_master_on() {
  _uri="${ROS_MASTER_URI:-http://localhost:11311}"
  _rest="${_uri#*://}"
  _host="${_rest%%[:/]*}"
  is_loopback "$_host" || { export ROS_MASTER_URI="$_uri"; return 0; }
  export ROS_MASTER_URI="${_uri%%://*}://$1${_rest#"$_host"}"
}

# ros_own_address ADDRESS: export ROS_IP (an IPv4 address) or ROS_HOSTNAME (a name) so the nodes
# here advertise an address the other host reaches; nothing when one of them is set already or
# ADDRESS is loopback.
ros_own_address() {
  is_loopback "$1" && return 0
  [ -z "${ROS_IP:-}" ] && [ -z "${ROS_HOSTNAME:-}" ] || return 0
  case "$1" in
    *[!0-9.]*) export ROS_HOSTNAME="$1" ;;
    *) export ROS_IP="$1" ;;
  esac
}
