"""Every test process gets its own ROS_DOMAIN_ID (its band when pytest-xdist runs several: test/domains.py) and
localhost-only discovery, so graphs run side by side never meet; the README's table scripts are importable."""

import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))  # the README tables' scripts
sys.path.insert(0, str(Path(__file__).resolve().parent))

import domains  # noqa: E402

os.environ["ROS_DOMAIN_ID"] = str(domains.own())
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)


def pytest_collection_modifyitems(items):
    """The files with slow tests first, each file's tests kept together and in order: pytest-xdist hands out
    whole files (``--dist=loadfile``) in this order, and the long ones started last would be the run's tail."""
    slow = {item.path for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: item.path not in slow)  # stable: the order within each group stands
