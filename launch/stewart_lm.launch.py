"""Full ROS 2 installs: the simulated platform as `stewart-lm sim` starts it.

    ros2 launch stewart_lm stewart_lm.launch.py real_time_factor:=1.0 duration:=0.0
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription


def generate_launch_description():
    config = os.path.join(get_package_share_directory("stewart_lm"), "config")
    files = [os.path.join(config, "platform.yaml"), os.path.join(config, "graph.yaml")]
    rtf = LaunchConfiguration("real_time_factor")
    duration = LaunchConfiguration("duration")
    nodes = [
        Node(package="stewart_lm", executable="platform_sim", name="platform_sim",
             parameters=[*files, {"real_time_factor": rtf, "duration": duration}]),
        Node(package="stewart_lm", executable="inverse_kinematics", name="inverse_kinematics", parameters=files),
        Node(package="stewart_lm", executable="controller", name="controller", parameters=files),
        Node(package="stewart_lm", executable="forward_kinematics", name="forward_kinematics", parameters=files),
    ]
    nodes += [Node(package="stewart_lm", executable="linear_motor", name="linear_motor", namespace=f"actuator_{j}",
                   parameters=[*files, {"actuator": j}]) for j in range(1, 7)]
    return LaunchDescription([
        DeclareLaunchArgument("real_time_factor", default_value="1.0"),
        DeclareLaunchArgument("duration", default_value="0.0"),
        *nodes,
    ])
