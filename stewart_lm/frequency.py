"""Frequency characteristics of the platform (the paper's Fig. 5): closed-loop response per DOF.

Linearised model (`linear_response`): at home, the six actuators with the actuator-space inertia M_a (eq. 35)
and the discrete cascade of `control.py` evaluated at z = exp(j w T_s): position PI, backward-difference speed,
speed PI, the command delay, the hold (ZOH), the closed current loop as 1 / (1 + 2 T_sigma_i s). For DOF k the
reference dV = J e_k drives

    dV(jw) = (M_a (jw)^2 + K(jw) I)^-1 (K(jw) + F(jw)) dV_ref(jw),

with K the loop from position error to force and F the feed-forward path (velocity, and for 'full' the
inertia M_a s^2 extrapolated as `control.servo_feedforward` does it: linearly, lead cycles ahead, which
over-amplifies above ~100 Hz); the DOF's response is e_k^T J^-1 dV. Nonlinear model (`sweep_response`):
`Platform.simulate` of sines at each frequency, gain and phase fitted. References for other actuator
technologies (`reference_actuators`): parametric second-order closed loops (docs/model.md, their sources).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .aero import linearised_wrench
from .analysis import gain_and_lag
from .control import loop_periods
from .reference import DOF_NAMES, sine_reference, single_dof

BODE_FREQUENCIES = np.logspace(-1, np.log10(500.0), 300)  # [Hz] the grid `stewart-lm bode` and the README use


def loop_terms(plat, f: float) -> tuple[complex, complex, complex, complex, complex]:
    """The discrete cascade at f [Hz] per unit mass (``linear_response``): (lag, C_v (the speed PI per unit mass,
    kp_a + ki_a T_v / (1 - 1/z)), C_x (the position PI), D (the backward-difference speed), H (the bus between
    the position loop and the speed loop))."""
    g, ctrl = plat.gains, plat.params.control
    T_v, d_v, T_x, _ = loop_periods(ctrl)
    T_b, d = 1.0 / ctrl.exchange_rate, ctrl.command_delay
    s = 2j * np.pi * f
    z_v, z_x, z_b = np.exp(s * T_v), np.exp(s * T_x), np.exp(s * T_b)
    m = g.tuning_mass
    Cx = g.kp_x + g.ki_x * T_x / (1 - 1 / z_x)
    Cv, D = (g.kp_v + g.ki_v * T_v / (1 - 1 / z_v)) / m, (1 - 1 / z_v) / T_v
    lag = z_v ** (-d_v) * (1 - np.exp(-s * T_v)) / (s * T_v) / (1 + 2 * g.T_sigma_i * s)
    bus = z_b ** (-d) * (1 - np.exp(-s * T_b)) / (s * T_b) if ctrl.drive_mode == "csv" else 1.0
    return lag, Cv, Cx, D, bus


def linear_response(plat, freqs: np.ndarray, feedforward: str = "none", pose=None) -> np.ndarray:
    """(len(freqs), 6) complex closed-loop response pose / pose_ref per DOF from the linearised model at ``pose``
    (default home).

    Per actuator, with D = (1 - 1/z)/T the backward difference, lag = z^-d ZOH / (1 + 2 T_sigma_i s) the speed
    loop's force path (its period T_v and delay d: ``control.loop_periods``), H the bus between the position
    loop and the speed loop (csv: its speed command held an exchange period T_b and d periods late; else 1), M_s
    the speed loops' scheduled inertia (``scheduling``) and C_v their PI per unit mass (``loop_terms``):
    force = lag M_s [C_v (H C_x (E_p r - x) + f_v E_v r - D x)] + f_F lag E_F M_a s^2 r and M_a s^2 x = force +
    air, so (M_a s^2 + lag M_s C_v (H C_x + D) - A_air) x = B r with B = lag M_s C_v (H C_x E_p + f_v E_v) +
    f_F lag M_a s^2 E_F. The reference path: cst E_p = 1, E_v = D, E_F = 1 + lead (1 - 1/z) the linear
    extrapolation of the sampled model force (not the ideal e^(s lead T), over-amplifying above ~100 Hz); csv,
    csp: the drive's extrapolation between bus cycles (``extrapolation_response``), E_p its position in csp, 1 in
    csv (the controller's position loop takes the reference as sampled).
    With a wind-tunnel model the air's stiffness and damping in actuator space, A_air = J^-T (K_air + s C_air)
    J^-1 (``aero.linearised_wrench``; the feed-forward does not know the air).
    """
    if feedforward not in ("none", "velocity", "full"):
        raise ValueError(f"feedforward {feedforward!r}; allowed none, velocity, full")
    ctrl = plat.params.control
    T_b = 1.0 / ctrl.exchange_rate
    f_v = 0.0 if feedforward == "none" else 1.0
    pose = plat.home if pose is None else np.asarray(pose, float)
    Ma, Ms = plat.reduced_mass(pose), plat.speed_inertia(pose)
    J = plat.jacobian(pose)
    Jinv = np.linalg.inv(J)
    K_air, C_air = linearised_wrench(plat.params.aero, pose)
    H = np.empty((len(freqs), 6), complex)
    for i, f in enumerate(np.asarray(freqs, float)):
        s = 2j * np.pi * f
        lag, Cv, Cx, D, bus = loop_terms(plat, f)
        if ctrl.drive_mode == "cst":
            E_p, E_v, E_F = 1.0, D, 1 + plat.feedforward_lead * (1 - np.exp(-s * T_b))
        else:
            E_x, E_v, E_F = extrapolation_response(plat, f)
            E_p = 1.0 if ctrl.drive_mode == "csv" else E_x
        A = Ma * s ** 2 + lag * Cv * (bus * Cx + D) * Ms - Jinv.T @ (K_air + s * C_air) @ Jinv
        B = lag * Cv * (bus * Cx * E_p + f_v * E_v) * Ms
        if feedforward == "full":
            B = B + lag * Ma * s ** 2 * E_F
        H[i] = np.diag(Jinv @ np.linalg.solve(A, B) @ J)
    return H


def extrapolation_response(plat, f: float) -> tuple[complex, complex, complex]:
    """What a csv / csp drive's extrapolation between bus cycles (``drive_modes.extrapolate``) makes of a sine at
    f [Hz]: (E_x, E_v, E_F), its position, velocity offset [1/s] and force at the drive's servo instants over the
    reference there, the mean over the m servo cycles of a bus cycle (the component at f; the rest goes to f +-
    multiples of the exchange rate). With q = e^(-j w T_b), tau_i = (d m + i) T_s, s_i = tau_i / T_b and
    b = e^(-j w tau): E_x = mean b [1 + (1 - q) s + (1 - q)^2 s (s + 1) / 2], E_v = mean b (1 - q) / T_b
    [1 + (1 - q) (s + (1 - T_s / T_b) / 2)] (the offsets are backward differences), E_F = mean b [1 + (1 - q)
    (tau + lead) / T_b], the force led by ``Platform.drive_lead`` (the lag of the force path then takes it
    back)."""
    ctrl = plat.params.control
    m, T_s = ctrl.servo_steps_per_exchange, 1.0 / ctrl.servo_rate
    T_b, w, lead = m * T_s, 2 * np.pi * f, plat.drive_lead
    s = (ctrl.command_delay * m + np.arange(m)) / m
    q = np.exp(-1j * w * T_b)
    back = np.exp(-1j * w * s * T_b)
    E_x = back * (1 + (1 - q) * s + 0.5 * (1 - q) ** 2 * s * (s + 1))
    E_v = back * (1 - q) / T_b * (1 + (1 - q) * (s + 0.5 * (1 - T_s / T_b)))
    E_F = back * (1 + (1 - q) * (s + lead / T_b))
    return complex(E_x.mean()), complex(E_v.mean()), complex(E_F.mean())


def _crossing(freqs: np.ndarray, db: np.ndarray, i: int, edge: float) -> float:
    """The frequency where ``db`` crosses ``edge`` between samples i - 1 and i, log-interpolated."""
    if i == 0:
        return float(freqs[0])
    f0, f1 = freqs[i - 1], freqs[i]
    return float(f0 * (f1 / f0) ** ((edge - db[i - 1]) / (db[i] - db[i - 1])))


def bandwidth(freqs: np.ndarray, gain: np.ndarray) -> float:
    """First frequency where |H| falls below 1/sqrt(2) (-3 dB), log-interpolated; inf if it never does."""
    g = np.abs(gain)
    below = np.flatnonzero(g < 1 / math.sqrt(2))
    return math.inf if below.size == 0 else _crossing(freqs, 20 * np.log10(g), below[0], -3.0103)


def flat_band(freqs: np.ndarray, gain: np.ndarray) -> float:
    """First frequency where |H| leaves the +-3 dB band (above or below), log-interpolated; inf if it never does.
    For a response with feed-forward, which can rise above 1 before it falls, this is its usable band."""
    db = 20 * np.log10(np.abs(gain))
    out = np.flatnonzero(np.abs(db) > 3.0103)
    return math.inf if out.size == 0 else _crossing(freqs, db, out[0], math.copysign(3.0103, db[out[0]]))


def characteristics(plat, freqs: np.ndarray, feedback: np.ndarray, full: np.ndarray) -> dict[str, dict]:
    """Per DOF, from the linear responses on ``freqs`` without and with full feed-forward: the -3 dB bandwidth
    with feedback only, the band within +-3 dB with full feed-forward (``flat_band``), the phase lag at 1 Hz with
    feedback only [deg] and the bandwidth's ratio to the hydraulic reference's (on the same grid)."""
    lag_1hz = -np.degrees(np.angle(linear_response(plat, [1.0], "none")[0]))
    hydraulic = bandwidth(freqs, reference_actuators()[0].response(freqs))
    out = {}
    for k, name in enumerate(DOF_NAMES):
        bw = bandwidth(freqs, feedback[:, k])
        out[name] = {"bandwidth_feedback_Hz": bw, "within_3dB_full_ff_Hz": flat_band(freqs, full[:, k]),
                     "phase_lag_1Hz_deg": float(lag_1hz[k]), "ratio_to_hydraulic": bw / hydraulic}
    return out


def sweep_response(plat, freqs: np.ndarray, amplitudes: np.ndarray, feedforward: str = "none",
                   periods: float = 4.0) -> np.ndarray:
    """(len(freqs), 6) complex pose/pose_ref from simulations of the full nonlinear model, one sine per
    frequency and DOF, gain and phase fitted over the last half of the run. The following-error trip is off
    (limit 1 m): a sweep where the limits bind measures the loop there, which the trip would stop."""
    plat = plat.with_control(following_error_limit=1.0)
    H = np.empty((len(freqs), 6), complex)
    for i, f in enumerate(freqs):
        t_end = max(periods / f, 0.05)
        for k in range(6):
            res = plat.simulate(sine_reference(plat.home, single_dof(DOF_NAMES[k], amplitudes[k]), f), t_end,
                                feedforward=feedforward)
            keep = res.t >= t_end / 2
            gain, lag = gain_and_lag(res.t[keep], res.pose_ref[keep, k], res.pose[keep, k], f)
            H[i, k] = gain * np.exp(-1j * lag)
    return H


@dataclass(frozen=True)
class ReferenceActuator:
    name: str
    f_n: float  # [Hz] closed-loop natural frequency
    zeta: float
    source: str

    def response(self, freqs: np.ndarray) -> np.ndarray:
        s = 2j * np.pi * np.asarray(freqs, float)
        wn = 2 * np.pi * self.f_n
        return wn ** 2 / (s ** 2 + 2 * self.zeta * wn * s + wn ** 2)


def reference_actuators() -> list[ReferenceActuator]:
    """Parametric closed-loop position responses of the technologies the paper compares (Fig. 5).

    Hydraulic: a servo-valve-driven cylinder's position loop is limited by the oil-column (hydraulic) natural
    frequency, 10-30 Hz for motion-platform cylinders; with the usual gain for damping ~0.7 the closed loop
    reaches about a third of it. Merritt, "Hydraulic Control Systems" (1967), ch. 7; we take f_n = 5 Hz,
    zeta = 0.7. Electromechanical (ball screw): the loop is limited by the screw-nut-bearing stiffness and the
    reflected rotor inertia (first axial resonance 20-50 Hz for platform-size screws); typical position
    bandwidths of ball-screw motion platforms are 4-8 Hz. We take f_n = 6 Hz, zeta = 0.7. Both "with similar
    power characteristics" as the paper says; both are modelling assumptions, not measurements.
    """
    return [ReferenceActuator("hydraulic cylinder (servo valve)", 5.0, 0.7, "Merritt 1967, ch. 7; f_n ~ f_h / 3"),
            ReferenceActuator("electromechanical ball screw", 6.0, 0.7, "screw stiffness / rotor inertia limit")]


SWEEP_FREQUENCIES = np.array([1.0, 3.0, 10.0, 30.0, 100.0])  # [Hz] the sine sweeps of `stewart-lm bode`
SMALL_AMPLITUDES = np.array([1e-4, 1e-4, 1e-4, 5e-4, 5e-4, 5e-4])  # 0.1 mm, 0.5 mrad: far from every limit
LARGE_AMPLITUDES = np.array([8e-3, 8e-3, 8e-3, 4e-2, 4e-2, 4e-2])  # 8 mm, 40 mrad: the current limit binds from ~10 Hz


@dataclass(frozen=True)
class Bode:
    """What `stewart-lm bode` shows: the linear responses ('none' = feedback only, 'full' = full feed-forward) on
    BODE_FREQUENCIES, the full model's sine sweeps at small amplitude (SWEEP_FREQUENCIES) and where the limits
    bind (the first four), the reference actuators, and the per-DOF ``characteristics``."""

    curves: dict[str, np.ndarray]
    sweep_small: np.ndarray
    sweep_large: np.ndarray
    references: list[ReferenceActuator]
    summary: dict


BUSES = (("cst", 4000.0), ("cst", 1000.0), ("csv", 1000.0), ("csp", 1000.0), ("csp", 500.0))  # (mode, bus [Hz])


def bus_bandwidths(plat, buses=BUSES) -> dict[str, list[float]]:
    """The price of a slower bus: the -3 dB feedback bandwidth [Hz] per DOF of the platform with its loops where
    each (``control.drive_mode``, ``control.exchange_rate``) puts them (linear model), keyed "csp 1000 Hz"; the
    buses its servo rate allows."""
    out = {}
    for mode, rate in buses:
        if plat.params.control.servo_rate % rate:
            continue
        gain = linear_response(plat.with_control(drive_mode=mode, exchange_rate=rate), BODE_FREQUENCIES, "none")
        out[f"{mode} {rate:.0f} Hz"] = [bandwidth(BODE_FREQUENCIES, gain[:, k]) for k in range(6)]
    return out


def bode(plat) -> Bode:
    """The closed-loop frequency characteristics of a platform (the paper's Fig. 5)."""
    f = BODE_FREQUENCIES
    curves = {ff: linear_response(plat, f, ff) for ff in ("none", "full")}
    small = sweep_response(plat, SWEEP_FREQUENCIES, SMALL_AMPLITUDES, "none")
    large = sweep_response(plat, SWEEP_FREQUENCIES[:4], LARGE_AMPLITUDES, "none")
    refs = reference_actuators()
    summary = {"dof": characteristics(plat, f, curves["none"], curves["full"]), "buses": bus_bandwidths(plat),
               "reference_actuators": {r.name: {"f_n_Hz": r.f_n, "zeta": r.zeta, "source": r.source,
                                                "bandwidth_Hz": bandwidth(f, r.response(f))} for r in refs}}
    return Bode(curves, small, large, refs, summary)
