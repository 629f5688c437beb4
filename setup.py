"""ament_python package: `colcon build` on a ROS 2 install, `pip install -e .[ros,all,test]` in a venv."""

from glob import glob

from setuptools import find_packages, setup

package_name = "stewart_lm"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/config/manoeuvres", glob("config/manoeuvres/*.yaml")),
        ("share/" + package_name + "/config/aero", glob("config/aero/*.yaml")),
        ("share/" + package_name + "/config/campaigns", glob("config/campaigns/*.yaml")),
        ("share/" + package_name + "/config/drives", glob("config/drives/*.yaml") + glob("config/drives/*.eds")),
        ("share/" + package_name + "/config/motors", glob("config/motors/*.yaml")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py")),
    ],
    # Only what a ROS 2 install also provides as system packages: console scripts check these at start-up.
    install_requires=["setuptools", "numpy", "scipy", "PyYAML"],
    extras_require={
        "ros": ["ros-jazzy-rclpy[fastrtps]", "ros-jazzy-common-interfaces"],
        # msgpack: python-can's udp_multicast bus; pyarrow: campaign tables as Parquet; dask: reduced on a cluster
        "all": ["numba", "rosbags", "mcap", "matplotlib", "canopen", "python-can", "msgpack", "pyarrow",
                "dask[distributed]"],
        "test": ["pytest", "pytest-xdist", "ruff", "mcap-ros2-support", "hypothesis"],
    },
    python_requires=">=3.10",
    zip_safe=True,
    maintainer="stewart_lm developers",
    maintainer_email="stewart_lm@example.org",
    description="6-DOF motion platform with permanent-magnet linear motors: model, control, ROS 2 nodes",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "stewart-lm = stewart_lm.cli:main",
            "inverse_kinematics = stewart_lm.ros.inverse_kinematics:main",
            "controller = stewart_lm.ros.controller:main",
            "linear_motor = stewart_lm.ros.linear_motor:main",
            "bringup = stewart_lm.ros.bringup:main",
            "platform_sim = stewart_lm.ros.platform_sim:main",
            "forward_kinematics = stewart_lm.ros.forward_kinematics:main",
            "manoeuvre = stewart_lm.ros.manoeuvre:main",
            "free_flight = stewart_lm.ros.free_flight:main",
            "recorder = stewart_lm.ros.recorder:main",
            "player = stewart_lm.ros.player:main",
            "canopen_bus = stewart_lm.ros.canopen_bus:main",
            "can_rig = stewart_lm.ros.can_rig:main",
        ],
    },
)
