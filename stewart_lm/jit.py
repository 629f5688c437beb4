"""numba's ``njit`` when numba is installed, else the plain Python function (same code, slower); and the named
parameter records the kernels take.

Set ``STEWART_LM_NO_JIT=1`` to force the pure-Python path (tests use it to check both paths agree).
"""

from __future__ import annotations

import os
from collections import namedtuple
from collections.abc import Callable
from typing import Any

import numpy as np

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


class KernelRecord:
    """Named parameters of a kernel, passed as one argument: ``record = SERVO(kp_x=..., ...)``, and inside the
    kernel ``s = record[0]`` then ``s.kp_x``. With numba the argument is a one-element structured array (typed
    fields, passed as cheaply as any array; a record scalar or a namedtuple costs numba ~5 us a call to type),
    without numba a 1-tuple of a namedtuple (attribute access at Python speed). Fields are floats unless given
    as ``(dtype, shape)``; an array field is a mutable array in both (state a kernel updates in place)."""

    def __init__(self, name: str, *fields: str | tuple[str, Any, int]):
        self.fields = tuple(f if isinstance(f, tuple) else (f, np.float64, 0) for f in fields)
        self.names = tuple(f[0] for f in self.fields)
        self.dtype = np.dtype([(n, t, (s,)) if s else (n, t) for n, t, s in self.fields])
        self._tuple = namedtuple(name, self.names)

    def __call__(self, **values: Any):
        missing, unknown = set(self.names) - set(values), set(values) - set(self.names)
        if missing or unknown:
            raise TypeError(f"{self._tuple.__name__}: missing {sorted(missing)}, unknown {sorted(unknown)}")
        if HAVE_NUMBA:
            out = np.zeros(1, self.dtype)
            for name in self.names:
                out[name] = values[name]
            return out
        return (self._tuple(**{n: np.broadcast_to(np.asarray(values[n], t), (s,)).copy() if s else
                               np.asarray(values[n], t).item() for n, t, s in self.fields}),)


def fields(record):
    """A kernel record's values with attribute access in Python (``fields(plat.servo).kp_x``), not for a loop."""
    return record[0] if isinstance(record, tuple) else record.view(np.recarray)[0]


def replaced(record, **changes):
    """A copy of a kernel record with some fields changed (``replaced(plat.current_loop, u_max=1e6)``)."""
    if isinstance(record, tuple):
        return (record[0]._replace(**changes),)
    out = record.copy()
    for name, value in changes.items():
        out[name] = value
    return out
