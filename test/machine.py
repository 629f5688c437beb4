"""The machine shared by the suite's processes (pytest-xdist workers): a wall-clock figure is not measured while
another test loads every core at once (``alone``)."""

from __future__ import annotations

import fcntl
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

LOCK = Path(tempfile.gettempdir()) / "stewart_lm_suite_alone.lock"


@contextmanager
def alone() -> Iterator[None]:
    """Held by one process of the machine at a time (an exclusive ``flock``): around a wall-clock run whose
    figures follow the load, and around a burst of worker processes (a parallel reduction) that would load it."""
    with open(LOCK, "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)
