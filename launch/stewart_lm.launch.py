"""Full ROS 2 installs: the simulated platform as `stewart-lm sim` starts it, in a namespace if given.

    ros2 launch stewart_lm stewart_lm.launch.py real_time_factor:=1.0 duration:=0.0 namespace:=rig_a

The drives run in <namespace>/actuator_<j> (their index from there); ``bringup`` configures the drives and
the controller, then activates them (drives first); platform_sim starts simulated time once all are active.
A namespaced platform keeps its simulated time on <namespace>/clock.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription


def nodes(context):
    config = os.path.join(get_package_share_directory("stewart_lm"), "config")
    files = [os.path.join(config, "platform.yaml"), os.path.join(config, "graph.yaml")]
    ns = "/" + context.perform_substitution(LaunchConfiguration("namespace")).strip("/")
    clock = [("/clock", ns.rstrip("/") + "/clock")] if ns != "/" else []
    sim = {"real_time_factor": LaunchConfiguration("real_time_factor"), "duration": LaunchConfiguration("duration")}

    def node(executable, namespace=ns, parameters=files):
        return Node(package="stewart_lm", executable=executable, name=executable, namespace=namespace,
                    parameters=parameters, remappings=clock)

    return [node("platform_sim", parameters=[*files, sim]), node("inverse_kinematics"), node("controller"),
            node("forward_kinematics"), node("bringup"),
            *(node("linear_motor", namespace=f"{ns.rstrip('/')}/actuator_{j}") for j in range(1, 7))]


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("real_time_factor", default_value="1.0"),
        DeclareLaunchArgument("duration", default_value="0.0"),
        DeclareLaunchArgument("namespace", default_value="", description="the platform's namespace, e.g. rig_a"),
        OpaqueFunction(function=nodes),
    ])
