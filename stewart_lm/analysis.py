"""Signal analysis shared by tests, benchmarks and reports: sine fits, gain and phase."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class SineFit:
    amplitude: float
    phase: float  # [rad], y ~ offset + amplitude sin(2 pi f t + phase)
    offset: float
    residual_rms: float


def fit_sine(t: np.ndarray, y: np.ndarray, frequency: float) -> SineFit:
    """Least-squares fit of offset + a sin(w t) + b cos(w t) at a known frequency."""
    w = 2.0 * math.pi * frequency
    A = np.column_stack([np.ones_like(t), np.sin(w * t), np.cos(w * t)])
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    res = y - A @ coef
    return SineFit(float(math.hypot(coef[1], coef[2])), float(math.atan2(coef[2], coef[1])), float(coef[0]),
                   float(np.sqrt(np.mean(res * res))))


def gain_and_lag(t: np.ndarray, reference: np.ndarray, response: np.ndarray, frequency: float) -> tuple[float, float]:
    """(amplitude ratio, phase lag [rad], positive when the response lags) at one frequency."""
    r = fit_sine(t, reference, frequency)
    y = fit_sine(t, response, frequency)
    lag = (r.phase - y.phase + math.pi) % (2.0 * math.pi) - math.pi
    return y.amplitude / r.amplitude, lag
