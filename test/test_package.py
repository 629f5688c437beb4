"""package.xml against what the code imports: every third-party module an executable, the launch file or a
test imports is a dependency of the right kind (rosdep keys checked against ros/rosdistro rosdep/python.yaml
at 8468e88, 2026-08-22), and what no rosdep key covers is named in the README's full-install section; every
console script resolves to a function; the CLI is reachable under colcon as ``ros2 run stewart_lm stewart-lm``."""

from __future__ import annotations

import ast
import importlib
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# module -> rosdep key (a ROS package's key is its own name)
ROSDEP = {"numpy": "python3-numpy", "scipy": "python3-scipy", "yaml": "python3-yaml",
          "matplotlib": "python3-matplotlib", "numba": "python3-numba", "rosbags": "python3-rosbags-pip",
          "pytest": "python3-pytest", "hypothesis": "python3-hypothesis", "PIL": "python3-pil",
          "canopen": "canopen-pip", "can": "python3-can"}
ROS_PACKAGES = {"rclpy", "builtin_interfaces", "geometry_msgs", "sensor_msgs", "std_msgs", "diagnostic_msgs",
                "rosgraph_msgs", "visualization_msgs", "std_srvs", "rcl_interfaces", "ament_index_python", "launch",
                "launch_ros", "lifecycle_msgs"}
PIP_ONLY = {"mcap": "mcap", "mcap_ros2": "mcap-ros2-support", "pyarrow": "pyarrow",  # module -> what pip installs
            "distributed": "dask[distributed]"}
LOCAL = {"stewart_lm", "ros_support", "stand_ins", "flights", "domains", "machine", "readme", "test_report",  # here,
         "closed_loop_table", "derivatives_table", "frequency_table", "workspace_map", "braking_probe",  # benchmarks/
         "recording_table", "results", "ripple_table", "free_flight_table", "campaign_table",  # the README tests
         "test_rig_world", "rig_flights"}  # the rig's references and flights, shared with tests and benchmarks
INDIRECT = {"python3-msgpack": "python-can's udp_multicast bus (the simulated CAN rig), imported by python-can"}


def imported(paths) -> set[str]:
    """Top-level names of every module imported (at any depth of the code) by the files in ``paths``."""
    names = set()
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names.update(alias.name.split(".")[0] for alias in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names.add(node.module.split(".")[0])
    return {n for n in names if n not in sys.stdlib_module_names and n not in LOCAL}


def depends(kind: str) -> dict[str, dict]:
    root = ET.parse(ROOT / "package.xml").getroot()
    return {e.text: e.attrib for e in root.iter(kind)}


def key(module: str) -> str | None:
    return module if module in ROS_PACKAGES else ROSDEP.get(module)


@pytest.mark.parametrize("files, kind", [
    (sorted((ROOT / "stewart_lm").rglob("*.py")) + sorted((ROOT / "launch").glob("*.py")), "exec_depend"),
    (sorted((ROOT / "test").glob("*.py")), "test_depend")], ids=["run", "test"])
def test_every_import_is_a_declared_dependency(files, kind):
    modules = imported(files)
    unknown = sorted(m for m in modules if key(m) is None and m not in PIP_ONLY)
    assert not unknown, f"imported but neither a rosdep key nor pip-only here: {unknown}"
    declared = set(depends("exec_depend")) | (set(depends("test_depend")) if kind == "test_depend" else set())
    missing = sorted(key(m) for m in modules if key(m) is not None and key(m) not in declared)
    assert not missing, f"imported, not in package.xml as {kind}: {missing}"
    section = re.search(r"## On a full ROS 2 install.*?(?=\n## |\Z)", (ROOT / "README.md").read_text(), re.S).group(0)
    unnamed = sorted(PIP_ONLY[m] for m in modules if m in PIP_ONLY and PIP_ONLY[m] not in section)
    assert not unnamed, f"pip-only, not named in the README's full-install section: {unnamed}"


def test_no_runtime_dependency_is_left_unused():
    used = {key(m) for m in imported(list((ROOT / "stewart_lm").rglob("*.py")) + list((ROOT / "launch").glob("*.py")))}
    assert sorted(set(depends("exec_depend")) - used - set(INDIRECT)) == []


def test_rclpy_has_the_events_executor_floor():
    assert depends("exec_depend")["rclpy"].get("version_gte") == "7.1.4"


def test_console_scripts_resolve_and_the_cli_is_one_of_them():
    text = (ROOT / "setup.py").read_text()
    scripts = dict(re.findall(r'"([\w-]+) = ([\w.]+:\w+)"', text))
    assert "stewart-lm" in scripts  # installed to lib/stewart_lm by setup.cfg: `ros2 run stewart_lm stewart-lm`
    assert "$base/lib/stewart_lm" in (ROOT / "setup.cfg").read_text()
    for name, target in scripts.items():
        module, func = target.split(":")
        if module.startswith("stewart_lm.ros"):
            pytest.importorskip("rclpy")
        assert callable(getattr(importlib.import_module(module), func)), name
