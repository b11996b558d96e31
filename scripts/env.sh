# shellcheck shell=bash
# Set up this shell for the stock ROS 2 tools (the ros2 CLI, rqt, a sourced Jazzy install) beside ift-ros:
#
#     source scripts/env.sh
#
# - AMENT_PREFIX_PATH gets this checkout's .venv in front (keeping a sourced ROS install's entries), so the ament
#   index finds ift_ros_msgs: `ros2 interface show ift_ros_msgs/srv/Tune` works;
# - PATH gets .venv/bin in front (ift-ros, and the venv's python with rclpy);
# - ROS_AUTOMATIC_DISCOVERY_RANGE defaults to LOCALHOST, as ift-ros's own processes use;
# - FASTRTPS_DEFAULT_PROFILES_FILE names the project's Fast DDS profile, unless a profile file is set already.
#   The stock tools then run rmw_fastrtps's own LOCALHOST (shared memory among its transports); the ift-ros
#   processes started from this shell switch to the loopback profile (UDPv4 on 127.0.0.1, no shared memory, see
#   ift_ros/ros_env.py), and the two reach each other over UDPv4.
# Sourcing it twice changes nothing more. A value set before sourcing is kept (the discovery range, the profile).
_ift_ros_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)"
if [ ! -x "$_ift_ros_root/.venv/bin/python" ]; then
    echo "scripts/env.sh: $_ift_ros_root/.venv is missing: run scripts/setup first" >&2
fi
_ift_ros_prepend() {  # _ift_ros_prepend VAR ENTRY: put ENTRY first on the path list VAR, once
    local current="${!1:-}" rest=""
    local IFS=":"
    for p in $current; do
        [ -n "$p" ] && [ "$p" != "$2" ] && rest="${rest:+$rest:}$p"
    done
    export "$1=$2${rest:+:$rest}"
}
_ift_ros_prepend AMENT_PREFIX_PATH "$_ift_ros_root/.venv"
_ift_ros_prepend PATH "$_ift_ros_root/.venv/bin"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
if [ -z "${FASTRTPS_DEFAULT_PROFILES_FILE:-}" ] && [ -z "${FASTDDS_DEFAULT_PROFILES_FILE:-}" ]; then
    export FASTRTPS_DEFAULT_PROFILES_FILE="$_ift_ros_root/ift_ros/ros/fastdds_profile.xml"
fi
unset -f _ift_ros_prepend
unset _ift_ros_root
