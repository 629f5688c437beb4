"""Platform geometry: the transformation T, joint points (eq. 1-2), rail directions (eq. 4), the stroke.

Conventions (docs/model.md): pose = [x, y, z, phi, theta, psi] in m and rad, the moving-frame origin in the
fixed frame, T = Rz(psi) Ry(theta) Rx(phi). Actuator j's carriage sits at ``P0[j] + dV_j u[j]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .jit import njit
from .params import GeometryParams, stroke_limits

SQRT3 = math.sqrt(3.0)


@njit
def rotation(phi: float, theta: float, psi: float) -> np.ndarray:
    """Rotation part of the paper's matrix T = Rz(psi) Ry(theta) Rx(phi) (Section II)."""
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    R = np.empty((3, 3))
    R[0, 0] = cp * ct
    R[0, 1] = cp * st * sf - sp * cf
    R[0, 2] = cp * st * cf + sp * sf
    R[1, 0] = sp * ct
    R[1, 1] = sp * st * sf + cp * cf
    R[1, 2] = sp * st * cf - cp * sf
    R[2, 0] = -st
    R[2, 1] = ct * sf
    R[2, 2] = ct * cf
    return R


def about_point(poses: np.ndarray, centre: np.ndarray) -> np.ndarray:
    """Poses (..., 6) whose rotations turn about ``centre`` (a point of the platform frame [m]) instead of the
    platform's origin: position p + c - R(angles) c, R = Rz Ry Rx (a new array)."""
    out = np.array(poses, float)
    c = np.asarray(centre, float)
    for row in out.reshape(-1, 6):
        row[:3] += c - rotation(row[3], row[4], row[5]) @ c
    return out


@njit
def angular_velocity_map(phi: float, theta: float, psi: float) -> np.ndarray:
    """E with omega = E [phi', theta', psi'] (fixed-frame angular velocity of the ZYX angles)."""
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    E = np.zeros((3, 3))
    E[0, 0] = cp * ct
    E[1, 0] = sp * ct
    E[2, 0] = -st
    E[0, 1] = -sp
    E[1, 1] = cp
    E[2, 2] = 1.0
    return E


def rotation_120(sign: int = 1) -> np.ndarray:
    """R_{+120} of eq. 2 (sign=+1) or R_{-120} = R_{+120}^T (sign=-1).

    The paper prints R[0,0] = +1/2; a rotation by 120 degrees has cos(120) = -1/2 there (the printed matrix
    has determinant 1/2), so -1/2 it is.
    """
    R = np.array([[-0.5, -SQRT3 / 2.0, 0.0], [SQRT3 / 2.0, -0.5, 0.0], [0.0, 0.0, 1.0]])
    return R if sign > 0 else R.T


def corner_joints(r: float, f: float) -> np.ndarray:
    """Eq. 1: the two joints at one corner of a frame, [[-r + sqrt(3)/2 f, f/2, 0], [.., -f/2, 0]]."""
    x = -r + SQRT3 / 2.0 * f
    return np.array([[x, f / 2.0, 0.0], [x, -f / 2.0, 0.0]])


def frame_joints(r: float, f: float) -> np.ndarray:
    """All six joints of a frame: pair (1,2) by eq. 1, (3,4) = R_{+120} (1,2), (5,6) = R_{-120} (1,2)."""
    pair = corner_joints(r, f)
    return np.vstack([pair, pair @ rotation_120(+1).T, pair @ rotation_120(-1).T])


def rail_directions(P0: np.ndarray) -> np.ndarray:
    """Eq. 4: u_1 = (P02 - P01)/|P02 - P01|, u_2 = -u_1, and likewise for the pairs (3,4), (5,6)."""
    U = np.empty((6, 3))
    for k in (0, 2, 4):
        u = P0[k + 1] - P0[k]
        U[k] = u / np.linalg.norm(u)
        U[k + 1] = -U[k]
    return U


@dataclass(frozen=True)
class Geometry:
    """Numerical geometry of one platform: joints, rails, arm length, home pose, stroke limits."""

    P1: np.ndarray  # (6,3) moving-frame joints in moving-frame coordinates [m]
    P0: np.ndarray  # (6,3) rail origins (fixed-frame joints) in fixed-frame coordinates [m]
    U: np.ndarray  # (6,3) unit rail directions u_j
    L: float  # arm length [m]
    home: np.ndarray  # (6,) home pose
    stroke: tuple[float, float]  # (dV_min, dV_max) [m], the same for every actuator

    @classmethod
    def from_params(cls, p: GeometryParams) -> Geometry:
        P0 = frame_joints(p.r0, p.f0)
        return cls(
            P1=frame_joints(p.r1, p.f1),
            P0=P0,
            U=rail_directions(P0),
            L=p.arm_length,
            home=np.array([0.0, 0.0, p.home_z, 0.0, 0.0, 0.0]),
            stroke=stroke_limits(p),
        )

    def rail_ends(self) -> np.ndarray:
        """(6, 2, 3) fixed-frame end points of each rail's stroke, P0j + dV_min/max u_j [m]."""
        return self.P0[:, None, :] + np.array(self.stroke)[None, :, None] * self.U[:, None, :]


def quaternion_to_angles(x: float, y: float, z: float, w: float) -> np.ndarray:
    """Unit quaternion (x, y, z, w) -> paper angles [phi, theta, psi] with R = Rz(psi) Ry(theta) Rx(phi).

    From R of the quaternion: phi = atan2(R21, R22), theta = -asin(R20), psi = atan2(R10, R00); unique for
    |theta| < 90 deg (the whole workspace). The caller checks the norm; here it is normalised.
    """
    n = math.sqrt(x * x + y * y + z * z + w * w)
    x, y, z, w = x / n, y / n, z / n, w / n
    r20 = 2.0 * (x * z - w * y)
    r21 = 2.0 * (y * z + w * x)
    r22 = 1.0 - 2.0 * (x * x + y * y)
    r10 = 2.0 * (x * y + w * z)
    r00 = 1.0 - 2.0 * (y * y + z * z)
    return np.array([math.atan2(r21, r22), -math.asin(max(-1.0, min(1.0, r20))), math.atan2(r10, r00)])


def angles_to_quaternion(phi: float, theta: float, psi: float) -> np.ndarray:
    """Paper angles -> unit quaternion (x, y, z, w) of Rz(psi) Ry(theta) Rx(phi), w >= 0."""
    cf, sf = math.cos(phi / 2.0), math.sin(phi / 2.0)
    ct, st = math.cos(theta / 2.0), math.sin(theta / 2.0)
    cp, sp = math.cos(psi / 2.0), math.sin(psi / 2.0)
    q = np.array([
        sf * ct * cp - cf * st * sp,
        cf * st * cp + sf * ct * sp,
        cf * ct * sp - sf * st * cp,
        cf * ct * cp + sf * st * sp,
    ])
    return q if q[3] >= 0.0 else -q


@njit
def twist_from_rates(pose: np.ndarray, rates: np.ndarray, rate_dots: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pose-coordinate rates -> twist [v; omega] and its derivative: omega = E q_a', omega' = E q_a'' + E' q_a'.

    E' q_a' = phi' (theta' dE1/dtheta + psi' dE1/dpsi) + theta' psi' dE2/dpsi with the columns E1, E2 of E.
    """
    theta, psi = pose[4], pose[5]
    dphi, dtheta, dpsi = rates[3], rates[4], rates[5]
    E = angular_velocity_map(pose[3], theta, psi)
    ct, st, cp, sp = math.cos(theta), math.sin(theta), math.cos(psi), math.sin(psi)
    dE1_dtheta = np.array([-cp * st, -sp * st, -ct])
    dE1_dpsi = np.array([-sp * ct, cp * ct, 0.0])
    dE2_dpsi = np.array([-cp, -sp, 0.0])
    Edot_rates = dphi * (dtheta * dE1_dtheta + dpsi * dE1_dpsi) + dtheta * dpsi * dE2_dpsi
    twist = np.concatenate((rates[:3], E @ np.ascontiguousarray(rates[3:])))
    twist_dot = np.concatenate((rate_dots[:3], E @ np.ascontiguousarray(rate_dots[3:]) + Edot_rates))
    return twist, twist_dot
