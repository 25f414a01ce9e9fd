# Source this file: the network rule for every ROS process armlab starts (docs/DESIGN.md section 3).
# DDS discovery stays on this machine, on a domain of its own.
export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
if [ -z "${ROS_DOMAIN_ID:-}" ]; then
  # A domain of its own: derived from the user id, in 1..100 (0 is everyone's default).
  export ROS_DOMAIN_ID=$(( ( $(id -u) % 100 ) + 1 ))
fi
export RMW_IMPLEMENTATION=${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}
# The discovery range limits announcements, not who can connect: the Fast DDS profile binds the
# UDP receive sockets to loopback only (arm_supervisor/config/fastdds_discovery.xml, docs/DEPLOY.md
# for two hosts). A profile already set (e.g. the two-host one) is kept.
if [ -z "${FASTRTPS_DEFAULT_PROFILES_FILE:-}" ] && [ "$RMW_IMPLEMENTATION" = rmw_fastrtps_cpp ]; then
  _armlab_root=$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)
  export FASTRTPS_DEFAULT_PROFILES_FILE="$_armlab_root/src/arm_supervisor/config/fastdds_discovery.xml"
  unset _armlab_root
fi
