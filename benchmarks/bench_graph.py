"""ROS graph benchmark: lockstep cycle rate (ten processes, and composed) against a bare rclpy ping-pong
between two processes measured in the same run, and the wall-clock mode's cycle jitter.

    python benchmarks/bench_graph.py [--cycles N]

Prints a table and a final JSON line. Each measurement runs in its own process on a private ROS_DOMAIN_ID.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap

import numpy as np

from stewart_lm.ros import graph

PING = textwrap.dedent("""
    import sys, time, rclpy
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState
    from stewart_lm.ros import interface as ifc
    role, n = sys.argv[1], int(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node("ping_" + role)
    ex = EventsExecutor(); ex.add_node(node)
    msg = ifc.joint_state(0, ifc.RAILS, [0.0] * 6, [0.0] * 6)
    if role == "pong":
        pub = node.create_publisher(JointState, "/bench/pong", ifc.LOCKSTEP_QOS)
        node.create_subscription(JointState, "/bench/ping", pub.publish, ifc.LOCKSTEP_QOS)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 120: ex.spin_once(timeout_sec=0.05)
    else:
        pub = node.create_publisher(JointState, "/bench/ping", ifc.LOCKSTEP_QOS)
        count = [0]
        node.create_subscription(JointState, "/bench/pong", lambda m: (count.__setitem__(0, count[0] + 1),
                                 pub.publish(msg)), ifc.LOCKSTEP_QOS)
        while pub.get_subscription_count() == 0 or node.count_publishers("/bench/pong") == 0:
            ex.spin_once(timeout_sec=0.05)
        time.sleep(1.0)
        pub.publish(msg)
        while count[0] < 200: ex.spin_once(timeout_sec=0.05)
        t0, c0 = time.perf_counter(), count[0]
        while count[0] < c0 + n: ex.spin_once(timeout_sec=0.05)
        print((time.perf_counter() - t0) / n)
""")

CYCLES = textwrap.dedent("""
    import sys, time, json, rclpy
    from rclpy.experimental import EventsExecutor
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from stewart_lm.ros import interface as ifc
    mode, seconds = sys.argv[1], float(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node("bench_probe")
    stamps = []
    if mode == "lockstep":
        node.create_subscription(Clock, ifc.CLOCK, lambda m: stamps.append((time.perf_counter(), 0)),
                                 ifc.LOCKSTEP_QOS)
    else:
        node.create_subscription(JointState, ifc.CARRIAGES,
                                 lambda m: stamps.append((time.perf_counter(), ifc.time_ns(m.header.stamp))),
                                 ifc.LOCKSTEP_QOS)
    ex = EventsExecutor(); ex.add_node(node)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 200 and (len(stamps) < 2 or time.perf_counter() - stamps[0][0] < seconds):
        ex.spin_once(timeout_sec=0.05)
    print(json.dumps(stamps))
""")


def ping_pong(env, n: int) -> float:
    pong = subprocess.Popen([sys.executable, "-c", PING, "pong", "0"], env=env)
    try:
        out = subprocess.run([sys.executable, "-c", PING, "ping", str(n)], env=env, capture_output=True, text=True,
                             timeout=180, check=True)
    finally:
        pong.kill()
        pong.wait()
    return float(out.stdout.strip().splitlines()[-1])


def probe(env, mode: str, seconds: float) -> list:
    out = subprocess.run([sys.executable, "-c", CYCLES, mode, str(seconds)], env=env, capture_output=True, text=True,
                         timeout=300, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def probe_sim(env, sim_args: list[str], mode: str, seconds: float) -> list:
    """Start `stewart-lm sim` with the arguments, record with a probe process, stop the sim (SIGINT)."""
    sim = subprocess.Popen([sys.executable, "-m", "stewart_lm.cli", "sim", *sim_args], env=env,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    try:
        return probe(env, mode, seconds)
    finally:
        sim.send_signal(2)
        try:
            sim.wait(20)
        except subprocess.TimeoutExpired:
            sim.kill()


def lockstep(env, composed: bool, seconds: float) -> float:
    """Median wall time per lockstep cycle seen by a probe process."""
    args = ["--real-time-factor", "0", "--duration", "0"] + (["--composed"] if composed else [])
    stamps = np.array([s[0] for s in probe_sim(env, args, "lockstep", seconds)])
    steady = np.diff(stamps[len(stamps) // 5:])  # skip the start
    return float(np.median(steady)), float(np.mean(steady))


def wall_clock(env, seconds: float, rate: float):
    """Achieved cycle rate and jitter of platform_sim in wall-clock mode (composed graph)."""
    with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as f:
        f.write("/**:\n  ros__parameters:\n    use_sim_time: false\n    mode: wall_clock\n"
                f"    control:\n      servo_rate: {rate}\n")
    try:
        stamps = np.array([s[1] for s in probe_sim(env, ["--composed", "--params-file", f.name], "wall", seconds)],
                          float) * 1e-9
    finally:
        os.unlink(f.name)
    dt = np.diff(stamps[len(stamps) // 5:])
    return 1.0 / float(np.mean(dt)), float(np.std(dt)), float(np.percentile(np.abs(dt - 1.0 / rate), 99))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--pings", type=int, default=2000)
    parser.add_argument("--seconds", type=float, default=8.0, help="wall seconds per lockstep measurement")
    args = parser.parse_args()
    env = graph.ros_environment(int(os.environ.get("ROS_DOMAIN_ID", 0)) or 150 + os.getpid() % 50)
    rtt = ping_pong(env, args.pings)
    multi_med, multi_mean = lockstep(env, False, args.seconds)
    comp_med, comp_mean = lockstep(env, True, args.seconds)
    rate_1k, jitter_1k, p99_1k = wall_clock(env, args.seconds / 2, 1000.0)
    servo = 4000.0
    figures = {
        "nproc": os.cpu_count(), "bare_round_trip_us": rtt * 1e6,
        "multiprocess_cycle_us": multi_med * 1e6, "multiprocess_cycles_per_s": 1.0 / multi_mean,
        "multiprocess_ratio_to_round_trip": multi_med / rtt,
        "multiprocess_real_time_factor": 1.0 / (multi_mean * servo),
        "composed_cycle_us": comp_med * 1e6, "composed_cycles_per_s": 1.0 / comp_mean,
        "composed_ratio_to_round_trip": comp_med / rtt, "composed_real_time_factor": 1.0 / (comp_mean * servo),
        "wall_clock_1kHz_rate_hz": rate_1k, "wall_clock_1kHz_jitter_std_us": jitter_1k * 1e6,
        "wall_clock_1kHz_p99_deviation_us": p99_1k * 1e6,
    }
    print("stewart_lm graph benchmark (lockstep at the 4 kHz servo cycle, RTF 0 = as fast as possible)")
    print(f"  machine                       nproc {figures['nproc']}")
    print(f"  bare rclpy ping-pong          {rtt * 1e6:8.0f} us round trip (2 processes, JointState)")
    print(f"  ten processes, lockstep       {multi_med * 1e6:8.0f} us per cycle = {multi_med / rtt:.1f}x the round "
          f"trip, {1 / multi_mean:.0f} cycles/s, RTF {figures['multiprocess_real_time_factor']:.3f}")
    print(f"  composed (EventsExecutor)     {comp_med * 1e6:8.0f} us per cycle = {comp_med / rtt:.1f}x the round "
          f"trip, {1 / comp_mean:.0f} cycles/s, RTF {figures['composed_real_time_factor']:.3f}")
    print(f"  wall-clock mode, 1 kHz asked  {rate_1k:8.0f} Hz held, jitter std {jitter_1k * 1e6:.0f} us, "
          f"99th percentile deviation {p99_1k * 1e6:.0f} us")
    print(json.dumps(figures))
    return 0


if __name__ == "__main__":
    sys.exit(main())
