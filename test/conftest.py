"""Every test run gets its own ROS_DOMAIN_ID and localhost-only discovery, so parallel runs never meet."""

import os
import random
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))  # the README tables' scripts

os.environ["ROS_DOMAIN_ID"] = str(random.Random(f"{os.getpid()}-{os.times().elapsed}").randint(1, 200))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROS_LOCALHOST_ONLY", None)
