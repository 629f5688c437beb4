"""Pose references for simulation: sinusoids about the home pose (the paper's Fig. 6 inputs)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

# Fig. 6 drives the platform with sinusoidal pose curves; the paper gives no amplitudes, so these are ours:
# 20 mm in x, y, z and 3 degrees in roll, pitch, yaw, one DOF at a time or all at once.
FIG6_AMPLITUDES = np.array([0.02, 0.02, 0.02, np.radians(3.0), np.radians(3.0), np.radians(3.0)])
DOF_NAMES = ("x", "y", "z", "phi", "theta", "psi")


def sine_reference(home: np.ndarray, amplitude: np.ndarray, frequency: float,
                   phase: np.ndarray | float = 0.0) -> Callable[[np.ndarray], np.ndarray]:
    """pose(t) = home + amplitude sin(2 pi f t + phase), per DOF; vectorised over t."""
    home = np.asarray(home, float)
    amplitude = np.broadcast_to(np.asarray(amplitude, float), (6,))
    phase = np.broadcast_to(np.asarray(phase, float), (6,))

    def pose(t):
        tt = np.asarray(t, float)[..., None]
        return home + amplitude * np.sin(2.0 * np.pi * frequency * tt + phase)

    return pose


def single_dof(dof: str, amplitude: float) -> np.ndarray:
    """Amplitude vector exciting one DOF by name (x, y, z, phi, theta, psi)."""
    if dof not in DOF_NAMES:
        raise ValueError(f"DOF {dof!r}; allowed {', '.join(DOF_NAMES)}")
    a = np.zeros(6)
    a[DOF_NAMES.index(dof)] = amplitude
    return a
