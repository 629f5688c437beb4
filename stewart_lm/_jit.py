"""numba's ``njit`` when numba is installed, else the plain Python function (same code, slower).

Set ``STEWART_LM_NO_JIT=1`` to force the pure-Python path (tests use it to check both paths agree).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

HAVE_NUMBA = False
if os.environ.get("STEWART_LM_NO_JIT", "") not in ("1", "true", "yes"):
    try:
        import numba

        HAVE_NUMBA = True
    except ImportError:  # numba is optional: fall back to Python
        pass


def njit(func: Callable[..., Any]) -> Callable[..., Any]:
    """Compile ``func`` in nopython mode with an on-disk cache, or return it unchanged without numba."""
    if HAVE_NUMBA:
        return numba.njit(cache=True, fastmath=False)(func)
    return func
