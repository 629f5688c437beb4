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
        if not os.environ.get("NUMBA_CACHE_DIR"):
            # numba checks a cached function against its own file only; a change in a callee of another module
            # would load a stale binary. So the cache folder is keyed by a hash of the sources of every module
            # that compiles kernels (a kernel calls only kernels; keep the constants it reads in those modules).
            import hashlib
            from pathlib import Path

            digest = hashlib.sha1()
            for source in sorted(Path(__file__).parent.glob("*.py")):
                text = source.read_bytes()
                if b"njit" in text:
                    digest.update(text)
            base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache"))
            numba.config.CACHE_DIR = str(base / "stewart_lm" / f"numba-{digest.hexdigest()[:16]}")
    except ImportError:  # numba is optional: fall back to Python
        pass


def njit(func: Callable[..., Any]) -> Callable[..., Any]:
    """Compile ``func`` in nopython mode with an on-disk cache, or return it unchanged without numba."""
    if HAVE_NUMBA:
        return numba.njit(cache=True, fastmath=False)(func)
    return func
