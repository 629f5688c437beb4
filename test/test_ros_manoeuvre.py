"""The manoeuvre node: a checked manoeuvre played into the simulated graph is flown; one that would break a
motor limit is refused before anything moves, naming the limit."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")

from ros_support import run_composed  # noqa: E402

from stewart_lm import Platform  # noqa: E402
from stewart_lm.manoeuvre import load_manoeuvre  # noqa: E402
from stewart_lm.ros import graph  # noqa: E402
from stewart_lm.ros import interface as ifc  # noqa: E402
from stewart_lm.ros.manoeuvre import ManoeuvrePlayer  # noqa: E402

PLAT = Platform.default()


def manoeuvre_file(tmp_path, amplitude, frequency, duration, fade):
    path = tmp_path / "short.yaml"
    path.write_text("/**:\n  ros__parameters:\n    manoeuvre:\n      name: short\n      kind: sine\n"
                    f"      amplitude: {list(amplitude)}\n      frequency: {frequency}\n"
                    f"      duration: {duration}\n      fade: {fade}\n")
    return path


@pytest.mark.slow
def test_a_manoeuvre_is_flown_through_the_graph(tmp_path):
    path = manoeuvre_file(tmp_path, [0, 0, 0.002, 0, 0.01, 0], 5.0, 0.3, 0.1)
    man = load_manoeuvre(path)
    from rclpy.parameter import Parameter
    from visualization_msgs.msg import MarkerArray

    rec, platform = run_composed(0.4, listen=[(MarkerArray, ifc.MARKERS)], extra_nodes=lambda: [
        ManoeuvrePlayer(parameter_overrides=[Parameter("manoeuvre", value=str(path)), Parameter("rate", value=1000.0),
                                             Parameter("start_delay", value=0.02)])])
    player, markers = platform.others[-1], rec.heard[ifc.MARKERS]
    assert platform.sim.finished and player.finished
    t_true, true = rec.pose_series(ifc.POSE)
    t_ref, ref = rec.pose_series(ifc.POSE_REFERENCE)
    common = np.intersect1d(t_true, t_ref)
    true, ref = true[np.searchsorted(t_true, common)], ref[np.searchsorted(t_ref, common)]
    planned = man.poses(PLAT.home, common * 1e-9 - 0.02)
    assert np.ptp(true[:, 2]) == pytest.approx(np.ptp(planned[:, 2]), rel=0.1)  # it moved the planned amount
    assert np.abs(true - ref).max(axis=0)[[2, 4]].max() < 2e-5
    # the reference follows the played manoeuvre within the smoothing and setpoint latency (a few ms)
    assert np.abs(ref - planned)[:, 2].max() < 0.25 * 0.002
    np.testing.assert_allclose(true[-1], PLAT.home, atol=5e-5)  # back home at the end
    assert any("done" in m for m in rec.messages("manoeuvre"))
    # the MarkerArray for RViz / Foxglove: its platform outline is the true pose's joint ring
    assert len(markers) >= 10
    last = markers[-1]
    ring = np.array([[p.x, p.y, p.z] for p in last.markers[3].points[:6]])
    stamp = ifc.time_ns(last.markers[3].header.stamp)
    pose = rec.pose_series(ifc.POSE)[1][np.searchsorted(t_true, stamp)]
    from stewart_lm.geometry import rotation

    np.testing.assert_allclose(ring, pose[:3] + PLAT.geometry.P1 @ rotation(*pose[3:]).T, atol=1e-9)


def test_a_manoeuvre_beyond_the_motor_limits_is_refused(tmp_path):
    path = manoeuvre_file(tmp_path, [0, 0, 0.03, 0, 0, 0], 8.0, 2.0, 0.5)
    env = graph.ros_environment()
    out = subprocess.run([sys.executable, "-m", "stewart_lm.ros.manoeuvre", "--ros-args", "-p",
                          f"manoeuvre:={path}"], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stderr
    assert "refused" in out.stderr and "force limit" in out.stderr and "actuator" in out.stderr
    assert "t = " in out.stderr


@pytest.mark.slow
def test_recorded_setpoints_are_played_back_onto_the_graph(tmp_path):
    from rclpy.parameter import Parameter
    from rclpy.serialization import serialize_message

    from stewart_lm.bag import BagWriter
    from stewart_lm.ros.player import Player, recorded_setpoints

    targets = [(0.0, PLAT.home), (0.05, PLAT.home + [0, 0, 0.003, 0, 0, 0]),
               (0.15, PLAT.home + [0, 0, 0.003, 0, 0.01, 0])]
    bag = BagWriter(tmp_path / "rec", 10.0)
    topic = ifc.join("/rig_a", ifc.POSE_SETPOINT)  # another platform's recording: any namespace plays
    bag.add_topic(topic, "geometry_msgs/msg/PoseStamped")
    for t, pose in targets:
        ns = int(5e9 + t * 1e9)  # recorded at some other time: only the offsets matter
        bag.write(topic, ns, serialize_message(ifc.pose_msg(np.asarray(pose, float), ns)))
    bag.close()
    times, poses = recorded_setpoints(tmp_path / "rec")
    np.testing.assert_allclose(times, [0.0, 0.05, 0.15], atol=1e-9)
    from geometry_msgs.msg import PoseStamped

    rec, platform = run_composed(0.3, listen=[(PoseStamped, ifc.POSE_SETPOINT)],
                              extra_nodes=lambda: [Player(parameter_overrides=[
                                  Parameter("bag", value=str(tmp_path / "rec")), Parameter("start_delay", value=0.0)])])
    player, heard = platform.others[-1], rec.heard[ifc.POSE_SETPOINT]
    assert player.finished
    stamps = np.array([ifc.time_ns(m.header.stamp) for m in heard])
    sent = np.array([ifc.pose_from_msg(m) for m in heard])
    np.testing.assert_allclose(sent, poses, atol=1e-12)  # the recorded setpoints, in order
    np.testing.assert_allclose((stamps - stamps[0]) * 1e-9, times, atol=0.002)  # at their recorded offsets
    _, true = rec.pose_series(ifc.POSE)
    np.testing.assert_allclose(true[-1], targets[-1][1], atol=2e-6)  # the platform got there


def test_the_manoeuvre_node_plays_on_the_wall_clock_too(tmp_path):
    """mode wall_clock (use_sim_time false, as on the rig): the setpoints go out on the system clock, stamped
    with wall time, one per 1/rate s, each up to ``preview`` early (never earlier): no /clock needed. When the
    process falls behind (a core busy: ticks late), it sends what is due at once; the listener in the same
    process then hears them late too, so the send times are taken where they are sent."""
    import time

    from geometry_msgs.msg import PoseStamped
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    path = manoeuvre_file(tmp_path, [0, 0, 0.002, 0, 0.0, 0], 2.0, 2.0, 0.1)
    rclpy.init(args=["test", *graph.ros_args(graph.param_files(), {})])
    try:
        player = ManoeuvrePlayer(parameter_overrides=[
            Parameter("manoeuvre", value=str(path)), Parameter("mode", value="wall_clock"),
            Parameter("use_sim_time", value=False), Parameter("start_delay", value=0.0)])
        listener = rclpy.create_node("test_listener")
        got, sent = [], []
        publish = player.pub.publish

        def publish_timed(msg):  # the real publish, with the wall time it was made at
            sent.append(time.time_ns())
            publish(msg)

        player.pub.publish = publish_timed
        listener.create_subscription(PoseStamped, ifc.POSE_SETPOINT,
                                     lambda m: got.append((ifc.time_ns(m.header.stamp), time.time_ns())),
                                     QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))  # keeps all
        executor = SingleThreadedExecutor()
        for node in (player, listener):
            executor.add_node(node)
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)
        executor.shutdown()
        player.destroy_node()
        listener.destroy_node()
    finally:
        rclpy.try_shutdown()
    stamps, received = np.array(got).T
    early = stamps - np.array(sent[:len(stamps)])  # [ns] how long before it was due each was sent
    print(f"{len(got)} setpoints in 1 s; sent {early.max() * 1e-6:.1f} ms before due at most, "
          f"{np.median(early) * 1e-6:.1f} ms (median); stamp - receipt {np.median(stamps - received) * 1e-6:.1f} ms")
    steps = np.diff(stamps)
    assert len(got) >= 50 and np.all(steps == int(1e9 / 250.0)), steps[steps != int(1e9 / 250.0)]  # 250 Hz, one grid
    assert np.all(np.abs(stamps - received) < 0.5e9)  # wall time (not simulated time, which starts at 0)
    assert 0.0 < early.max() <= 0.02e9  # sent ahead, by up to ``preview`` (20 ms), never more
