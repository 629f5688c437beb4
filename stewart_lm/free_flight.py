"""Free flight in the tunnel (issue 23; the core, no node yet): the platform moves the model as the measured air
would move the aircraft (virtual flight testing with a forcing mechanism in the "indirect" mode).

Per balance sample the air loads are the reading less the model's weight and inertia in the measured motion
(``aero.air_from_balance``); ``FreeFlight.step`` integrates the freed degrees of freedom of an emulated aircraft
under them, less the trim loads, over the sample (the exact solution with the loads held), and gives the pose
setpoint: the emulated attitude about the moment reference, predicted over the loop's delay (``lead``: the
balance's averaging, the smoother, the servo). ``linear_modes`` is the linear model a free response is reduced
against (``free_response``). Body axes as aero.py (x forward, y right, z down); a body displacement (x, y, z, phi,
theta, psi) is the platform's ``BODY6`` times it, about the moment reference (``geometry.about_point``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import least_squares

from .aero import air_from_balance
from .geometry import about_point, twist_from_rates
from .params import AeroParams

BODY6 = np.array([1.0, -1.0, -1.0, 1.0, -1.0, -1.0])  # body displacement -> platform pose change (C_bp twice)
# The freed degrees of freedom of each set, body indices (x, y, z, phi, theta, psi), and of the loads the same
FREED = {"pitch": (4,), "roll": (3,), "yaw": (5,), "plunge": (2,)}


def body_pose(freed: str, x, home: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """The platform pose with the freed coordinates of ``freed`` at x (body axes), rotations about ``centre``."""
    d = np.zeros(6)
    d[list(FREED[freed])] = x
    return about_point(np.asarray(home, float) + BODY6 * d, centre)


def freed_inertia(aero: AeroParams, freed: str, scale: float = 1.0) -> np.ndarray:
    """The emulated aircraft's inertia of each freed degree of freedom: the model's own (model_inertia about the
    moment reference, model_mass for a translation), times ``scale``."""
    if freed not in FREED:
        raise ValueError(f"freed {freed!r}; allowed {', '.join(FREED)}")
    own = np.concatenate([np.full(3, aero.model_mass), np.asarray(aero.model_inertia, float)])
    inertia = scale * own[list(FREED[freed])]
    if not np.all(inertia > 0.0):
        raise ValueError(f"free flight in {freed} needs the model's mass properties (aero.model_inertia, model_mass)"
                         f" > 0; got {inertia.tolist()}")
    return inertia


@dataclass
class FreeFlight:
    """An emulated aircraft with the degrees of freedom ``freed`` free, released at ``x`` [m or rad] with rates
    ``xd``, about the trim loads ``trim`` (body loads at release that the emulated aircraft is in equilibrium
    under: the balance's wind-on reading there); its setpoints lead by ``lead`` [s] (0: no compensation)."""

    freed: str
    inertia: np.ndarray
    x: np.ndarray
    xd: np.ndarray
    trim: np.ndarray = field(default_factory=lambda: np.zeros(6))
    lead: float = 0.0
    xdd: np.ndarray = field(init=False)

    def __post_init__(self):
        self.index = list(FREED[self.freed])
        self.x, self.xd = np.array(self.x, float), np.array(self.xd, float)
        self.xdd = np.zeros(len(self.index))

    def step(self, air: np.ndarray, dt: float, control: np.ndarray | None = None) -> None:
        """Integrate over dt [s] under the body air loads ``air`` (6,) held, plus ``control`` (6,) (a virtual
        control input's added loads), less the trim: the exact solution of x'' = loads / inertia."""
        loads = np.asarray(air, float) - self.trim + (0.0 if control is None else np.asarray(control, float))
        self.xdd = loads[self.index] / self.inertia
        self.x = self.x + self.xd * dt + 0.5 * self.xdd * dt * dt
        self.xd = self.xd + self.xdd * dt

    def predicted(self) -> np.ndarray:
        """The freed coordinates ``lead`` ahead: x + x' lead. First order: the second-order term x'' lead^2 / 2 gains
        little (0.16 % of pitch's frequency at a 10 ms lead) and carries each sample's balance noise, through x'', into
        the setpoints' acceleration amplified by lead^2 / dt^2 (11 rad/s^2 rms for the shipped balance at 12 ms and
        1 ms); it also closes a loop through x'' that went unstable beyond a 29 ms lead, where first order stays
        stable (50 ms measured)."""
        return self.x + self.xd * self.lead

    def predicted_rates(self) -> np.ndarray:
        """The freed coordinates' rates ``lead`` ahead: x' + x'' lead."""
        return self.xd + self.xdd * self.lead

    def setpoint(self, home: np.ndarray, centre: np.ndarray) -> np.ndarray:
        """The platform pose that puts the model at the predicted coordinates (``body_pose``)."""
        return body_pose(self.freed, self.predicted(), home, centre)


def doublet(t: float, start: float, width: float, amplitude: float) -> float:
    """A doublet of a control coefficient (an elevator, aileron or rudder input as an added Cm, Cl or Cn): +amplitude
    over [start, start + width), -amplitude over the next width, 0 else."""
    if start <= t < start + width:
        return amplitude
    return -amplitude if start + width <= t < start + 2 * width else 0.0


def control_loads(aero: AeroParams, freed: str, coefficient: float) -> np.ndarray:
    """The body loads (6,) of an added coefficient on the freed axis: q S c Cm (pitch), q S b Cl (roll), q S b Cn
    (yaw), q S CZ (plunge)."""
    k = FREED[freed][0]
    length = {"pitch": aero.reference_chord, "plunge": 1.0}.get(freed, aero.reference_span)
    out = np.zeros(6)
    out[k] = 0.5 * aero.air_density * aero.airspeed ** 2 * aero.reference_area * length * coefficient
    return out


def dimensional_derivatives(aero: AeroParams) -> dict[str, float]:
    """The aero file's derivatives as loads per unit motion about the moment reference: M_alpha [N m/rad],
    M_q, M_alpha_dot [N m s/rad] (c/2V), L_p [N m s/rad] (b/2V), N_beta [N m/rad], N_r [N m s/rad], Z_w [N s/m]
    (alpha = w / V)."""
    aero = aero.at_incidence(0.0)  # the trim: at home, alpha 0
    qS = 0.5 * aero.air_density * aero.airspeed ** 2 * aero.reference_area
    c, b, V = aero.reference_chord, aero.reference_span, aero.airspeed
    return {"M_alpha": qS * c * aero.Cm_alpha, "M_q": qS * c * c / (2 * V) * aero.Cm_q,
            "M_alpha_dot": qS * c * c / (2 * V) * aero.Cm_alpha_dot, "L_p": qS * b * b / (2 * V) * aero.Cl_p,
            "N_beta": qS * b * aero.Cn_beta, "N_r": qS * b * b / (2 * V) * aero.Cn_r, "Z_w": qS * aero.CZ_alpha / V}


def linear_modes(aero: AeroParams, freed: str, inertia: np.ndarray) -> dict[str, float]:
    """The linear model of a freed set from the aero file's derivatives (``dimensional_derivatives``), the model
    held in translation: pitch, alpha = theta: I theta'' = M_alpha theta + (M_q + M_alpha_dot) theta' (the short
    period of pitch alone); roll: I p' = L_p p (the roll subsidence, time constant -I / L_p); yaw, beta = -psi:
    I psi'' = -N_beta psi + N_r psi'; plunge, the pitch held: m w' = Z_w w (the plunge subsidence, -m / Z_w).
    Oscillations: natural frequency [Hz] and damping ratio."""
    d, I = dimensional_derivatives(aero), float(inertia[0])
    if freed in ("roll", "plunge"):
        return {"time_constant_s": -I / d["L_p" if freed == "roll" else "Z_w"]}
    k, c = (-d["M_alpha"], -(d["M_q"] + d["M_alpha_dot"])) if freed == "pitch" else (d["N_beta"], -d["N_r"])
    return {"frequency_hz": math.sqrt(k / I) / (2 * math.pi), "damping_ratio": c / (2 * math.sqrt(k * I))}


def free_response(t: np.ndarray, y: np.ndarray, kind: str = "oscillation") -> dict[str, float]:
    """Identify a free response: ``oscillation`` fits y = c + A e^(-zeta w t) sin(w sqrt(1 - zeta^2) t + phi)
    (natural frequency [Hz], damping ratio); ``subsidence`` fits y = c + A e^(-t / tau) (time constant [s]).
    Least squares from a start taken off the data (zero crossings, the decay of the peaks)."""
    t, y = np.asarray(t, float) - t[0], np.asarray(y, float)
    if kind == "subsidence":
        def res(p):
            return p[0] + p[1] * np.exp(-t / p[2]) - y
        fit = least_squares(res, [y[-1], y[0] - y[-1], max(t[-1] / 5, 1e-3)], x_scale="jac")
        return {"time_constant_s": float(fit.x[2])}
    s = y - y.mean()
    crossings = t[np.flatnonzero(np.diff(np.sign(s)) != 0)]
    w_d = math.pi / np.mean(np.diff(crossings)) if crossings.size > 2 else 2 * math.pi / t[-1]
    peak = np.abs(s[: max(2, int(len(s) / 4))]).max()
    late = np.abs(s[int(3 * len(s) / 4):]).max()
    sigma = math.log(max(peak, 1e-300) / max(late, 1e-300)) / (0.75 * t[-1]) if late > 0 else 1.0

    def res(p):
        c, A, sg, wd, ph = p
        return c + A * np.exp(-sg * t) * np.sin(wd * t + ph) - y
    start = [y.mean(), y[0] - y.mean(), sigma, w_d, math.pi / 2]
    fit = least_squares(res, start, x_scale="jac")
    sg, wd = fit.x[2], abs(fit.x[3])
    wn = math.hypot(sg, wd)
    return {"frequency_hz": wn / (2 * math.pi), "damping_ratio": sg / wn}


@dataclass
class EnvelopeGuard:
    """The emulated motion kept inside the platform's workspace and motion limits. ``pose_at(t, pose)`` passes a
    setpoint the workspace check accepts (``Platform.workspace_violations``) whose speed and acceleration (from the
    setpoints before, ``dt`` [s] apart) keep to ``motion.velocity`` and ``motion.acceleration``; the first that
    does not is the capture (``reason`` says why): from then on the setpoints hold the last accepted pose for
    ``hold`` s, then return home on a raised cosine over ``home_time`` s, and the emulated aircraft is no longer
    flown (``captured``)."""

    plat: object
    dt: float
    hold: float = 0.5
    home_time: float = 2.0
    reason: str = ""
    captured_at: float | None = None
    accepted: list = field(default_factory=list)  # the last two accepted setpoints
    moved: list = field(default_factory=list)  # and their motions

    @property
    def captured(self) -> bool:
        return self.captured_at is not None

    def capture(self, t: float, why: str) -> None:
        """From t on hold, then home; ``reason`` is ``why`` and what follows."""
        self.captured_at = t
        self.reason = f"{why}; holding {self.hold:g} s, then home"

    @property
    def home_at(self) -> float:
        """When the capture is home [s] (inf: not captured)."""
        return math.inf if self.captured_at is None else self.captured_at + self.hold + self.home_time

    def pose_at(self, t: float, pose: np.ndarray, motion: np.ndarray | None = None) -> np.ndarray:
        """``pose``, or the capture's; the speed and acceleration checked are those of ``motion`` (default ``pose``):
        the emulated motion now, where ``pose`` is predicted ahead of it."""
        motion = pose if motion is None else np.asarray(motion, float)
        if not self.captured:
            problems = self.plat.workspace_violations(pose)
            limits = self.plat.params.motion
            if self.accepted:
                v = (motion - self.moved[-1]) / self.dt
                a = (v - (self.moved[-1] - self.moved[-2]) / self.dt) / self.dt if len(self.moved) > 1 \
                    else np.zeros(6)
                for k in range(6):
                    if abs(v[k]) > limits.velocity[k]:
                        problems.append(f"coordinate {k + 1}: speed {abs(v[k]):.3g} > motion.velocity "
                                        f"{limits.velocity[k]:g}")
                    elif abs(a[k]) > limits.acceleration[k]:
                        problems.append(f"coordinate {k + 1}: acceleration {abs(a[k]):.3g} > motion.acceleration "
                                        f"{limits.acceleration[k]:g}")
            if not problems:
                self.accepted = [*self.accepted[-1:], np.array(pose, float)]
                self.moved = [*self.moved[-1:], motion]
                return pose
            self.capture(t, f"free flight captured at t = {t:.3f} s: the next setpoint would break the envelope "
                            f"({problems[0]})")
        last = self.accepted[-1] if self.accepted else self.plat.home
        s = min(max((t - self.captured_at - self.hold) / self.home_time, 0.0), 1.0)
        return last + (0.5 - 0.5 * math.cos(math.pi * s)) * (self.plat.home - last)


def window_motion(times: np.ndarray, poses: np.ndarray, n: int, cycle: float, twists: np.ndarray | None = None):
    """The measured motion a balance sample was taken in: the sample averages the n cycles (``cycle`` [s]) that end
    at times[-1], so its pose and twist are those at the window's middle and its twist' the window's mean: the
    twists' difference over the window, exactly what a mean of accelerations is. From the last four measured poses
    (times [s], poses (4, 6)) and, where measured, twists (4, 6) (the platform's own, taken at the same times: the
    mean is then exact, where the poses alone miss motion faster than their rate); the rest from cubics through
    them. Returns (pose, twist, twist')."""
    ts = np.asarray(times, float) - times[-1]
    c3, c2, c1, c0 = np.polyfit(ts, np.asarray(poses, float), 3)

    def motion(t: float):
        pose = ((c3 * t + c2) * t + c1) * t + c0
        return (pose, *twist_from_rates(pose, (3 * c3 * t + 2 * c2) * t + c1, 6 * c3 * t + 2 * c2))

    middle = -0.5 * (n - 1) * cycle
    pose, twist, _ = motion(middle)
    if twists is None:
        return pose, twist, (motion(0.0)[1] - motion(-n * cycle)[1]) / (n * cycle)
    twists = np.asarray(twists, float)
    w3, w2, w1, w0 = np.polyfit(ts, twists, 3)
    return pose, ((w3 * middle + w2) * middle + w1) * middle + w0, (twists[-1] - twists[-2]) / (ts[-1] - ts[-2])


class Pilot:
    """The free-flight loop of a plan (``flight_plan.FlightPlan``), one balance sample at a time: ``measured(t,
    pose[, twist])`` the measured motion, ``sample(t_end, reading)`` a balance reading averaged over the n cycles
    (``cycle`` [s]) ending at t_end [s] (a measured pose there taken first), and gives the pose setpoint for t_end +
    ``delay`` (the setpoints go out stamped so far ahead: the loop's known delay). The air in each reading is the
    reading less the model's weight and inertia in the measured motion (``window_motion``, ``air_from_balance``);
    averaged over the trim, it is the trim; released, it flies the emulated aircraft (``FreeFlight``, its lead the
    delay from the air's motion to the setpoint's, ``delay - (n + 1) cycle / 2``, plus half a sample for the held
    loads, plus ``servo_lag``: the platform's own lag behind a setpoint); every setpoint passes the envelope guard.
    ``state`` is (emulated time [s], x, x', freed load) after each step in flight; ``finished`` once home."""

    def __init__(self, plat, plan, cycle: float, n: int, delay: float, servo_lag: float = 0.0):
        self.plat, self.plan, self.cycle, self.n = plat, plan, cycle, n
        aero = plat.params.aero
        self.mass_properties = (np.asarray(aero.moment_reference, float), aero.model_mass,
                                np.asarray(aero.model_inertia, float), np.array([0.0, 0.0, -9.81]))
        self.inertia = freed_inertia(aero, plan.freed, plan.inertia_scale)
        self.dt = n * cycle
        self.lead = delay - 0.5 * (n + 1) * cycle + 0.5 * self.dt + servo_lag if plan.compensation else 0.0
        self.guard = EnvelopeGuard(plat, self.dt, plan.hold, plan.home_time)
        self.times: list[float] = []
        self.poses: list[np.ndarray] = []
        self.twists: list[np.ndarray] = []
        self.trim_sum, self.trim_n = np.zeros(6), 0
        self.flight: FreeFlight | None = None
        self.t0: float | None = None
        self.state: tuple[float, float, float, float] | None = None
        self.finished = False

    def measured(self, t: float, pose: np.ndarray, twist: np.ndarray | None = None) -> None:
        """A measured pose at t [s], and its twist where measured (the twists are used when the last four poses
        have theirs)."""
        self.times, self.poses = [*self.times[-3:], t], [*self.poses[-3:], np.asarray(pose, float)]
        self.twists = [] if twist is None else [*self.twists[-3:], np.asarray(twist, float)]

    def air(self, reading: np.ndarray) -> np.ndarray | None:
        """The air loads in ``reading`` (None until four poses are in)."""
        if len(self.poses) < 4:
            return None
        twists = self.twists if len(self.twists) == 4 else None
        return air_from_balance(reading, *window_motion(self.times, self.poses, self.n, self.cycle, twists),
                                *self.mass_properties)

    def sample(self, t_end: float, reading: np.ndarray) -> np.ndarray:
        plan, home, centre, k = self.plan, self.plat.home, self.plan.centre, FREED[self.plan.freed][0]
        tau = t_end - 0.5 * (self.n - 1) * self.cycle + self.dt  # the emulated time this sample's step reaches
        self.t0 = tau if self.t0 is None else self.t0
        t, air = tau - self.t0, self.air(reading)  # plan time; the air at the step's start, tau - dt
        self.state = None
        if self.flight is None and not self.guard.captured:
            if t - self.dt < plan.release_time - 0.5 * self.dt:  # the first step in flight starts at the release
                if t < plan.trim and air is not None:
                    self.trim_sum, self.trim_n = self.trim_sum + air, self.trim_n + 1
                u = t + self.lead  # the plan time the setpoint shows; past the release, predicted from it
                x = plan.before_release(u) if u < plan.release_time else \
                    plan.release[0] + plan.release[1] * (u - plan.release_time)
                return self.guard.pose_at(t, plan.pose(x, home), plan.pose(plan.before_release(t), home))
            x0, rate = plan.release  # at the step's start (the release, to within the sample grid's phase)
            self.flight = FreeFlight(plan.freed, self.inertia, [x0 + rate * (t - self.dt - plan.release_time)],
                                     [rate], trim=self.trim(), lead=self.lead)
        if not self.guard.captured:
            since = t - self.dt - plan.release_time
            if since >= plan.duration:
                self.guard.capture(t, f"free flight ended after {plan.duration:g} s")
            else:
                start, width, amplitude = plan.doublet
                control = control_loads(self.plat.params.aero, plan.freed, doublet(since, start, width, amplitude))
                self.flight.step(air, self.dt, control)
                self.state = (tau, float(self.flight.x[0]), float(self.flight.xd[0]),
                              float(air[k] - self.flight.trim[k] + control[k]))
        flying = self.flight is not None
        pose = self.guard.pose_at(t, self.flight.setpoint(home, centre) if flying else home,
                                  plan.pose(self.flight.x[0], home) if flying else None)
        self.finished = t >= self.guard.home_at
        return pose

    def trim(self) -> np.ndarray:
        """The trim loads: the air averaged over the trim."""
        return self.trim_sum / max(self.trim_n, 1)
