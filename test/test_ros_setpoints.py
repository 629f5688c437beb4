"""Setpoints over real DDS (docs/ros_interface.md, "Safety"): a bad one is rejected, said in the log and counted
on /diagnostics, and changes nothing; a fault that repeats every cycle floods neither; a flood of good ones is
limited (the newest wins) and the reference keeps the motion limits."""

from __future__ import annotations

import math
import re
import time

import numpy as np
import pytest

pytestmark = pytest.mark.slow  # runs the node graph
pytest.importorskip("rclpy")

from ros_support import MS, PERIOD_NS, pose_error, run_composed, setpoint  # noqa: E402

from stewart_lm import Platform  # noqa: E402
from stewart_lm.ros import interface as ifc  # noqa: E402
from stewart_lm.ros.diagnostics import Diagnostics  # noqa: E402

PLAT = Platform.default()
HOME = PLAT.home


def nan_position(ns):
    msg = setpoint(HOME)
    msg.pose.position.x = float("nan")
    return msg


def zero_quaternion(ns):
    msg = setpoint(HOME)
    o = msg.pose.orientation
    o.x = o.y = o.z = o.w = 0.0
    return msg


def long_quaternion(ns):
    msg = setpoint(HOME)
    msg.pose.orientation.w = 1.2  # the home orientation is (0, 0, 0, 1): norm 1.2
    return msg


MAX_AGE = 0.01  # [s] max_setpoint_age for this run: simulated time starts at 0, so 1 s would take 4000 cycles
BAD_SETPOINTS = [  # (published at [ms of simulated time], setpoint(ns), what the rejection must say)
    (5, nan_position, r"position or orientation is not finite"),
    (10, zero_quaternion, r"quaternion norm 0\.000000 is not 1"),
    (15, long_quaternion, r"quaternion norm 1\.200000 is not 1"),
    (20, lambda ns: setpoint([0.0, 0.0, 0.8, 0.0, 0.0, 0.0]), r"outside the workspace: actuator 1: arm too short"),
    (25, lambda ns: setpoint(HOME + [0.0, 0.2, 0.0, 0.0, 0.0, 0.0]), r"outside the workspace: .*stroke limit"),
    (30, lambda ns: setpoint(HOME, frame="map"), r"frame 'map' is not the fixed frame 'world'"),
    (35, lambda ns: setpoint(HOME, ns - 30 * MS), r"stale: stamped 0\.03\d s ago \(max_setpoint_age 0\.01 s\)"),
    (40, lambda ns: setpoint(HOME, ns + 200 * MS),
     r"stamped 0\.(19|20)\d s in the future \(max_setpoint_future 0\.1 s\)"),
]
GOOD_AT_MS = 50
GOOD = HOME + np.array([0.001, -0.001, 0.002, 0.0, np.radians(0.3), 0.0])


def test_bad_setpoints_are_rejected_and_change_nothing():
    bad = {ms * MS: make for ms, make, _ in BAD_SETPOINTS}

    def setpoints(ns):
        if ns in bad:
            return [bad[ns](ns)]
        return [setpoint(GOOD)] if ns == GOOD_AT_MS * MS else []

    rec, platform = run_composed(0.12, setpoint_at=setpoints,
                              node_overrides={"inverse_kinematics": {"max_setpoint_age": MAX_AGE}})
    assert platform.sim.finished
    logged = rec.logged("inverse_kinematics")  # each rejection is told in the log, /diagnostics counts them
    for ms, _, reason in BAD_SETPOINTS:
        pattern = r"^setpoint rejected \(" + reason + r".*\); keeping the last good target$"
        assert any(re.search(pattern, m) for m in logged), (ms, reason, logged)
    assert platform.inverse_kinematics.diag.counts == {"setpoint": len(BAD_SETPOINTS)}  # each once, nothing else
    messages = rec.messages("inverse_kinematics")
    assert any(re.search(r"; rejected in the last 1 s: setpoint \d$", m) for m in messages)  # counted, WARN
    assert any(m.startswith("tracking setpoints") for m in messages)  # and the good one after them was taken

    # until the good setpoint, the true pose and the reference stay at home
    t, pose = rec.pose_series(ifc.POSE)
    t_ref, ref = rec.pose_series(ifc.POSE_REFERENCE)
    before = t <= GOOD_AT_MS * MS
    assert before.sum() >= GOOD_AT_MS
    dx, da = pose_error(pose[before], HOME)
    print(f"bad setpoints: true pose within {dx:.2e} m / {da:.2e} rad of home")
    assert dx < 1e-6 and da < 1e-5
    assert np.abs(ref[t_ref <= GOOD_AT_MS * MS] - HOME).max() < 1e-12
    # the node did not die: the good setpoint after the bad ones is reached
    dx, da = pose_error(pose[-1:], GOOD)
    print(f"good setpoint after the bad ones: final error {dx:.2e} m / {da:.2e} rad")
    assert np.abs(ref[-1] - GOOD).max() < 1e-9
    assert dx < 1e-6 and da < 1e-5


def test_a_persistent_fault_does_not_flood_diagnostics_or_the_log():
    """Five non-finite setpoints every millisecond of simulated time for 3 s of wall time, then none for 2.5 s:
    inverse_kinematics' /diagnostics stays within one status per 0.1 s (plus the 1 s update), the log within
    LOG_PER_PERIOD lines per second and kind, every rejection is counted, and once a whole period passed
    without one the status drops back to OK."""
    phase = {"fault": True}

    def setpoints(ns):
        return [nan_position(ns)] * 5 if phase["fault"] else []  # on each /clock (1 kHz)

    def during(rec, platform):
        now = time.monotonic()
        phase.setdefault("t0", now)
        if phase["fault"] and now - phase["t0"] > 3.0:
            phase["fault"], phase["t1"] = False, now
        elif not phase["fault"] and now - phase["t1"] > 2.5 and platform.sim.duration > 0.0:
            platform.sim.duration = 0.0 if platform.sim.finished else platform.sim.k * PERIOD_NS * 1e-9 + 1e-3

    rec, platform = run_composed(1e3, setpoint_at=setpoints, during=during)
    assert platform.sim.finished and list(platform.inverse_kinematics.diag.counts) == ["setpoint"]
    ik = [(w, lvl, m) for (n, lvl, m), w in zip(rec.diagnostics, rec.diagnostics_wall, strict=True)
          if n == "/inverse_kinematics"]
    walls = np.array([w for w, _, _ in ik])
    faulty = [w for w, _, m in ik if "rejected" in m]
    span = faulty[-1] - faulty[0]
    rejected = platform.inverse_kinematics.diag.counts["setpoint"]
    print(f"/diagnostics of inverse_kinematics: {len(ik)} statuses, {len(faulty)} with rejections over {span:.1f} s; "
          f"{rejected} setpoints rejected")
    assert span >= 2.0 and rejected > 3 * Diagnostics.LOG_PER_PERIOD  # it lasted several periods of the status
    per_second = max(np.sum((walls >= w) & (walls < w + 1.0)) for w in walls)
    assert per_second <= 1 + round(1.0 / 0.1), per_second  # changes at most every 0.1 s, plus the 1 s update
    lines = [m for m in rec.logged("inverse_kinematics") if m.startswith("setpoint rejected")]
    assert len(lines) <= Diagnostics.LOG_PER_PERIOD * (math.ceil(span) + 2), len(lines)
    assert any("counted on /diagnostics only" in m for m in rec.logged("inverse_kinematics"))
    assert ik[-1][1] == 0 and "rejected" not in ik[-1][2], ik[-1]  # back to OK once the cause is gone
    values = {kv.key: kv.value for kv in platform.inverse_kinematics.diag.status({}).values}
    assert float(values["loop_rate_hz"]) > 0.0 and values["rejected_setpoint"] == str(rejected)


def test_setpoint_flood_newest_wins_and_reference_keeps_the_limits():
    """Ten good setpoints per control cycle, in 50 bursts (the test sends one on every /clock, every 4 cycles);
    in each burst nine are random poses around home (phi and psi too) and the newest is one fixed target.
    Newest wins: the reference goes straight to the target, monotonic, and never rolls or yaws; the flood is
    reported; the reference keeps the motion limits."""
    rng = np.random.default_rng(7)
    target = HOME + np.array([0.003, -0.002, 0.005, 0.0, np.radians(1.0), 0.0])
    first, bursts, sent = 20, 50, []

    def flood(ns):
        k = ns // PERIOD_NS
        if not first <= k < first + 4 * bursts:
            return []
        noise = [HOME + rng.uniform(-1, 1, 6) * [0.005, 0.005, 0.005, 0.01, 0.01, 0.01] for _ in range(9)]
        sent.append(k)
        return [setpoint(p) for p in noise] + [setpoint(target)]

    rec, platform = run_composed(0.1, setpoint_at=flood)
    assert platform.sim.finished and len(sent) == bursts
    assert "more than one setpoint per control cycle: only the newest is used" in rec.logged("inverse_kinematics")
    floods = platform.inverse_kinematics.diag.counts.get("flood", 0)
    print(f"flood: {floods} of {bursts} cycles reported")
    assert floods >= 0.9 * bursts
    assert "setpoint" not in platform.inverse_kinematics.diag.counts  # all were good

    t, ref = rec.pose_series(ifc.POSE_REFERENCE)
    np.testing.assert_array_equal(np.diff(t), MS)  # every observation (1 kHz)
    assert np.abs(ref[:, [3, 5]]).max() < 1e-12  # no random burst member was ever the target
    step = np.sign(target - HOME)
    back = [float((-step[c] * np.diff(ref[:, c])).max()) for c in (0, 1, 2, 4)]
    print("flood: largest step away from the target per observation, x y z theta:", np.round(back, 12))
    assert max(back) < 1e-8  # straight to the target (a burst member would jump it by mm); nm: the smoother
    np.testing.assert_allclose(ref[-1], target, rtol=0, atol=1e-9)
    dt = 1e-3
    v = np.diff(ref, axis=0) / dt
    a = np.diff(v, axis=0) / dt
    v_lim, a_lim = np.array(PLAT.params.motion.velocity), np.array(PLAT.params.motion.acceleration)
    print("flood: max |v| / limit", np.round(np.abs(v).max(axis=0) / v_lim, 3))
    print("flood: max |a| / limit", np.round(np.abs(a).max(axis=0) / a_lim, 3))
    assert np.all(np.abs(v).max(axis=0) <= v_lim * 1.01)
    assert np.all(np.abs(a).max(axis=0) <= a_lim * 1.01)
    assert np.abs(a[:, 2]).max() >= 0.9 * a_lim[2]  # the limits were what shaped it
    t_true, true = rec.pose_series(ifc.POSE)
    dx, da = pose_error(true[-1:], target)
    print(f"flood: true pose {dx:.2e} m / {da:.2e} rad from the target at the end")
    assert dx < 1e-5 and da < 1e-4
