# Source this file: the network rule for every ROS process armlab starts (DESIGN.md section 3).
# DDS discovery stays on this machine, on a domain of its own.
export ROS_AUTOMATIC_DISCOVERY_RANGE=${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}
if [ -z "${ROS_DOMAIN_ID:-}" ]; then
  # A domain of its own: derived from the user id, in 1..100 (0 is everyone's default).
  export ROS_DOMAIN_ID=$(( ( $(id -u) % 100 ) + 1 ))
fi
export RMW_IMPLEMENTATION=${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}
