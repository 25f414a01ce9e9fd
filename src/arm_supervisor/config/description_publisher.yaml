# The arm's URDF on /robot_description (arm_description description_publisher; std_msgs/String,
# reliable + transient local). urdf_file '' = the installed REP 103 URDF
# (share/arm_description/urdf/armlab_arm.urdf, generated from config/arm.yaml at build time).
description_publisher:
  ros__parameters:
    urdf_file: ''
