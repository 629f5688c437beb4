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


def dominant_frequency(t: np.ndarray, y: np.ndarray) -> float:
    """The frequency [Hz] of the strongest sinusoid in ``y(t)`` (samples in time order, not necessarily
    uniform): the peak of the Hann-windowed spectrum of ``y`` resampled uniformly, refined by the
    frequency that minimises the residual of a sine fit within one bin of the peak (golden section)."""
    from scipy.optimize import minimize_scalar

    if t.size < 8 or np.ptp(t) <= 0.0:
        raise ValueError("need at least 8 samples over a time span to find a frequency")
    n = int(min(max(t.size, 64), 1 << 18))
    tu = np.linspace(t[0], t[-1], n)
    yu = np.interp(tu, t, y)
    yu = yu - yu.mean()
    spectrum = np.abs(np.fft.rfft(yu * np.hanning(n)))
    spectrum[0] = 0.0
    k = int(np.argmax(spectrum))
    df = 1.0 / (tu[1] - tu[0]) / n
    if k == 0 or spectrum[k] == 0.0:
        raise ValueError("no oscillation in the signal")
    lo, hi = max(k - 1, 0.5) * df, (k + 1) * df
    best = minimize_scalar(lambda f: fit_sine(t, y, f).residual_rms, bounds=(lo, hi), method="bounded",
                           options={"xatol": 1e-9 * hi})
    return float(best.x)


def whole_cycles(t: np.ndarray, frequency: float) -> np.ndarray:
    """Mask of the samples in the longest span from the first sample that holds a whole number of periods."""
    periods = math.floor((t[-1] - t[0]) * frequency + 1e-9)
    return t <= t[0] + periods / frequency + 1e-12 if periods >= 1 else np.zeros(t.shape, bool)
