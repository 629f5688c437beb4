"""ROS graph benchmark: the lockstep graph's real-time factor (composed and as ten processes) beside its floor
(benchmarks/graph_floor.py: the same deliveries with no computation) and a bare rclpy round trip measured in
the same run; the same with the drives closing their loops (csp at a 1 kHz bus: 15.25 deliveries a servo cycle
instead of 25); the rate and period deviation the wall-clock mode holds.

    python benchmarks/bench_graph.py [--seconds S] [--wall-seconds S] [--results]

Prints the README's table (``--results``: also to benchmarks/results/bench_graph.md) and a final JSON line
with every number. Each measurement runs in its own processes on a private ROS_DOMAIN_ID.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

import numpy as np
import results  # benchmarks/results.py

from stewart_lm.ros import graph

HEADER = "| graph benchmark | figure |"

PING = textwrap.dedent("""
    import sys, time, rclpy
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState
    from stewart_lm.ros import interface as ifc
    role, n, raw = sys.argv[1], int(sys.argv[2]), sys.argv[3] == "raw"
    rclpy.init()
    node = rclpy.create_node("ping_" + role)
    ex = EventsExecutor(); ex.add_node(node)
    msg = ifc.joint_state(0, ifc.RAILS, [0.0] * 6, [0.0] * 6)
    if raw:
        msg = ifc.CARRIAGES_CDR.encode(0, [0.0] * 12)
    if role == "pong":
        pub = node.create_publisher(JointState, "/bench/pong", ifc.LOCKSTEP_QOS)
        node.create_subscription(JointState, "/bench/ping", pub.publish, ifc.LOCKSTEP_QOS, raw=raw)
        t0 = time.monotonic()
        while time.monotonic() - t0 < 120: ex.spin_once(timeout_sec=0.05)
    else:
        pub = node.create_publisher(JointState, "/bench/ping", ifc.LOCKSTEP_QOS)
        count = [0]
        node.create_subscription(JointState, "/bench/pong", lambda m: (count.__setitem__(0, count[0] + 1),
                                 pub.publish(msg)), ifc.LOCKSTEP_QOS, raw=raw)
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
    from sensor_msgs.msg import JointState
    from geometry_msgs.msg import PoseStamped
    from stewart_lm.ros import cdr, interface as ifc
    mode, seconds = sys.argv[1], float(sys.argv[2])
    rclpy.init()
    node = rclpy.create_node("bench_probe")
    stamps = []
    take = lambda raw: stamps.append((time.perf_counter(), cdr.header_stamp(raw)))
    if mode == "lockstep":  # the true pose, every observation_decimation cycles, stamped with simulated time
        node.create_subscription(PoseStamped, ifc.POSE, take, ifc.LOCKSTEP_QOS, raw=True)
    else:  # every cycle, stamped with the wall clock when platform_sim published it
        node.create_subscription(JointState, ifc.CARRIAGES, take, ifc.cycle_qos("wall_clock"), raw=True)
    ex = EventsExecutor(); ex.add_node(node)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 300 and (len(stamps) < 2 or time.perf_counter() - stamps[0][0] < seconds):
        ex.spin_once(timeout_sec=0.05)
    print(json.dumps(stamps))
""")


def ping_pong(env, n: int, raw: bool) -> float:
    kind = "raw" if raw else "typed"
    pong = subprocess.Popen([sys.executable, "-c", PING, "pong", "0", kind], env=env)
    try:
        out = subprocess.run([sys.executable, "-c", PING, "ping", str(n), kind], env=env, capture_output=True,
                             text=True, timeout=180, check=True)
    finally:
        pong.kill()
        pong.wait()
    return float(out.stdout.strip().splitlines()[-1])


def floor(env, how: str, seconds: float) -> float:
    """Wall time per cycle of benchmarks/graph_floor.py: the cycle's deliveries with no computation."""
    script = str(Path(__file__).with_name("graph_floor.py"))
    out = subprocess.run([sys.executable, script, how, str(seconds)], env=env, capture_output=True, text=True,
                         timeout=300, check=True)
    line = [x for x in out.stdout.splitlines() if x.startswith("floor:")][-1]
    return float(line.split()[1]) * 1e-6


def probe(env, mode: str, seconds: float) -> list:
    out = subprocess.run([sys.executable, "-c", CYCLES, mode, str(seconds)], env=env, capture_output=True, text=True,
                         timeout=400, check=True)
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


CSP_1KHZ = "/**:\n  ros__parameters:\n    control:\n      drive_mode: csp\n      exchange_rate: 1000.0\n"


def lockstep(env, composed: bool, seconds: float, params: str = "") -> float:
    """Real-time factor: simulated time over wall time of the /platform/pose stamps an outside probe takes,
    after the first fifth (start-up); ``params``: a parameter file's text (e.g. another drive mode)."""
    args = ["--real-time-factor", "0", "--duration", "0"] + (["--composed"] if composed else [])
    with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as f:
        f.write(params or "/**:\n  ros__parameters: {}\n")
    try:
        stamps = np.array(probe_sim(env, args + ["--params-file", f.name], "lockstep", seconds))
    finally:
        os.unlink(f.name)
    steady = stamps[len(stamps) // 5:]
    return float((steady[-1, 1] - steady[0, 1]) * 1e-9 / (steady[-1, 0] - steady[0, 0]))


def wall_clock(env, seconds: float, rate: float, composed: bool):
    """Mean cycle rate of platform_sim in wall-clock mode, and the 99th percentile of |period - 1/rate|, from
    the wall-clock stamps of /sim/carriages (taken when platform_sim publishes)."""
    with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as f:
        f.write("/**:\n  ros__parameters:\n    use_sim_time: false\n    mode: wall_clock\n"
                f"    control:\n      servo_rate: {rate}\n      exchange_rate: {rate}\n")
    try:
        args = (["--composed"] if composed else []) + ["--params-file", f.name]
        stamps = np.array([s[1] for s in probe_sim(env, args, "wall", seconds)], float) * 1e-9
    finally:
        os.unlink(f.name)
    dt = np.diff(stamps[len(stamps) // 5:])
    return 1.0 / float(np.mean(dt)), float(np.percentile(np.abs(dt - 1.0 / rate), 99))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--pings", type=int, default=2000)
    parser.add_argument("--seconds", type=float, default=10.0, help="wall seconds per lockstep measurement")
    parser.add_argument("--wall-seconds", type=float, default=30.0, help="wall seconds of the 1 kHz measurement")
    parser.add_argument("--results", action="store_true", help="write the table to benchmarks/results/")
    args = parser.parse_args()
    env = graph.ros_environment(int(os.environ.get("ROS_DOMAIN_ID", 0)) or 150 + os.getpid() % 50)
    servo = 4000.0
    f = {"nproc": os.cpu_count()}
    f["round_trip_typed_us"] = ping_pong(env, args.pings, False) * 1e6
    f["round_trip_raw_us"] = ping_pong(env, args.pings, True) * 1e6
    f["floor_composed_cycle_us"] = floor(env, "composed", args.seconds) * 1e6
    f["floor_processes_cycle_us"] = floor(env, "processes", args.seconds) * 1e6
    f["composed_real_time_factor"] = lockstep(env, True, args.seconds)
    f["processes_real_time_factor"] = lockstep(env, False, args.seconds)
    f["csp_1kHz_composed_real_time_factor"] = lockstep(env, True, args.seconds, CSP_1KHZ)
    f["csp_1kHz_processes_real_time_factor"] = lockstep(env, False, args.seconds, CSP_1KHZ)
    for how in ("composed", "processes"):
        f[f"csp_1kHz_{how}_over_cst"] = f[f"csp_1kHz_{how}_real_time_factor"] / f[f"{how}_real_time_factor"]
    for rate, seconds, composed in ((1000.0, args.wall_seconds, True), (2000.0, args.seconds, True),
                                    (4000.0, args.seconds, True), (500.0, args.seconds, False),
                                    (1000.0, args.seconds, False)):
        key = f"wall_clock_{'composed' if composed else 'processes'}_{rate:.0f}Hz"
        f[key + "_rate_hz"], f[key + "_p99_deviation_us"] = wall_clock(env, seconds, rate, composed)
        f[key + "_p99_deviation_us"] *= 1e6
    for how in ("composed", "processes"):
        rtf = f[f"{how}_real_time_factor"]
        f[f"{how}_cycle_us"] = 1e6 / (rtf * servo)
        f[f"{how}_floor_real_time_factor"] = 1e6 / (f[f"floor_{how}_cycle_us"] * servo)
    lines = markdown(f)
    print("\n".join(lines))
    if args.results:
        print(f"written to {results.write('bench_graph', lines)}")
    print(json.dumps(f))
    return 0


def markdown(f: dict) -> list[str]:
    """The README's table of these figures."""
    def lockstep_row(how: str, label: str) -> str:
        return (f"| lockstep, {label} | **RTF {f[f'{how}_real_time_factor']:.2g}** ({f[f'{how}_cycle_us']:.0f} µs per "
                f"cycle); floor {f[f'floor_{how}_cycle_us']:.0f} µs = RTF {f[f'{how}_floor_real_time_factor']:.2g} |")

    def wall_row(label: str, how: str, rates: tuple[int, ...], asked: str) -> str:
        keys = [f"wall_clock_{how}_{rate}Hz" for rate in rates]
        held = " / ".join(f"{f[k + '_rate_hz']:.0f}" for k in keys)
        p99 = " / ".join(f"{f[k + '_p99_deviation_us'] * 1e-3:.1f}" for k in keys)
        return f"| wall-clock mode, {label}, {asked} asked | {held} Hz held; p99 period deviation {p99} ms |"

    return [
        HEADER,
        "| --- | --- |",
        f"| bare rclpy round trip, two processes | {f['round_trip_typed_us']:.0f} µs typed JointState, "
        f"{f['round_trip_raw_us']:.0f} µs serialized |",
        lockstep_row("composed", "all nodes composed in one process (EventsExecutor)"),
        lockstep_row("processes", "ten processes on two cores"),
        f"| lockstep, csp at a 1 kHz bus (the drives close their loops), composed / ten processes | **RTF "
        f"{f['csp_1kHz_composed_real_time_factor']:.2g} / {f['csp_1kHz_processes_real_time_factor']:.2g}**: "
        f"{f['csp_1kHz_composed_over_cst']:.2f}× / {f['csp_1kHz_processes_over_cst']:.2f}× cst in this run |",
        wall_row("composed", "composed", (1000, 2000, 4000), "1 / 2 / 4 kHz"),
        wall_row("ten processes", "processes", (500, 1000), "500 Hz / 1 kHz"),
    ]


if __name__ == "__main__":
    sys.exit(main())
