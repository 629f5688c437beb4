"""Closed-loop and open-loop simulation: continuous plant, discrete controller, fixed steps.

One servo cycle T_s (the scheme the ROS graph runs in lockstep too), in bus cycle n = k // m (T_b = m T_s):
1. sample: encoder positions of the six carriages (quantised) at t_k;
2. at a bus instant (k = n m): the controller's part (``drive_modes.bus_command``: supervision and the loops it
   closes) on the bus-rate reference stream -> six commands, taking effect now or, with
   ``control.command_delay`` = 1, one bus cycle later (the transport delay of a fieldbus);
3. drives: their own loops on the newest command (``drive_modes.drive_loops``), then n_c = T_s / T_c current
   periods each (exact electrical solution, voltage delayed one period), motor speed held at its t_k value ->
   mean force over the cycle;
4. mechanism: closed-chain dynamics over T_s with that force (RK4, ``mechanism_substeps`` steps).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .aero import air_record, air_step
from .control import quantize, servo_feedforward
from .drive import I_D, I_Q, I_Q_PEAK, STATE_SIZE, U_D, U_PEAK, U_Q, WINDING, drive_cycle, initial_drive_state
from .drive_modes import CST, bus_command, drive_loops, hold_after, mode_index, start_command, start_history
from .geometry import angular_velocity_map
from .jit import njit
from .kinematics import OK, UnreachablePoseError, leg_geometry, twist_jacobian_kernel
from .mechanism import inverse_dynamics_batch, mechanism_step
from .params import FEEDFORWARD_MODES
from .supervision import FOLLOWING, bumpless_speed_integral, new_stop, trip_guard


class SimulationError(RuntimeError):
    """The simulated platform left the reachable workspace."""


@dataclass
class SimulationResult:
    """Time series at the servo instants t_k; the electrical values are those at the end of cycle k."""

    t: np.ndarray  # (N+1,) [s]
    pose: np.ndarray  # (N+1, 6) true pose
    pose_ref: np.ndarray | None  # (N+1, 6); None when run on actuator references
    dV: np.ndarray  # (N+1, 6) carriage positions [m]
    dV_dot: np.ndarray  # (N+1, 6) [m/s]
    dV_ref: np.ndarray  # (N+1, 6)
    v_ref: np.ndarray  # (N+1, 6) velocity feed-forward [m/s]
    F_ff: np.ndarray  # (N+1, 6) force feed-forward [N]
    F: np.ndarray  # (N, 6) mean motor force over each cycle [N]
    i_q_ref: np.ndarray  # (N, 6) [A]
    i_d: np.ndarray  # (N, 6) [A]
    i_q: np.ndarray  # (N, 6) [A]
    u_d: np.ndarray  # (N, 6) [V]
    u_q: np.ndarray  # (N, 6) [V]
    i_q_peak: np.ndarray  # (N, 6) largest |i_q| within each cycle [A]
    u_peak: np.ndarray  # (N, 6) largest applied |u_dq| within each cycle [V]
    v_cmd: np.ndarray  # (N, 6) speed command [m/s]
    winding_rise: np.ndarray  # (N, 6) the winding's rise over the ambient [K] (thermal.py)
    trip: dict | None = None  # a following-error trip: t [s], actuator (1-6), error and limit [m]
    thermal_trip: dict | None = None  # a winding at its limit: t [s], actuator (1-6), rise and limit [K]

    @property
    def pose_error(self) -> np.ndarray:
        return self.pose - self.pose_ref

    @property
    def actuator_error(self) -> np.ndarray:
        return self.dV - self.dV_ref


@njit
def _closed_loop(x_ref, v_ref, F_ff, pose, twist, drives, I_x, I_v, D_x, D_v, history, pending, stop,
                 n_mech, n_c, m, delay, mode, bus_servo, drive_servo, lead, current_loop, guard, schedule, air, P1, P0,
                 U, L, mass, com, inertia, g, m_c, B):
    """The servo cycles of ``run_cascade`` (module docstring) on the bus-rate reference stream x_ref, v_ref, F_ff
    (N_b + 1, 6): the controller's integrals I_x, I_v, the drives' D_x, D_v; the drives' history (3, 4, 6, set at
    the first bus cycle from their first command: ``start_history``) and the command under way (4, 6: with a
    command delay, ``start_command``); the controller's speed-loop ``schedule`` (``drive_modes.SCHEDULE``).
    Returns (cycles done, pose, dV, dV', force, i_q reference, the drives' states after each cycle, speed command,
    trip (cycle, actuator, error), thermal trip (cycle, actuator); -1s without). A winding at its limit stops the
    platform as a following-error trip does (the controlled stop from where it is)."""
    T_s, T_b, resolution = drive_servo[0].T_s, bus_servo[0].T_s, drive_servo[0].resolution
    N = (x_ref.shape[0] - 1) * m
    out_pose = np.empty((N + 1, 6))
    out_dV = np.empty((N + 1, 6))
    out_dVd = np.empty((N + 1, 6))
    out_F = np.empty((N, 6))
    out_iq_ref = np.empty((N, 6))
    out_drives = np.empty((N, 6, STATE_SIZE))
    out_vcmd = np.empty((N, 6))
    v_bus = np.zeros(6)
    tau_hold = hold_after(delay, T_b)
    limited = np.zeros(6, np.bool_)  # the drives' limit flags of their last cycle, as their states report them
    F = np.empty(6)
    dV, r, d, du, st = leg_geometry(pose, P1, P0, U, L)
    dVd = twist_jacobian_kernel(r, d, du) @ twist
    x_prev = quantize(dV - T_s * dVd, resolution)  # as if moving before t_0
    x_bus = quantize(dV - T_b * dVd, resolution)
    alpha = math.nan
    since = FOLLOWING
    trip = (-1, -1, 0.0)  # cycle, actuator (0-based), error [m] of a following-error trip
    heat = (-1, -1)  # cycle, actuator (0-based) of a winding at its thermal limit: the controlled stop from there
    theta_max = current_loop[0].theta_max
    for k in range(N + 1):
        dV, r, d, du, st = leg_geometry(pose, P1, P0, U, L)
        if np.any(st != OK):
            return k, out_pose, out_dV, out_dVd, out_F, out_iq_ref, out_drives, out_vcmd, trip, heat
        dVd = twist_jacobian_kernel(r, d, du) @ twist
        out_pose[k] = pose
        out_dV[k] = dV
        out_dVd[k] = dVd
        if k == N:
            break
        x_meas = quantize(dV, resolution)
        i = k % m
        if i == 0:
            n = k // m
            since, command, v_bus, tripped = bus_command(mode, n, since, x_meas, x_bus, T_b, limited, x_ref[n],
                                                         v_ref[n], F_ff[n], heat[0] >= 0, stop, guard, bus_servo,
                                                         I_x, I_v,
                                                         schedule, P1, P0, U, L)
            if tripped >= 0:
                trip = (k, tripped, x_meas[tripped] - x_ref[n, tripped])
            x_bus = x_meas
            newest = command if delay == 0 else pending.copy()  # the command sampled at t_n reaches the drives
            if n == 0:                                           # at t_n+1 (fieldbus transport delay)
                history[:] = start_history(mode, newest, T_b)
            else:
                history[2] = history[1]
                history[1] = history[0]
                history[0] = newest
            pending[:] = command
        iq_ref, v_cmd, limited = drive_loops(mode, x_meas, x_prev, T_s, (delay * m + i) * T_s, history, T_b, T_b,
                                             D_x, D_v, drive_servo, lead, tau_hold)
        x_prev = x_meas
        for j in range(6):
            F[j] = drive_cycle(drives[j], iq_ref[j], dV[j], dVd[j], n_c, current_loop)
            if heat[0] < 0 and drives[j, WINDING] >= theta_max:
                heat = (k, j)
        out_F[k] = F
        out_iq_ref[k] = iq_ref
        out_drives[k] = drives
        out_vcmd[k] = v_bus if mode == CST else v_cmd
        wext, _, alpha = air_step(pose, twist, alpha, T_s, air)
        pose, twist = mechanism_step(pose, twist, F, wext, T_s, n_mech, P1, P0, U, L, mass, com, inertia, g, m_c, B)
    return N + 1, out_pose, out_dV, out_dVd, out_F, out_iq_ref, out_drives, out_vcmd, trip, heat


def evaluate_reference(reference: Callable[[np.ndarray], np.ndarray] | np.ndarray, t: np.ndarray) -> np.ndarray:
    """(len(t), 6) poses from a callable t -> pose (vectorised if it can be) or an array already on t.

    A callable is only asked for t >= 0 (the servo instants)."""
    if not callable(reference):
        poses = np.asarray(reference, float)
    else:
        try:
            poses = np.asarray(reference(t), float)
            if poses.shape != (t.size, 6):
                raise ValueError
        except (ValueError, TypeError, IndexError):
            poses = np.array([np.asarray(reference(float(tk)), float) for tk in t])
    if poses.shape != (t.size, 6):
        raise ValueError(f"reference must give poses of shape ({t.size}, 6), got {poses.shape}")
    return poses


@njit
def _angle_rates_to_omega(poses, rates):
    omega = np.empty((poses.shape[0], 3))
    for i in range(poses.shape[0]):
        omega[i] = angular_velocity_map(poses[i, 3], poses[i, 4], poses[i, 5]) @ rates[i, 3:].copy()
    return omega


def reference_motion(poses: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Twist [v; omega] and its derivative along sampled poses (second-order finite differences)."""
    rates = np.gradient(poses, dt, axis=0, edge_order=2)
    twist = rates.copy()
    twist[:, 3:] = _angle_rates_to_omega(poses, rates)
    return twist, np.gradient(twist, dt, axis=0, edge_order=2)


def simulate_closed_loop(plat, reference, t_end: float, *, feedforward: str | None = None,
                         mechanism_substeps: int = 1, start_on_reference: bool = True,
                         model=None) -> SimulationResult:
    """Pose reference -> IK -> cascade -> drives -> mechanism; see the module docstring for the scheme.

    ``reference``: callable t -> pose, or an (N+1, 6) array on the servo instants t_k = k T_s, k = 0..N.
    ``start_on_reference``: the mechanism starts at the reference pose and velocity with the drives in
    steady state and the speed integrals at the model error (zero); else at rest at the first pose. ``model``: the
    platform whose masses the speed loops are scheduled on (``run_cascade``; default ``plat``).
    """
    ctrl = plat.params.control
    mode = ctrl.feedforward if feedforward is None else feedforward
    if mode not in FEEDFORWARD_MODES:
        raise ValueError(f"feedforward {mode!r}; allowed {', '.join(FEEDFORWARD_MODES)}")
    T_s, m = 1.0 / ctrl.servo_rate, ctrl.servo_steps_per_exchange
    N = int(round(t_end * ctrl.exchange_rate)) * m  # whole bus cycles
    if N < 1:
        raise ValueError(f"t_end = {t_end} s is shorter than one exchange period {m * T_s} s")
    t = np.arange(N + 1) * T_s
    pose_ref = evaluate_reference(reference, t)
    try:
        dV_ref = plat.inverse_kinematics(pose_ref)
    except UnreachablePoseError as exc:
        at = f" at t = {t[exc.index]:.4f} s" if exc.index is not None else ""
        raise UnreachablePoseError(f"reference{at}: {exc}", exc.actuator, exc.index) from exc
    twist_ref, twist_dot_ref = reference_motion(pose_ref, T_s)
    margs = plat.mechanism.args
    if mode == "full":
        F_model = inverse_dynamics_batch(pose_ref, twist_ref, twist_dot_ref, np.zeros_like(twist_ref), *margs)
    elif mode == "static":
        zeros = np.zeros_like(twist_ref)
        F_model = inverse_dynamics_batch(pose_ref, zeros, zeros, zeros, *margs)
    else:
        F_model = np.zeros_like(twist_ref)
    v_ref, F_ff = reference_stream(plat, mode, dV_ref[::m], F_model[::m])
    pose0 = pose_ref[0].copy()
    twist0 = twist_ref[0].copy() if start_on_reference else np.zeros(6)
    F0 = plat.mechanism.inverse_dynamics(pose0, twist0, twist_dot_ref[0] if start_on_reference else None)
    try:
        result = run_cascade(plat, dV_ref[::m], v_ref, F_ff, pose0, twist0, F0, mechanism_substeps,
                             I_v0=bumpless_speed_integral(F0, F_model[0]), model=model)
    except SimulationError as exc:
        raise SimulationError(f"the platform left the reachable workspace at t = {exc.args[1]:.4f} s") from exc
    result.pose_ref, result.dV_ref = pose_ref, dV_ref
    return result


def reference_stream(plat, feedforward: str, dV_ref: np.ndarray, F_model: np.ndarray):
    """The feed-forward of the bus-rate reference stream (what the inverse kinematics sends every exchange
    period): (velocity, force) from the positions and model forces there (``control.servo_feedforward``, with
    ``Platform.feedforward_lead``), the samples before t_0 extrapolated linearly."""
    dV_prev = np.vstack([2.0 * dV_ref[0] - dV_ref[1], dV_ref[:-1]])
    F_prev = np.vstack([2.0 * F_model[0] - F_model[1], F_model[:-1]])
    return servo_feedforward(feedforward, dV_ref, dV_prev, F_model, F_prev, 1.0 / plat.params.control.exchange_rate,
                             plat.feedforward_lead)


def run_cascade(plat, dV_ref: np.ndarray, v_ref: np.ndarray, F_ff: np.ndarray, pose0: np.ndarray,
                twist0: np.ndarray, F0: np.ndarray, mechanism_substeps: int = 1,
                I_v0: np.ndarray | None = None, model=None) -> SimulationResult:
    """The closed loop on given actuator references sampled at the exchange instants (N_b + 1, 6) each: position
    [m], velocity feed-forward [m/s], force feed-forward [N]; the drives start in steady state at force F0, the
    controller's speed integrals (in csv and csp its force offset: ``drive_modes.controller_loops``) at I_v0
    (default: the bumpless start on F_ff[0], as the controller node starts); the drives' own integrals at zero,
    their start command carrying F0; the speed loops scheduled on ``model``'s masses (a Platform of the same
    geometry: the controller's belief; default ``plat``'s). The result is on the servo instants; its v_ref and F_ff
    held between bus cycles."""
    ctrl = plat.params.control
    T_s, m = 1.0 / ctrl.servo_rate, ctrl.servo_steps_per_exchange
    mode = mode_index(ctrl.drive_mode)
    N = (dV_ref.shape[0] - 1) * m
    current_loop = plat.current_loop
    v0 = carriage_velocities(plat, pose0, twist0)
    drives = np.array([initial_drive_state(F0[j] / plat.params.motor.K_F, v0[j], current_loop) for j in range(6)])
    I_v = bumpless_speed_integral(F0, F_ff[0]) if I_v0 is None else np.array(I_v0, float)
    dV_ref, v_ref, F_ff = (np.ascontiguousarray(a, float) for a in (dV_ref, v_ref, F_ff))
    x0 = plat.inverse_kinematics(pose0, check_stroke=False)
    model = plat if model is None else model
    pending = start_command(mode, x0, v0, np.asarray(F0, float), m * T_s, np.diag(model.speed_inertia(pose0)))
    done, pose, dV, dVd, F, iq_ref, el, v_cmd, trip, heat = _closed_loop(
        dV_ref, v_ref, F_ff, np.asarray(pose0, float).copy(), np.asarray(twist0, float).copy(), drives,
        np.zeros(6), I_v, np.zeros(6), np.zeros(6), np.zeros((3, 4, 6)), pending, new_stop(),
        int(mechanism_substeps),
        ctrl.current_steps_per_servo, m, ctrl.command_delay, mode, plat.bus_servo, plat.servo, plat.drive_lead,
        current_loop, trip_guard(ctrl), model.schedule(pose0), air_record(plat.params.aero), *plat.mechanism.args)
    t = np.arange(N + 1) * T_s
    if done <= N:
        raise SimulationError("the platform left the reachable workspace", float(t[done]))
    trip_cycle, trip_actuator, trip_error = trip
    tripped = None if trip_cycle < 0 else {"t": float(trip_cycle * T_s), "actuator": int(trip_actuator) + 1,
                                           "error_m": float(trip_error), "limit_m": ctrl.following_error_limit}
    held = [np.repeat(a, m, axis=0)[:N + 1] for a in (dV_ref, v_ref, F_ff)]
    return SimulationResult(t, pose, None, dV, dVd, *held, F, iq_ref, el[:, :, I_D], el[:, :, I_Q],
                            el[:, :, U_D], el[:, :, U_Q], el[:, :, I_Q_PEAK], el[:, :, U_PEAK], v_cmd,
                            el[:, :, WINDING], tripped, thermal_trip(heat, el, T_s, plat.params.motor.winding_limit))


def thermal_trip(heat: tuple[int, int], el: np.ndarray, T_s: float, limit: float) -> dict | None:
    """``SimulationResult.thermal_trip`` of ``_closed_loop``'s (cycle, actuator), or None."""
    k, j = heat
    if k < 0:
        return None
    return {"t": float((k + 1) * T_s), "actuator": int(j) + 1, "rise_K": float(el[k, j, WINDING]), "limit_K": limit}


def carriage_velocities(plat, pose: np.ndarray, twist: np.ndarray) -> np.ndarray:
    """Carriage velocities dV' = J_t twist at a pose."""
    dV, r, d, du, _ = leg_geometry(pose, plat.geometry.P1, plat.geometry.P0, plat.geometry.U, plat.geometry.L)
    return twist_jacobian_kernel(r, d, du) @ twist


@dataclass
class MechanismResult:
    t: np.ndarray
    pose: np.ndarray
    twist: np.ndarray
    dV: np.ndarray
    dV_dot: np.ndarray


def simulate_mechanism(plat, forces: Callable[[float, np.ndarray, np.ndarray], np.ndarray], t_end: float,
                       pose0: np.ndarray, dt: float = 1e-4, twist0: np.ndarray | None = None) -> MechanismResult:
    """Open-loop rigid-body motion: forces(t, dV, dV_dot) -> F (6,) [N], held over each step dt (RK4)."""
    N = int(round(t_end / dt))
    pose = np.asarray(pose0, float).copy()
    twist = np.zeros(6) if twist0 is None else np.asarray(twist0, float).copy()
    g = plat.geometry
    out = {name: np.empty((N + 1, 6)) for name in ("pose", "twist", "dV", "dV_dot")}
    for k in range(N + 1):
        dV, r, d, du, st = leg_geometry(pose, g.P1, g.P0, g.U, g.L)
        if np.any(st != OK):
            raise SimulationError(f"the platform left the reachable workspace at t = {k * dt:.4f} s")
        dVd = twist_jacobian_kernel(r, d, du) @ twist
        out["pose"][k], out["twist"][k], out["dV"][k], out["dV_dot"][k] = pose, twist, dV, dVd
        if k < N:
            F = np.asarray(forces(k * dt, dV, dVd), float)
            pose, twist = mechanism_step(pose, twist, F, np.zeros(6), dt, 1, *plat.mechanism.args)
    return MechanismResult(np.arange(N + 1) * dt, **out)
