"""The whole graph of the move on a full ROS 2 install: ``ros2 launch arm_supervisor move.launch.py``.

The same nodes and parameters as ``ros2 run arm_supervisor graph`` (the process manager used where
launch is not available): recorder, daq_bridge (simulated arm, lockstep), fem_feedforward,
dbm_feedforward, each with ``config/<node>.yaml`` of this package, then the supervisor
``move``; when ``move`` exits the launch shuts down (the recorder finalises its bag on SIGINT).

Arguments: ``plant:=physics|table2``, ``feedforward:=none|fem|dbm``, ``timing:=lockstep|realtime``,
``out:=DIR`` (the bag is DIR/bag; default runs/launch), ``models_file:=FILE`` (DBM models; default
Table 2 of the paper; use config/physics_models.yaml of this package for the physics plant).
The comparison report is written afterwards with ``ros2 run arm_supervisor compare DIR/bag``.
"""

from __future__ import annotations

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution, PythonExpression
from launch_ros.actions import Node


def _config(node: str) -> str:
    return os.path.join(get_package_share_directory("arm_supervisor"), "config", f"{node}.yaml")


def generate_launch_description() -> LaunchDescription:
    """Launch recorder, bridge (with its servo), FEM, DBM and move, with the graph's parameters."""
    plant = LaunchConfiguration("plant")
    feedforward = LaunchConfiguration("feedforward")
    timing = LaunchConfiguration("timing")
    out = LaunchConfiguration("out")
    models_file = LaunchConfiguration("models_file")
    table2 = os.path.join(get_package_share_directory("arm_dbm_model"), "config", "table2.yaml")

    recorder = Node(package="arm_supervisor", executable="recorder", name="recorder", output="screen",
                    parameters=[_config("recorder"), {"output": PathJoinSubstitution([out, "bag"])}])
    description = Node(package="arm_description", executable="description_publisher",
                       name="description_publisher", output="screen",
                       parameters=[_config("description_publisher")])
    bridge = Node(package="arm_daq_bridge", executable="daq_bridge", name="daq_bridge", output="screen",
                  parameters=[_config("daq_bridge"), {"backend": "sim", "plant": plant, "timing": timing,
                                                         "feedforward": feedforward}])
    fem = Node(package="arm_fem_model", executable="fem_feedforward", name="fem_feedforward", output="screen",
               parameters=[_config("fem_feedforward")])
    dbm = Node(package="arm_dbm_model", executable="dbm_feedforward", name="dbm_feedforward", output="screen",
               parameters=[_config("dbm_feedforward"), {"models_file": models_file}])
    move = Node(package="arm_supervisor", executable="move", name="move", output="screen",
                parameters=[_config("move"), {
                    "summary_file": PathJoinSubstitution([out, "summary.json"]),
                    "wait_for_recorder": True,
                    "lookahead": PythonExpression(["60.0 if '", timing, "' == 'lockstep' else 0.5"]),
                }])
    return LaunchDescription([
        DeclareLaunchArgument("plant", default_value="physics", choices=["physics", "table2"],
                              description="simulated plant"),
        DeclareLaunchArgument("feedforward", default_value="none", choices=["none", "fem", "dbm"],
                              description="feedforward the bridge's servo adds to its PI"),
        DeclareLaunchArgument("timing", default_value="lockstep", choices=["lockstep", "realtime"],
                              description="bridge timing"),
        DeclareLaunchArgument("out", default_value=os.path.join("runs", "launch"),
                              description="output folder (bag in OUT/bag)"),
        DeclareLaunchArgument("models_file", default_value=table2, description="DBM models file"),
        recorder, description, bridge, fem, dbm, move,
        RegisterEventHandler(OnProcessExit(target_action=move, on_exit=[EmitEvent(event=Shutdown(
            reason="move finished"))])),
    ])
