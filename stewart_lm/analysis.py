"""Signal analysis shared by tests, benchmarks and reports: sine fits, gain and phase."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar

from .reference import DOF_NAMES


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
    frequency that minimises the residual of a sine fit within one bin of the peak (bounded search), then by
    Gauss-Newton on the sine's frequency (the search alone stops at ~sqrt(eps) of a flat minimum)."""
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
    f = float(minimize_scalar(lambda f: fit_sine(t, y, f).residual_rms, bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-9 * hi}).x)
    tc = t - t.mean()  # centred: the frequency step decouples from the phase
    for _ in range(3):  # y ~ c + a sin(w t) + b cos(w t) + dw t (a cos(w t) - b sin(w t))
        w = 2.0 * math.pi * f
        sn, cs = np.sin(w * tc), np.cos(w * tc)
        (c, a, b), *_ = np.linalg.lstsq(np.column_stack([np.ones_like(tc), sn, cs]), y, rcond=None)
        resid = y - (c + a * sn + b * cs)
        dw = float(np.linalg.lstsq((tc * (a * cs - b * sn))[:, None], resid, rcond=None)[0][0])
        f += dw / (2.0 * math.pi)
    return f


def whole_cycles(t: np.ndarray, frequency: float) -> np.ndarray:
    """Mask of the samples in the longest span from the first sample that holds a whole number of periods."""
    periods = math.floor((t[-1] - t[0]) * frequency + 1e-9)
    return t <= t[0] + periods / frequency + 1e-12 if periods >= 1 else np.zeros(t.shape, bool)


def motion_onset(t: np.ndarray, y: np.ndarray) -> float:
    """First time the motion reaches half its largest excursion from the start value."""
    dev = np.abs(y - y[0])
    return float(t[np.argmax(dev >= 0.5 * dev.max())])


def fit_sines(t: np.ndarray, y: np.ndarray, frequencies: tuple[float, ...]) -> list[SineFit]:
    """One least-squares fit of offset + sum_i a_i sin(w_i t) + b_i cos(w_i t) at known frequencies (a
    multi-sine): a SineFit per frequency, the one offset and residual in each."""
    w = 2.0 * math.pi * np.asarray(frequencies, float)
    A = np.column_stack([np.ones_like(t), *(g(wi * t) for wi in w for g in (np.sin, np.cos))])
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    res = float(np.sqrt(np.mean((y - A @ coef) ** 2)))
    return [SineFit(float(math.hypot(a, b)), float(math.atan2(b, a)), float(coef[0]), res)
            for a, b in zip(coef[1::2], coef[2::2], strict=True)]


def base_period(frequencies: tuple[float, ...], most: int = 1000) -> float:
    """The shortest time [s] holding a whole number of periods of every frequency (1/f of a single one); a
    ValueError when it is longer than ``most`` periods of the lowest."""
    f0 = min(frequencies)
    for m in range(1, most + 1):
        if all(abs(m * f / f0 - round(m * f / f0)) < 1e-6 for f in frequencies):
            return m / f0
    raise ValueError(f"frequencies {list(frequencies)} Hz have no common period within {most} of the lowest's")


def full_amplitude_cycles(t: np.ndarray, y: np.ndarray, f: float | tuple[float, ...], start: float,
                          held: bool = False) -> list[tuple[float, float]]:
    """Whole periods [a, b) from ``start`` at full amplitude: a period's fitted amplitude within 0.1 % of the
    largest, or within three standard errors of it where noise makes that larger (fades are left out). For a
    multi-sine (``f`` a tuple) the periods are ``base_period``s and the amplitude the components' root sum
    square. ``held``: only the periods about the mean most of them have (within 0.1 % of their amplitude, or
    three standard errors): an oscillation about a trim, the trim's fades left out."""
    frequencies = f if isinstance(f, tuple) else (f,)
    period = base_period(frequencies)
    edges = start + period * np.arange(int((t[-1] - start) / period) + 1)
    windows = [(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True)
               if np.count_nonzero((t >= a) & (t < b)) >= 4 + 4 * len(frequencies)]
    fits = [fit_sines(t[(t >= a) & (t < b)], y[(t >= a) & (t < b)], frequencies) for a, b in windows]
    counts = [np.count_nonzero((t >= a) & (t < b)) for a, b in windows]
    if held and fits:
        middle = float(np.median([fit[0].offset for fit in fits]))
        steady = [abs(fit[0].offset - middle) <= max(1e-3 * math.hypot(*(c.amplitude for c in fit)),
                                                     3.0 * fit[0].residual_rms / math.sqrt(n))
                  for fit, n in zip(fits, counts, strict=True)]
        counts = [n for n, keep in zip(counts, steady, strict=True) if keep]
        windows = [w for w, keep in zip(windows, steady, strict=True) if keep]
        fits = [fit for fit, keep in zip(fits, steady, strict=True) if keep]
    if not fits:
        return []
    amplitudes = [math.hypot(*(c.amplitude for c in fit)) for fit in fits]
    top = max(amplitudes)
    noise = max(3.0 * fit[0].residual_rms * math.sqrt(2.0 / n) for fit, n in zip(fits, counts, strict=True))
    floor = top - max(1e-3 * top, noise)
    return [w for w, amplitude in zip(windows, amplitudes, strict=True) if amplitude >= floor]


def tracking_summary(result, frequency: float, settle: float) -> dict:
    """Tracking figures of a simulation (``SimulationResult``) per DOF after ``settle`` seconds: RMS and max error
    and, for a DOF that moves, gain and phase lag at ``frequency``; and the peak force, current and voltage."""
    keep = result.t >= settle
    t = result.t[keep]
    summary = {}
    for k, name in enumerate(DOF_NAMES):
        ref, true = result.pose_ref[keep, k], result.pose[keep, k]
        err = true - ref
        entry = {"unit": "m" if k < 3 else "rad", "rms_error": float(np.sqrt(np.mean(err**2))),
                 "max_error": float(np.max(np.abs(err)))}
        if np.ptp(ref) > 0:
            gain, lag = gain_and_lag(t, ref, true, frequency)
            entry.update(gain=gain, phase_lag_deg=float(np.degrees(lag)))
        summary[name] = entry
    summary["peak_force_N"] = float(np.max(np.abs(result.F)))
    summary["peak_current_A"] = float(np.max(np.abs(result.i_q)))
    summary["peak_voltage_V"] = float(np.max(np.hypot(result.u_d, result.u_q)))
    return summary
