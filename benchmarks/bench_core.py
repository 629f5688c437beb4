"""Core benchmarks: kinematics, statics and the closed-loop simulation's real-time factor.

    python benchmarks/bench_core.py [--quick] [--results]

Prints the README's table (``--results``: also to benchmarks/results/bench_core.md) and, last, one JSON line
with every number (the machine, the FK pose errors, the import time and pure Python's IK call among them).
Timings are medians over repeats (time.perf_counter); the simulation is timed after a warm-up call, so JIT
compilation is excluded there and reported separately (a fresh process with an empty numba cache = compile,
and one with the on-disk cache = load). The pure-Python path (STEWART_LM_NO_JIT=1) runs in a subprocess on a
short simulation. Target: simulate >= 20x faster than real time.
"""

from __future__ import annotations

import argparse
import json
import os
import platform as host
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np
import results  # benchmarks/results.py

HEADER = "| benchmark | figure |"
RTF_TARGET = 20.0
SIM_SECONDS = 5.0  # the Fig. 6 run timed in-process
NO_JIT_SECONDS = 0.05  # pure Python is ~100x slower


def timed(fn, number: int, repeat: int) -> float:
    """Median over ``repeat`` runs of the mean time of one call of ``fn`` [s] (``number`` calls per run)."""
    runs = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        runs.append((time.perf_counter() - t0) / number)
    return statistics.median(runs)


def _wall(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def fig6_reference(plat, frequency: float = 1.0):
    from stewart_lm.reference import FIG6_AMPLITUDES, sine_reference

    return sine_reference(plat.home, FIG6_AMPLITUDES, frequency)


def child(mode: str, seconds: float) -> None:
    """Run in a fresh process: import, build, first simulate call, then (no-jit) one timed run. Prints JSON."""
    t0 = time.perf_counter()
    from stewart_lm import jit
    from stewart_lm.platform import Platform

    t_import = time.perf_counter() - t0
    t0 = time.perf_counter()
    plat = Platform.default()
    _ = plat.servo, plat.current_loop
    t_build = time.perf_counter() - t0
    ref = fig6_reference(plat)
    out = {"mode": mode, "numba": jit.HAVE_NUMBA, "import_s": t_import, "build_s": t_build}
    t0 = time.perf_counter()
    plat.simulate(ref, seconds)
    out["first_call_s"] = time.perf_counter() - t0
    out["sim_seconds"] = seconds
    if mode == "nojit":
        times = []
        for _ in range(2):
            t0 = time.perf_counter()
            plat.simulate(ref, seconds)
            times.append(time.perf_counter() - t0)
        out["wall_s"] = min(times)
        out["rtf"] = seconds / out["wall_s"]
        pose = plat.home + np.array([0.01, -0.01, 0.02, 0.01, -0.01, 0.02])
        out["ik_one_us"] = timed(lambda: plat.inverse_kinematics(pose), 200, 5) * 1e6
    print(json.dumps(out))


def run_child(mode: str, seconds: float, extra_env: dict[str, str]) -> dict:
    env = dict(os.environ, **extra_env)
    proc = subprocess.run([sys.executable, os.path.abspath(__file__), "--child", mode, "--seconds", str(seconds)],
                          env=env, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise RuntimeError(f"child {mode} failed:\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats (a smoke run)")
    parser.add_argument("--results", action="store_true", help="write the table to benchmarks/results/")
    parser.add_argument("--child", choices=["nojit", "first-call"], help=argparse.SUPPRESS)
    parser.add_argument("--seconds", type=float, default=0.0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        child(args.child, args.seconds)
        return

    import numba

    from stewart_lm import jit
    from stewart_lm.platform import Platform
    from stewart_lm.reference import FIG6_AMPLITUDES

    rep = 3 if args.quick else 7
    nproc = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    res: dict = {
        "machine": {"nproc": nproc, "cpu_count": os.cpu_count(), "python": host.python_version(),
                    "numpy": np.__version__, "numba": numba.__version__, "jit": jit.HAVE_NUMBA,
                    "processor": host.processor() or host.machine()},
    }
    plat = Platform.default()
    pose = plat.home + np.array([0.01, -0.01, 0.02, 0.01, -0.01, 0.02])  # a generic pose off home
    plat.inverse_kinematics(pose)  # load/compile every kernel before timing
    plat.jacobian(pose)
    plat.static_forces(pose)
    plat.forward_kinematics_solve(plat.inverse_kinematics(pose))

    # kinematics and statics, one pose through the Platform API
    res["ik_one_us"] = timed(lambda: plat.inverse_kinematics(pose), 2000, rep) * 1e6
    rng = np.random.default_rng(1)
    poses = plat.home + rng.uniform(-1.0, 1.0, (100_000, 6)) * FIG6_AMPLITUDES
    plat.inverse_kinematics(poses[:10])
    t_batch = timed(lambda: plat.inverse_kinematics(poses), 1, rep)
    res["ik_batch_1e5_ms"] = t_batch * 1e3
    res["ik_batch_us_per_pose"] = t_batch / poses.shape[0] * 1e6
    dV = plat.inverse_kinematics(pose)
    # warm start: the pose one servo period (250 us) earlier on a 1 Hz Fig. 6 sine, what a 4 kHz loop would pass
    ref = fig6_reference(plat)
    t_k = 0.123
    pose_k, pose_prev = ref(np.array([t_k]))[0], ref(np.array([t_k - 2.5e-4]))[0]
    dV_k = plat.inverse_kinematics(pose_k)
    warm_fk = plat.forward_kinematics_solve(dV_k, guess=pose_prev)
    res["fk_warm_us"] = timed(lambda: plat.forward_kinematics_solve(dV_k, guess=pose_prev), 500, rep) * 1e6
    res["fk_warm_iterations"] = warm_fk.iterations
    res["fk_warm_residual_m"] = warm_fk.residual
    res["fk_warm_pose_error"] = float(np.max(np.abs(warm_fk.pose - pose_k)))
    cold_pose = plat.home + FIG6_AMPLITUDES  # all six Fig. 6 amplitudes at once, cold from home
    dV_cold = plat.inverse_kinematics(cold_pose)
    cold_fk = plat.forward_kinematics_solve(dV_cold)
    res["fk_cold_us"] = timed(lambda: plat.forward_kinematics_solve(dV_cold), 200, rep) * 1e6
    res["fk_cold_iterations"] = cold_fk.iterations
    res["fk_cold_residual_m"] = cold_fk.residual
    res["fk_cold_pose_error"] = float(np.max(np.abs(cold_fk.pose - cold_pose)))
    assert np.allclose(dV, plat.inverse_kinematics(plat.forward_kinematics(dV)), atol=1e-12)
    res["jacobian_one_us"] = timed(lambda: plat.jacobian(pose), 2000, rep) * 1e6
    res["static_forces_one_us"] = timed(lambda: plat.static_forces(pose), 2000, rep) * 1e6

    # closed loop: six drives at 16 kHz, servo at 4 kHz, mechanism RK4, Fig. 6 amplitudes at 1 Hz on all DOFs
    plat.simulate(ref, 0.01)  # warm-up (the JIT / cache load happens here)
    sim_runs = []
    for _ in range(max(3, rep // 2)):
        t0 = time.perf_counter()
        plat.simulate(ref, SIM_SECONDS)
        sim_runs.append(time.perf_counter() - t0)
    wall = statistics.median(sim_runs)
    res["sim_seconds"] = SIM_SECONDS
    res["sim_wall_s"] = wall
    res["sim_rtf"] = SIM_SECONDS / wall
    res["sim_us_per_servo_cycle"] = wall / (SIM_SECONDS * plat.params.control.servo_rate) * 1e6
    res["sim_rtf_target"] = RTF_TARGET
    res["sim_rtf_ok"] = res["sim_rtf"] >= RTF_TARGET
    res["sim_rtf_substeps4"] = SIM_SECONDS / statistics.median(
        [_wall(lambda: plat.simulate(ref, SIM_SECONDS, mechanism_substeps=4)) for _ in range(3)])

    # first call in a fresh process: empty numba cache (compile) and the on-disk cache (load)
    with tempfile.TemporaryDirectory() as cache:
        cold = run_child("first-call", 0.01, {"NUMBA_CACHE_DIR": cache})
    warm = run_child("first-call", 0.01, {})
    res["first_call_compile_s"] = cold["first_call_s"]
    res["first_call_cached_s"] = warm["first_call_s"]
    res["import_s"] = warm["import_s"]
    # pure Python (numba off)
    nojit = run_child("nojit", NO_JIT_SECONDS, {"STEWART_LM_NO_JIT": "1"})
    assert not nojit["numba"], "STEWART_LM_NO_JIT=1 did not switch numba off"
    res["nojit_sim_seconds"] = NO_JIT_SECONDS
    res["nojit_rtf"] = nojit["rtf"]
    res["nojit_wall_s"] = nojit["wall_s"]
    res["nojit_ik_one_us"] = nojit["ik_one_us"]
    short = statistics.median([_wall(lambda: plat.simulate(ref, NO_JIT_SECONDS)) for _ in range(rep)])
    res["sim_rtf_short"] = NO_JIT_SECONDS / short  # the JIT path on the same short run, for a like-for-like ratio
    res["jit_speedup_sim"] = res["sim_rtf_short"] / nojit["rtf"]

    lines = markdown(res)
    print("\n".join(lines))
    if args.results:
        print(f"written to {results.write('bench_core', lines)}")
    print(json.dumps(res, default=lambda o: o.item() if hasattr(o, "item") else str(o)))


def markdown(res: dict) -> list[str]:
    """The README's table of these figures."""
    residual = max(res["fk_warm_residual_m"], res["fk_cold_residual_m"])
    return [
        HEADER,
        "| --- | --- |",
        f"| IK, one pose (API call) | {res['ik_one_us']:.1f} µs |",
        f"| IK, 10^5 poses batched | {res['ik_batch_1e5_ms']:.1f} ms ({res['ik_batch_us_per_pose']:.2f} µs per pose) |",
        f"| FK, warm start / cold from home | {res['fk_warm_us']:.0f} µs, {res['fk_warm_iterations']} iterations / "
        f"{res['fk_cold_us']:.0f} µs, {res['fk_cold_iterations']} iterations; residual ≤ {residual:.1e} m |",
        f"| Jacobian / static forces, one pose | {res['jacobian_one_us']:.1f} / {res['static_forces_one_us']:.1f} µs |",
        f"| `simulate`, full closed loop (6 drives at 16 kHz + mechanism, 4 kHz servo), {SIM_SECONDS:g} s Fig. 6 run | "
        f"**{res['sim_rtf']:.1f}× faster than real time** ({res['sim_us_per_servo_cycle']:.1f} µs per servo cycle; "
        f"target ≥ {RTF_TARGET:g}×) |",
        f"| same, `mechanism_substeps=4` | {res['sim_rtf_substeps4']:.1f}× |",
        f"| first call: JIT compile / from the on-disk cache | {res['first_call_compile_s']:.1f} s / "
        f"{res['first_call_cached_s']:.2f} s |",
        f"| pure Python (`STEWART_LM_NO_JIT=1`) | {res['nojit_rtf']:.2f}× real time: numba earns "
        f"~{res['jit_speedup_sim']:.0f}× |",
    ]


if __name__ == "__main__":
    main()
