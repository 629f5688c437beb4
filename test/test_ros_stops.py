"""The controlled stops over real DDS (docs/ros_interface.md, "Safety"): /platform/stop brakes the reference to rest
and refuses setpoints until /platform/resume, which is bumpless; /platform/home stops, returns home and holds,
saying so on platform/state; a following-error trip stops all six from where they are and holds, and a blind
reset is refused."""

from __future__ import annotations

import re

import numpy as np
import pytest

pytestmark = pytest.mark.slow  # runs the node graph
pytest.importorskip("rclpy")

from ros_support import ERROR, heave_stream, run_composed, setpoint  # noqa: E402
from stand_ins import ServiceCaller  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from stewart_lm import Platform, topics  # noqa: E402
from stewart_lm.ros import interface as ifc  # noqa: E402

PLAT = Platform.default()


def test_stop_brakes_to_rest_refuses_setpoints_and_resume_is_bumpless():
    """A 0.05 m/s heave ramp streamed at 1 kHz; /platform/stop at 0.15 s: the reference brakes to rest with the
    limits (no jump, never turning back), about v^2 / 2a = 0.125 mm further, and stays there while the stream
    goes on (refused: it now asks for 4 mm up); after /platform/resume at 0.35 s it goes there from where it stands."""
    v, stop_at, resume_at = 0.05, 0.15, 0.35
    home, end = PLAT.home, PLAT.home + np.array([0, 0, 0.004, 0, 0, 0])

    def setpoints(ns):
        t = ns * 1e-9
        if ns % 1_000_000:
            return []
        # the ramp until the stop is asked for, then the new target (refused until the resume: a service call
        # and the topic are not ordered, so the stream must not change meaning at the resume)
        return [setpoint(end if ifc.PLATFORM_STOP in calls else home + np.array([0, 0, v * t, 0, 0, 0]), ns)]

    calls = {}

    def during(rec, platform):
        caller = platform.others[0]
        for name, at in ((ifc.PLATFORM_STOP, stop_at), (ifc.PLATFORM_RESUME, resume_at)):
            if name not in calls and rec.clock_ns is not None and rec.clock_ns >= at * 1e9:
                calls[name] = (rec.clock_ns, caller.call(name))

    rec, platform = run_composed(0.6, setpoint_at=setpoints, during=during,
                                 extra_nodes=lambda: [ServiceCaller(ifc.PLATFORM_STOP, ifc.PLATFORM_RESUME)],
                                 listen=[(String, ifc.PLATFORM_STATE, ifc.STATE_QOS)])
    for name in (ifc.PLATFORM_STOP, ifc.PLATFORM_RESUME):
        assert calls[name][1].done() and calls[name][1].result().success, name
    t, ref = rec.pose_series(ifc.POSE_REFERENCE)
    t = t * 1e-9
    z = ref[:, 2] - home[2]
    vmax, amax = PLAT.params.motion.velocity[2], PLAT.params.motion.acceleration[2]
    dt = np.diff(t)
    assert np.all(np.abs(np.diff(z)) <= vmax * dt * (1 + 1e-9))  # no jump anywhere
    # the call goes out at ``stopped`` (sim time); the node takes it some cycles later, whenever the machine lets
    # it: so the windows below start where the reference reaches the braking point the service answered
    stopped = calls[ifc.PLATFORM_STOP][0] * 1e-9
    answer = calls[ifc.PLATFORM_STOP][1].result().message
    braking_point = float(re.search(r"at \[([^\]]+)\]", answer).group(1).split(",")[2]) - home[2]  # to 1 um
    before_resume = np.flatnonzero(t < resume_at)
    z_rest = z[before_resume[-1]]
    assert abs(z_rest - braking_point) <= 1e-6, (z_rest, braking_point)
    moving = np.flatnonzero((t < resume_at) & (np.abs(z - z_rest) > 1e-12))
    t_rest = t[moving[-1] + 1]  # from here on it stands still
    braking = (t >= stopped) & (t <= t_rest)
    assert np.all(np.diff(z[braking]) >= -1e-12)  # never turns back
    at_rest = z[(t >= t_rest) & (t < resume_at)]
    assert at_rest.size > 100 and np.ptp(at_rest) < 1e-12, np.ptp(at_rest)  # at rest, the stream refused
    assert at_rest[0] - np.interp(stopped, t, z) >= v * v / (2 * amax) * (1 - 1e-6)  # braked with the limit
    after = t > resume_at
    # from where it stood, down to the new target (a landing may pass it by a few nm: the home test says more)
    assert np.all(np.diff(z[after]) <= PLAT.params.control.encoder_resolution / 10)
    assert abs(z[-1] - 0.004) < 1e-9
    t_true, true = rec.pose_series(ifc.POSE)
    assert abs(true[-1, 2] - end[2]) < 1e-5
    stop_words = [m for n, lvl, m in rec.diagnostics if n == "/inverse_kinematics" and "stopped on request" in m]
    assert stop_words, "no WARN for the stop on /diagnostics"


def test_home_brakes_then_returns_home_at_the_limits_and_holds():
    """The ramp of the stop test; /platform/home at 0.15 s: the reference brakes to rest (never turning back),
    then goes home at the motion limits (no jump, never turning back) and holds there while the stream goes
    on (refused); /diagnostics says "at home"."""

    v, home_at = 0.05, 0.15
    home = PLAT.home

    def setpoints(ns):
        return [setpoint(home + np.array([0, 0, v * ns * 1e-9, 0, 0, 0]), ns)] if ns % 1_000_000 == 0 else []

    calls = {}

    def during(rec, platform):
        if "home" not in calls and rec.clock_ns is not None and rec.clock_ns >= home_at * 1e9:
            calls["home"] = (rec.clock_ns, platform.others[0].call(ifc.PLATFORM_HOME))

    rec, platform = run_composed(0.4, setpoint_at=setpoints, during=during,
                                 extra_nodes=lambda: [ServiceCaller(ifc.PLATFORM_HOME)],
                                 listen=[(String, ifc.PLATFORM_STATE, ifc.STATE_QOS)])
    asked, future = calls["home"]
    assert future.done() and future.result().success and "then home" in future.result().message
    t, ref = rec.pose_series(ifc.POSE_REFERENCE)
    t, z = t * 1e-9, ref[:, 2] - home[2]
    vmax = PLAT.params.motion.velocity[2]
    assert np.all(np.abs(np.diff(z)) <= vmax * np.diff(t) * (1 + 1e-9))  # no jump anywhere
    top = int(np.argmax(z))
    assert t[top] >= asked * 1e-9 and z[top] > v * home_at  # it braked from where the ramp had gone
    # up, then only down; the landing of the smoother's stage 1 may pass home by a few nm (4.8e-9 m seen in one
    # run of six), then settle on it: a tenth of the encoder resolution is allowed
    turn = PLAT.params.control.encoder_resolution / 10
    assert np.all(np.diff(z[:top + 1]) >= -1e-12) and np.all(np.diff(z[top:]) <= turn), np.diff(z[top:]).max()
    at_home = top + np.flatnonzero(np.abs(ref[top:] - home).max(axis=1) <= 1e-9)
    assert at_home.size > 50 and np.all(np.diff(at_home) == 1) and at_home[-1] == len(t) - 1  # home, and held
    _, true = rec.pose_series(ifc.POSE)
    assert np.abs(true[-1] - home).max() < 1e-5
    words = [m for n, _, m in rec.diagnostics if n == "/inverse_kinematics"]
    assert any(m.startswith("at home (/platform/home)") for m in words), words[-5:]
    states = [m.data for m in rec.heard[ifc.PLATFORM_STATE]]  # what a run waits for, and when
    assert states == [topics.FOLLOWING, topics.STOPPING, topics.HOMING, topics.AT_HOME], states
    assert at_home.size > 50  # it said at_home once the reference was there (before: the path home above)


def test_a_following_error_trip_stops_and_holds_the_platform_and_refuses_a_blind_reset():
    """A limit below what the servo can hold (0.2 um) on a moving stream: the controller trips, says which
    actuator and by how much on /diagnostics (ERROR), stops all six from where they are and holds them while
    the stream goes on; a reset with the reference elsewhere is refused (it would be a jump)."""
    calls = {}

    def during(rec, platform):
        if "reset" not in calls and rec.clock_ns is not None and rec.clock_ns >= 0.3e9:
            calls["reset"] = platform.others[0].call(ifc.CONTROLLER_RESET)

    rec, platform = run_composed(0.4, setpoint_at=heave_stream(), during=during,
                                 extra_nodes=lambda: [ServiceCaller(ifc.CONTROLLER_RESET)],
                                 node_overrides={"controller": {"control.following_error_limit": 2e-7}})
    trips = [m for n, lvl, m in rec.diagnostics if n == "/controller" and lvl == ERROR and "following error" in m]
    assert trips, "no ERROR for the trip on /diagnostics"
    assert re.search(r"following error of actuator [1-6]: [+-]\d\.\d{6} m beyond following_error_limit 2e-07 m",
                     trips[0]), trips[0]
    t, true = rec.pose_series(ifc.POSE)
    late = t > 0.3e9
    assert np.ptp(true[late], axis=0).max() < 1e-6  # at rest, the 4 Hz stream notwithstanding
    assert np.abs(true[late][-1] - PLAT.home).max() < 0.006  # stopped near where it was
    assert calls["reset"].done() and not calls["reset"].result().success
    assert "reset refused" in calls["reset"].result().message


def test_a_run_takes_the_platform_as_home_only_once_its_measured_pose_is_there():
    """`stewart-lm run`'s supervisor, after Ctrl-C: 'at_home' on platform/state (the reference is home) is not
    enough; the pose estimate (the encoders) must stand within HOME_TOLERANCE of the reference too. A drive that
    went to HOLD on the way leaves the reference home and the platform 9 mm above it (seen on a starved machine):
    that run must not say it returned home."""
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.executors import SingleThreadedExecutor

    from stewart_lm.ros.runs import HOME_TOLERANCE, Supervisor

    rclpy.init()
    try:
        sup, pub = Supervisor(""), rclpy.create_node("platform_stand_in")
        state = pub.create_publisher(String, topics.PLATFORM_STATE, ifc.STATE_QOS)
        reference = pub.create_publisher(PoseStamped, topics.POSE_REFERENCE, 10)
        estimate = pub.create_publisher(PoseStamped, topics.POSE_ESTIMATE, 10)
        executor = SingleThreadedExecutor()
        executor.add_node(sup)
        executor.add_node(pub)
        sup.ask_home()
        state.publish(String(data=topics.AT_HOME))

        def heard(measured: np.ndarray) -> bool:
            for _ in range(500):  # discovery, then one delivery: well under a second here
                reference.publish(ifc.pose_msg(PLAT.home, 0))
                estimate.publish(ifc.pose_msg(measured, 0))
                executor.spin_once(timeout_sec=0.01)
                kept = sup.poses.get("estimate", np.inf)
                if sup.state == topics.AT_HOME and np.allclose(kept, measured, rtol=0, atol=1e-12):
                    return True
            return False

        assert heard(PLAT.home + [0, 0, 0.0092, 0, 0, 0]) and not sup.at_home()
        assert heard(PLAT.home + [0, 0, 0, 0, 0, 2 * HOME_TOLERANCE]) and not sup.at_home()
        assert heard(PLAT.home + [0, 0, 0.5 * HOME_TOLERANCE, 0, 0, 0]) and sup.at_home()
        state.publish(String(data=topics.HOMING))
        for _ in range(500):
            executor.spin_once(timeout_sec=0.01)
            if sup.state == topics.HOMING:
                break
        assert sup.state == topics.HOMING and not sup.at_home()  # the measured pose alone is not home either
    finally:
        rclpy.try_shutdown()


@pytest.mark.parametrize("lost", [1, 3], ids=["one_lost", "all_lost"])
def test_a_run_calls_again_when_an_answer_does_not_come(monkeypatch, lost):
    """The run's supervisor makes a call unanswered within SERVICE_TIMEOUT again, SERVICE_ATTEMPTS times in all:
    under load a response was lost (a cold clone with a core busy: "no answer from platform_sim/set_parameters",
    the platform left where it stood). Here the stand-in's handler fails for the first ``lost`` requests (rclpy
    then sends no response): one lost, the second call is answered; all three lost, the run says so."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from std_srvs.srv import Trigger

    from stewart_lm.ros import runs

    monkeypatch.setattr(runs, "SERVICE_TIMEOUT", 0.3)
    rclpy.init()
    try:
        sup, server = runs.Supervisor(""), rclpy.create_node("home_stand_in")
        heard = []

        def answer(request, response):
            heard.append(request)
            if len(heard) <= lost:
                raise RuntimeError("this answer is lost")
            response.success = True
            return response

        server.create_service(Trigger, topics.PLATFORM_HOME, answer)
        executor = SingleThreadedExecutor()
        executor.add_node(sup)
        executor.add_node(server)
        sup.calls = [(sup.home, Trigger.Request())]
        for _ in range(1000):
            try:
                executor.spin_once(timeout_sec=0.01)
            except RuntimeError:
                pass
            if not sup.calling():
                break
        assert len(heard) == min(lost + 1, runs.SERVICE_ATTEMPTS)
        if lost < runs.SERVICE_ATTEMPTS:
            assert sup.failure == "" and sup.pending is None
        else:
            assert sup.failure == f"no answer from {sup.home.srv_name} to {runs.SERVICE_ATTEMPTS} calls"
    finally:
        rclpy.try_shutdown()
