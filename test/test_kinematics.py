"""Kinematics of the platform (paper Section II, eq. 1-13), checked against independent computations.

The reference inverse kinematics below builds its own joints (eq. 1 plus +-120 degree rotations), its own
rail directions (eq. 4) and its own rotation matrix (scipy), and solves |P0j + dV u_j - (o + R P1j)| = L
as a quadratic in dV, taking the smaller root (the paper's branch dV = x - sqrt(L^2 - y^2)).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from stewart_lm import ForwardKinematicsError, Platform, UnreachablePoseError, kinematics
from stewart_lm.geometry import corner_joints, frame_joints, rail_directions, rotation_120, stroke_limits
from stewart_lm.params import GeometryParams

SQ3 = math.sqrt(3.0)
# workspace of the random tests: +-40 mm and +-6 degrees around home
HALF_RANGE = np.array([0.04, 0.04, 0.04, math.radians(6), math.radians(6), math.radians(6)])


@pytest.fixture(scope="module")
def plat() -> Platform:
    return Platform.default()


def random_poses(plat: Platform, n: int, seed: int, half_range: np.ndarray = HALF_RANGE) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return plat.home + rng.uniform(-1.0, 1.0, (n, 6)) * half_range


# ---------------------------------------------------------------------------------------------------------
# independent reference geometry and IK
# ---------------------------------------------------------------------------------------------------------
def ref_joints(r: float, f: float) -> np.ndarray:
    """Eq. 1 for joints 1, 2; joints 3, 4 and 5, 6 by rotations of +120 and -120 degrees about z."""
    pair = np.array([[-r + SQ3 / 2 * f, f / 2, 0.0], [-r + SQ3 / 2 * f, -f / 2, 0.0]])
    rp = Rotation.from_euler("z", 120, degrees=True).as_matrix()
    rm = Rotation.from_euler("z", -120, degrees=True).as_matrix()
    return np.vstack([pair, pair @ rp.T, pair @ rm.T])


def ref_rails(P0: np.ndarray) -> np.ndarray:
    U = np.empty((6, 3))
    for k in (0, 2, 4):
        d = P0[k + 1] - P0[k]
        U[k] = d / math.sqrt(d @ d)
        U[k + 1] = -U[k]
    return U


def ref_rotation(poses: np.ndarray) -> np.ndarray:
    """R = Rz(psi) Ry(theta) Rx(phi) (intrinsic Z-Y-X) for poses (N, 6) -> (N, 3, 3)."""
    return Rotation.from_euler("ZYX", poses[:, [5, 4, 3]]).as_matrix()


def ref_ik(poses: np.ndarray, p: GeometryParams) -> np.ndarray:
    """Smaller root dV of |P0j + dV u_j - (o + R P1j)|^2 = L^2; NaN where the arm cannot reach the rail."""
    poses = np.atleast_2d(poses)
    P0, P1 = ref_joints(p.r0, p.f0), ref_joints(p.r1, p.f1)
    U = ref_rails(P0)
    joints = poses[:, None, :3] + np.einsum("nik,jk->nji", ref_rotation(poses), P1)  # (N, 6, 3)
    s = joints - P0[None]
    b = np.einsum("nji,ji->nj", s, U)  # dV^2 - 2 b dV + (|s|^2 - L^2) = 0
    c = np.einsum("nji,nji->nj", s, s) - p.arm_length**2
    disc = b * b - c
    with np.errstate(invalid="ignore"):
        return b - np.sqrt(disc)


def arm_lengths(poses: np.ndarray, dV: np.ndarray, p: GeometryParams) -> np.ndarray:
    """|carriage - joint| for each actuator, with the reference geometry."""
    P0, P1 = ref_joints(p.r0, p.f0), ref_joints(p.r1, p.f1)
    U = ref_rails(P0)
    joints = poses[:, None, :3] + np.einsum("nik,jk->nji", ref_rotation(poses), P1)
    carriages = P0[None] + dV[:, :, None] * U[None]
    return np.linalg.norm(carriages - joints, axis=2)


# ---------------------------------------------------------------------------------------------------------
# inverse kinematics
# ---------------------------------------------------------------------------------------------------------
def test_ik_matches_independent_quadratic_solution(plat):
    gp = plat.params.geometry
    poses = random_poses(plat, 2000, seed=1)
    dV = plat.inverse_kinematics(poses)
    expected = ref_ik(poses, gp)
    assert np.all(np.isfinite(expected))
    err = np.max(np.abs(dV - expected))
    assert err < 1e-12, f"max IK discrepancy {err:.3e} m"
    # and the result really puts every carriage at arm's length from its joint
    assert np.max(np.abs(arm_lengths(poses, dV, gp) - gp.arm_length)) < 1e-12


def test_ik_takes_the_smaller_root_outside_the_workspace_too(plat):
    """Wider poses (stroke check off): still the paper's branch, and never the other root."""
    gp = plat.params.geometry
    poses = random_poses(plat, 500, seed=2, half_range=np.array([0.12, 0.12, 0.12, 0.3, 0.3, 0.3]))
    expected = ref_ik(poses, gp)
    reachable = np.all(np.isfinite(expected), axis=1)
    assert 50 < reachable.sum() < 500  # the sample contains both kinds
    dV = plat.inverse_kinematics(poses[reachable], check_stroke=False)
    assert np.max(np.abs(dV - expected[reachable])) < 1e-12
    for pose, ref in zip(poses[~reachable][:20], expected[~reachable][:20], strict=True):
        with pytest.raises(UnreachablePoseError, match="arm too short") as info:
            plat.inverse_kinematics(pose, check_stroke=False)
        assert info.value.actuator == int(np.argmax(np.isnan(ref))) + 1


def test_home_pose_gives_equal_actuators(plat):
    gp = plat.params.geometry
    assert gp.r0 == gp.r1 and gp.f0 == gp.f1  # the joints sit above the rail origins
    np.testing.assert_array_equal(plat.home, [0.0, 0.0, 0.45, 0.0, 0.0, 0.0])
    dV = plat.inverse_kinematics(plat.home)
    expected = -math.sqrt(0.7**2 - 0.45**2)
    assert expected == pytest.approx(-0.5361902647381804, abs=1e-15)
    np.testing.assert_allclose(dV, np.full(6, expected), rtol=0, atol=1e-15)


def test_ik_three_fold_symmetry(plat):
    """Rotating the whole configuration by +120 degrees about z moves actuator j's value to j + 2."""
    poses = random_poses(plat, 200, seed=3)
    Rz = Rotation.from_euler("z", 120, degrees=True)
    rotated = np.empty_like(poses)
    rotated[:, :3] = Rz.apply(poses[:, :3])
    R = Rz * Rotation.from_euler("ZYX", poses[:, [5, 4, 3]]) * Rz.inv()
    rotated[:, [5, 4, 3]] = R.as_euler("ZYX")
    dV = plat.inverse_kinematics(poses)
    dV_rot = plat.inverse_kinematics(rotated)
    np.testing.assert_allclose(dV_rot, np.roll(dV, 2, axis=1), rtol=0, atol=1e-12)
    assert np.max(np.abs(dV_rot - dV)) > 1e-3  # the permutation matters


def test_batched_ik_equals_single_pose_ik(plat):
    poses = random_poses(plat, 50, seed=4)
    batch = plat.inverse_kinematics(poses)
    assert batch.shape == (50, 6)
    single = np.array([plat.inverse_kinematics(p) for p in poses])
    assert all(plat.inverse_kinematics(p).shape == (6,) for p in poses[:3])
    np.testing.assert_array_equal(batch, single)
    np.testing.assert_array_equal(plat.inverse_kinematics(list(plat.home)), plat.inverse_kinematics(plat.home))


@pytest.mark.parametrize("shape", [(5,), (7,), (2, 3), (6, 1), (2, 2, 6), ()])
def test_ik_rejects_wrong_shapes(plat, shape):
    with pytest.raises(ValueError, match="shape"):
        plat.inverse_kinematics(np.full(shape, 0.1))


# ---------------------------------------------------------------------------------------------------------
# unreachable poses
# ---------------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
@pytest.mark.parametrize("k", [0, 2, 4])
def test_non_finite_pose_is_unreachable(plat, bad, k):
    pose = plat.home
    pose[k] = bad
    with pytest.raises(UnreachablePoseError, match="not finite"):
        plat.inverse_kinematics(pose)
    with pytest.raises(UnreachablePoseError, match="not finite"):
        plat.inverse_kinematics(pose, check_stroke=False)


def test_arm_too_short(plat):
    pose = plat.home
    pose[2] = 0.8  # above L = 0.7: no arm reaches the rails
    with pytest.raises(UnreachablePoseError, match="arm too short") as info:
        plat.inverse_kinematics(pose)
    assert info.value.actuator == 1 and info.value.index is None
    assert isinstance(info.value, ValueError)


def test_arm_too_short_names_the_actuator(plat):
    # shift along -x: joints 1 and 2 move away from their rail (the line x = -0.4567) more than the others
    pose = plat.home + np.array([-0.6, 0, 0, 0, 0, 0])
    ref = ref_ik(pose[None], plat.params.geometry)[0]
    assert np.isnan(ref[0]) and np.isnan(ref[1]) and np.all(np.isfinite(ref[2:]))
    with pytest.raises(UnreachablePoseError, match="actuator 1: arm too short") as info:
        plat.inverse_kinematics(pose, check_stroke=False)
    assert info.value.actuator == 1
    # tilting about x lifts joints 5, 6 (y > 0) and lowers 3, 4 (y < 0): only 5 and 6 lose the rail
    pose = plat.home + np.array([0, 0, 0.2, math.radians(25), 0, 0])
    ref = ref_ik(pose[None], plat.params.geometry)[0]
    assert list(np.flatnonzero(np.isnan(ref)) + 1) == [5, 6]
    with pytest.raises(UnreachablePoseError, match="actuator 5: arm too short") as info:
        plat.inverse_kinematics(pose, check_stroke=False)
    assert info.value.actuator == 5


def test_stroke_limit(plat):
    lo, hi = plat.stroke
    pose = plat.home + np.array([0, 0.2, 0, 0, 0, 0])  # carriage 1 runs 0.2 m further toward its corner
    with pytest.raises(UnreachablePoseError, match="stroke limit") as info:
        plat.inverse_kinematics(pose)
    assert info.value.actuator == 1
    dV = plat.inverse_kinematics(pose, check_stroke=False)  # check_stroke=False skips the check
    assert dV[0] == pytest.approx(-0.2 - math.sqrt(0.7**2 - 0.45**2), abs=1e-12)
    assert dV[0] < lo and np.all((dV[1:] >= lo) & (dV[1:] <= hi))
    np.testing.assert_allclose(dV, ref_ik(pose[None], plat.params.geometry)[0], rtol=0, atol=1e-12)
    # the upper end: platform raised until the carriages pass dV_max = -0.03 towards their partners
    high = plat.home
    high[2] = 0.6995
    assert np.all(plat.inverse_kinematics(high, check_stroke=False) > hi)
    with pytest.raises(UnreachablePoseError, match="stroke limit"):
        plat.inverse_kinematics(high)


def test_batch_error_names_the_row(plat):
    poses = np.tile(plat.home, (5, 1))
    poses[3, 1] = 0.2
    with pytest.raises(UnreachablePoseError, match="pose 3") as info:
        plat.inverse_kinematics(poses)
    assert info.value.index == 3 and info.value.actuator == 1
    assert "stroke limit" in str(info.value)
    assert plat.inverse_kinematics(poses, check_stroke=False).shape == (5, 6)
    poses[1, 2] = 0.8
    with pytest.raises(UnreachablePoseError, match="pose 1: actuator 1: arm too short") as info:
        plat.inverse_kinematics(poses, check_stroke=False)
    assert info.value.index == 1


# ---------------------------------------------------------------------------------------------------------
# geometry
# ---------------------------------------------------------------------------------------------------------
def test_rotation_120_is_a_proper_rotation_by_120_degrees():
    for sign in (+1, -1):
        R = rotation_120(sign)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-15)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-15)
        angle = math.atan2(R[1, 0], R[0, 0])
        assert math.degrees(angle) == pytest.approx(120.0 * sign, abs=1e-12)
    assert rotation_120(+1)[0, 0] == -0.5  # the paper prints +1/2 (a typo: det would be 1/2)
    np.testing.assert_allclose(np.linalg.matrix_power(rotation_120(+1), 3), np.eye(3), atol=1e-15)
    np.testing.assert_allclose(rotation_120(+1) @ rotation_120(-1), np.eye(3), atol=1e-15)


def test_corner_joints_eq1():
    pair = corner_joints(0.5, 0.05)
    np.testing.assert_allclose(pair, [[-0.45669872981077807, 0.025, 0.0], [-0.45669872981077807, -0.025, 0.0]],
                               rtol=0, atol=1e-16)


@pytest.mark.parametrize("r, f", [(0.5, 0.05), (0.3, 0.2), (1.2, 0.7)])
def test_frame_joints_three_fold_symmetry(r, f):
    P = frame_joints(r, f)
    np.testing.assert_allclose(P, ref_joints(r, f), rtol=0, atol=1e-15)
    R = Rotation.from_euler("z", 120, degrees=True).as_matrix()
    # rotating the frame by +120 degrees maps pair (1,2) -> (3,4) -> (5,6) -> (1,2)
    np.testing.assert_allclose(P @ R.T, np.roll(P, -2, axis=0), rtol=0, atol=1e-15)
    radius = math.hypot(r - SQ3 / 2 * f, f / 2)
    np.testing.assert_allclose(np.linalg.norm(P, axis=1), radius, rtol=1e-15)
    np.testing.assert_array_equal(P[:, 2], 0.0)
    for k in (0, 2, 4):  # the two joints of a corner are f apart
        assert np.linalg.norm(P[k + 1] - P[k]) == pytest.approx(f, rel=1e-14)


def test_rail_directions(plat):
    g = plat.geometry
    U = rail_directions(g.P0)
    np.testing.assert_allclose(np.linalg.norm(U, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(U[1::2], -U[0::2], atol=0)
    np.testing.assert_allclose(U[0], [0.0, -1.0, 0.0], atol=1e-15)  # P02 - P01 = (0, -f0, 0)
    np.testing.assert_allclose(U[2], [SQ3 / 2, 0.5, 0.0], atol=1e-15)
    np.testing.assert_allclose(U[4], [-SQ3 / 2, 0.5, 0.0], atol=1e-15)
    # each rail is tangent: perpendicular to the direction from the centre to its midpoint
    for k in (0, 2, 4):
        mid = (g.P0[k] + g.P0[k + 1]) / 2
        assert abs(U[k] @ mid) < 1e-15
    np.testing.assert_allclose(g.U, ref_rails(ref_joints(0.5, 0.05)), atol=1e-15)


def test_stroke_limits_by_hand(plat):
    # defaults: r0 = 0.5, f0 = 0.05, carriage c = 0.1, clearance 0.01
    a = 0.5 - SQ3 / 2 * 0.05  # distance of the rail lines from the centre
    dv_max = (0.05 - 0.1 - 0.01) / 2
    dv_min = 0.05 / 2 - SQ3 * a + 0.1 / 2 + 0.01
    assert a == pytest.approx(0.456698729810778, abs=1e-14)
    assert dv_min == pytest.approx(-0.706025403784439, abs=1e-14)
    assert dv_max == pytest.approx(-0.03, abs=1e-15)
    assert plat.stroke == pytest.approx((dv_min, dv_max), abs=1e-15)
    assert stroke_limits(GeometryParams()) == pytest.approx((-0.706025403784439, -0.03), abs=1e-14)


def test_stroke_min_keeps_clear_of_the_rail_triangle_corner(plat):
    """The corner where rail 1 meets a neighbouring rail line lies at dV = f0/2 - sqrt(3) a along rail 1."""
    P0 = ref_joints(0.5, 0.05)
    U = ref_rails(P0)
    corners = []
    for k in (2, 4):  # solve P0[0] + t U[0] = P0[k] + s U[k] in the xy plane
        A = np.column_stack([U[0, :2], -U[k, :2]])
        t, _ = np.linalg.solve(A, P0[k, :2] - P0[0, :2])
        corners.append(t)
    corner = min(corners)  # the corner in the direction dV < 0
    a = 0.5 - SQ3 / 2 * 0.05
    assert corner == pytest.approx(0.025 - SQ3 * a, abs=1e-12)
    assert plat.stroke[0] == pytest.approx(corner + 0.1 / 2 + 0.01, abs=1e-12)
    assert max(corners) == pytest.approx(0.025 + SQ3 * a, abs=1e-12)


# ---------------------------------------------------------------------------------------------------------
# forward kinematics
# ---------------------------------------------------------------------------------------------------------
def test_fk_round_trip(plat):
    poses = random_poses(plat, 2000, seed=5)
    dVs = plat.inverse_kinematics(poses)
    iterations = np.empty(len(poses), dtype=int)
    errors = np.empty(len(poses))
    for i, (pose, dV) in enumerate(zip(poses, dVs, strict=True)):
        result = plat.forward_kinematics_solve(dV)  # warm start from home
        assert result.converged, f"pose {i} did not converge: {result}"
        assert result.residual <= 1e-12
        iterations[i] = result.iterations
        errors[i] = np.max(np.abs(result.pose - pose))
    print(f"FK round trip: max pose error {errors.max():.3e}, iterations {np.bincount(iterations)}")
    assert errors.max() < 1e-9
    assert iterations.max() <= 8
    assert iterations.min() >= 1  # home is not the answer: Newton had work to do
    np.testing.assert_allclose(plat.forward_kinematics(dVs[0]), poses[0], rtol=0, atol=1e-9)


def test_fk_with_exact_guess_needs_no_iteration(plat):
    pose = random_poses(plat, 1, seed=6)[0]
    result = plat.forward_kinematics_solve(plat.inverse_kinematics(pose), guess=pose)
    assert result.converged and result.iterations <= 1
    np.testing.assert_allclose(result.pose, pose, rtol=0, atol=1e-12)


@pytest.mark.parametrize("value", [0.5, 0.06, 5.0, -5.0])
def test_fk_unreachable_dv_is_explicit(plat, value):
    # On the paper's branch dV_j <= x_j, and x_1 + x_2 = u_1 . (joint_1 - joint_2) + f0 <= f1 + f0 = 0.1, so
    # all dV = 0.06 or 0.5 is impossible; |dV| = 5 puts carriages 1 and 2 about 10 m apart, beyond 2 L + f1.
    dV = np.full(6, value)
    result = plat.forward_kinematics_solve(dV)
    assert not result.converged
    assert result.residual > 1e-3
    true_residual = np.max(np.abs(plat.inverse_kinematics(result.pose, check_stroke=False) - dV))
    assert result.residual == pytest.approx(true_residual, rel=1e-9)
    with pytest.raises(ForwardKinematicsError, match="did not converge"):
        plat.forward_kinematics(dV)


def test_fk_never_returns_a_silent_wrong_pose(plat):
    """Random actuator vectors (many unreachable): converged means IK(pose) = dV, else an error."""
    gp = plat.params.geometry
    lo, hi = plat.stroke
    rng = np.random.default_rng(7)
    targets = rng.uniform(lo, hi, (150, 6))
    n_ok = 0
    for dV in targets:
        result = plat.forward_kinematics_solve(dV)
        if result.converged:
            n_ok += 1
            ref = ref_ik(result.pose[None], gp)[0]
            assert np.max(np.abs(ref - dV)) < 1e-11
        else:
            assert result.residual > 1e-12
            with pytest.raises(ForwardKinematicsError):
                plat.forward_kinematics(dV)
    assert n_ok < len(targets)  # the sample must exercise the failure path


def test_fk_through_a_singularity_of_the_legs_reports_not_converged(plat):
    """Newton's path from this guess runs onto a leg singularity (a non-finite Jacobian): the solver stops there
    with its failure flag, where numba's solve raised LinAlgError (the braking probe found it)."""
    dV = [-0.415213689631315, -0.14132251851450645, -0.08870805280045244, -0.036, -0.5321216960298089,
          -0.5661187682423755]
    result = plat.forward_kinematics_solve(dV, guess=[0.06, 0.12, 0.57, -0.3, 0.15, 0.0])
    assert not result.converged and result.residual == pytest.approx(0.0455, abs=1e-4)
    with pytest.raises(ForwardKinematicsError, match="did not converge"):
        plat.forward_kinematics(dV, [0.06, 0.12, 0.57, -0.3, 0.15, 0.0])


@pytest.mark.parametrize("dV", [np.full(6, np.nan), [-0.5] * 5 + [np.inf], [-0.5] * 5, np.zeros((2, 6))])
def test_fk_rejects_bad_input(plat, dV):
    with pytest.raises(ValueError, match="finite") as info:
        plat.forward_kinematics_solve(dV)
    assert not isinstance(info.value, ForwardKinematicsError)
    with pytest.raises(ValueError, match="finite"):
        plat.forward_kinematics(dV)


def test_fk_rejects_unreachable_guess(plat):
    guess = plat.home
    guess[2] = 0.8
    with pytest.raises(ValueError, match="guess"):
        plat.forward_kinematics_solve(plat.inverse_kinematics(plat.home), guess=guess)


# ---------------------------------------------------------------------------------------------------------
# Jacobian
# ---------------------------------------------------------------------------------------------------------
def test_jacobian_matches_central_differences(plat):
    poses = random_poses(plat, 300, seed=8)
    h = 1e-6
    worst = 0.0
    for pose in poses:
        J = plat.jacobian(pose)
        assert J.shape == (6, 6)
        fd = np.empty((6, 6))
        for k in range(6):
            step = np.zeros(6)
            step[k] = h
            fd[:, k] = (plat.inverse_kinematics(pose + step, check_stroke=False)
                        - plat.inverse_kinematics(pose - step, check_stroke=False)) / (2 * h)
        scale = np.max(np.abs(J))
        worst = max(worst, np.max(np.abs(J - fd)) / scale)
    print(f"Jacobian vs central differences: max relative error {worst:.3e}")
    assert worst < 1e-6


def test_jacobian_at_home_by_hand(plat):
    """At home d_j = q u_j + z e_z with q = sqrt(L^2 - z^2), so row j = [d_j, P1j x d_j] / q."""
    z, L = 0.45, 0.7
    q = math.sqrt(L * L - z * z)
    P1 = ref_joints(0.5, 0.05)
    U = ref_rails(ref_joints(0.5, 0.05))  # P0 = P1 for the default geometry
    d = q * U + np.array([0.0, 0.0, z])
    expected = np.hstack([d, np.cross(P1, d)]) / q
    np.testing.assert_allclose(plat.jacobian(plat.home), expected, rtol=0, atol=1e-14)
    assert expected[0, 2] == pytest.approx(0.45 / 0.5361902647381804, rel=1e-14)


# ---------------------------------------------------------------------------------------------------------
# conditioning and workspace
# ---------------------------------------------------------------------------------------------------------
def test_conditioning_range_and_ordering(plat):
    c_home = plat.conditioning(plat.home)
    assert 0.0 < c_home <= 1.0
    for pose in random_poses(plat, 50, seed=9):
        assert 0.0 < plat.conditioning(pose) <= 1.0
    tilted = plat.home
    tilted[3] = math.radians(30)
    assert kinematics.workspace_violations(plat.geometry, tilted) == []  # tilted, still reachable, in the stroke
    c_tilted = plat.conditioning(tilted)
    assert 0.0 < c_tilted < 0.5 * c_home
    print(f"conditioning: home {c_home:.4f}, 30 deg roll {c_tilted:.4f}")


def test_conditioning_at_home_by_hand(plat):
    """s_min / s_max of J_t at home with its rotation columns divided by the joint-circle radius |P1j|."""
    z, L = 0.45, 0.7
    q = math.sqrt(L * L - z * z)
    P1 = ref_joints(0.5, 0.05)
    d = q * ref_rails(ref_joints(0.5, 0.05)) + np.array([0.0, 0.0, z])
    radius = math.hypot(0.5 - SQ3 / 2 * 0.05, 0.025)
    Jt = np.hstack([d, np.cross(P1, d) / radius]) / q
    s = np.linalg.svd(Jt, compute_uv=False)
    assert plat.conditioning(plat.home) == pytest.approx(s[-1] / s[0], rel=1e-12)
    assert plat.conditioning(plat.home) == pytest.approx(0.59139, abs=1e-5)


def test_conditioning_at_random_poses_from_finite_differences(plat):
    """J_t rebuilt independently: central differences of the reference IK give d(dV)/d(pose); the map from
    Euler-angle rates to the angular velocity comes from differencing scipy rotation matrices."""
    gp = plat.params.geometry
    radius = math.hypot(gp.r1 - SQ3 / 2 * gp.f1, gp.f1 / 2)
    h = 1e-6
    values = []
    for pose in random_poses(plat, 20, seed=11, half_range=2.5 * HALF_RANGE):
        steps = np.eye(6) * h
        J_pose = (ref_ik(pose + steps, gp) - ref_ik(pose - steps, gp)).T / (2 * h)
        R = ref_rotation(pose[None])[0]
        E = np.empty((3, 3))
        for k in range(3):
            dR = (ref_rotation((pose + steps[3 + k])[None])[0] - ref_rotation((pose - steps[3 + k])[None])[0]) / (2 * h)
            W = dR @ R.T  # skew matrix [omega]x of a unit rate of angle k
            E[:, k] = [W[2, 1], W[0, 2], W[1, 0]]
        Jt = J_pose.copy()
        Jt[:, 3:] = J_pose[:, 3:] @ np.linalg.inv(E) / radius
        sv = np.linalg.svd(Jt, compute_uv=False)
        assert plat.conditioning(pose) == pytest.approx(sv[-1] / sv[0], rel=1e-6)
        values.append(sv[-1] / sv[0])
    assert np.ptp(values) > 0.01  # the sample is not one symmetric configuration


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_conditioning_at_a_singular_pose(plat):
    singular = np.array([0.0, 0.0, 0.7, 0.0, 0.0, 0.0])  # z = L: every arm stands vertical, d.u = 0
    np.testing.assert_allclose(plat.inverse_kinematics(singular, check_stroke=False), 0.0, atol=1e-15)
    assert plat.conditioning(singular) == 0.0
    assert len(plat.workspace_violations(singular)) == 6  # beyond the stroke on every rail


def test_workspace_violations(plat):
    assert plat.workspace_violations(plat.home) == []
    assert plat.workspace_violations(random_poses(plat, 1, seed=10)[0]) == []
    pose = plat.home + np.array([0, 0.2, 0, 0, 0, 0])
    problems = plat.workspace_violations(pose)
    assert len(problems) == 1
    assert problems[0].startswith("actuator 1: stroke limit")
    assert "-0.7362" in problems[0]
    high = plat.home
    high[2] = 0.6995  # every carriage beyond dV_max
    problems = plat.workspace_violations(high)
    assert [p.split(":")[0] for p in problems] == [f"actuator {j}" for j in range(1, 7)]
    assert all("stroke limit" in p for p in problems)
    far = plat.home
    far[2] = 0.8
    problems = plat.workspace_violations(far)
    assert len(problems) == 6 and all("arm too short" in p for p in problems)
    assert plat.workspace_violations(np.zeros(5)) == ["pose must have shape (6,), got (5,)"]


def test_leg_points_are_the_paper_geometry(plat):
    """Carriages at P0j + dV_j u_j, joints at x + R P1j (scipy rotation), arms of length L; rails end at the
    stroke limits."""
    from stewart_lm.kinematics import leg_points

    g = plat.geometry
    for pose in random_poses(plat, 50, seed=11):
        dV, carriages, joints = leg_points(g, pose)
        R = Rotation.from_euler("ZYX", pose[[5, 4, 3]]).as_matrix()
        np.testing.assert_allclose(joints, pose[:3] + g.P1 @ R.T, rtol=0, atol=1e-14)
        np.testing.assert_allclose(carriages, g.P0 + dV[:, None] * g.U, rtol=0, atol=1e-14)
        np.testing.assert_allclose(np.linalg.norm(joints - carriages, axis=1), g.L, rtol=0, atol=1e-14)
        np.testing.assert_allclose(dV, plat.inverse_kinematics(pose), rtol=0, atol=0)
    ends = g.rail_ends()
    np.testing.assert_allclose(np.linalg.norm(ends[:, 1] - ends[:, 0], axis=1), g.stroke[1] - g.stroke[0])
    np.testing.assert_allclose(ends[:, 0], g.P0 + g.stroke[0] * g.U)
