"""ROS domains for the tests: every test process (a pytest-xdist worker too) takes its own band of domain ids,
so that graphs run side by side never meet: the process's own domain, and more for the flights it runs beside
each other (``spare``). Localhost-only discovery keeps them off the network."""

from __future__ import annotations

import os
import random

BAND = 100  # domain ids per worker: gw0 takes 1-99, gw1 101-199 (Fast DDS allows up to 232)


def band() -> range:
    """This process's domain ids: its xdist worker's band (gwN: N * BAND + 1 ...), or the first."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    index = int(worker[2:]) if worker[2:].isdigit() else 0
    return range(index * BAND + 1, index * BAND + BAND)


def own() -> int:
    """A domain of this process's band, picked at random (another session of the suite on the machine is
    unlikely to pick the same)."""
    return random.Random(f"{os.getpid()}-{os.times().elapsed}").choice(band())


def spare(count: int) -> list[int]:
    """``count`` domains of this band other than this process's own (ROS_DOMAIN_ID), for graphs run beside it."""
    mine = int(os.environ.get("ROS_DOMAIN_ID", "-1"))
    return random.Random(f"{os.getpid()}-{os.times().elapsed}").sample([d for d in band() if d != mine], count)
