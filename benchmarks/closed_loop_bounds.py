"""The figures test/test_closed_loop.py's bounds were set from: its cases run and their figures printed (errors,
ratios, the limits around their thresholds, convergence, holds, the start from rest, the stability window of the
speed loop, robustness). A tool for who changes the loop and must set the bounds again; the README's closed-loop
table is benchmarks/closed_loop_table.py's.

    python benchmarks/closed_loop_bounds.py        # ~1 min
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))  # the test's cases and bounds

from closed_loop_table import (  # noqa: E402
    CASES,
    CONVERGENCE_CASES,
    HEAVE,
    default_platform,
    feedforward_mismatch_run,
    limit_peaks,
    sine_run,
    step_probe,
    substep_runs,
    tracking,
    tracking_summary,
    variant,
)
from test_closed_loop import (  # noqa: E402
    CURRENT_THRESHOLD,
    HOLD_POSES,
    MISMATCH_BOUNDS,
    constant_reference,
    drive_replay,
    robustness_run,
)

from stewart_lm.reference import DOF_NAMES, FIG6_AMPLITUDES, sine_reference  # noqa: E402


def main() -> None:
    plat = default_platform()
    m = plat.params.motor
    print(f"tuning mass {plat.gains.tuning_mass:.2f} kg, command_delay {plat.params.control.command_delay}, "
          f"kp_v {plat.gains.kp_v:.0f} N s/m")
    for case in ("heave 5 Hz", "heave 20 Hz", "pitch 5 Hz", "pitch 20 Hz"):
        amp = CASES[case][0]
        r = tracking(case, "full")[0]
        e = np.max(np.abs(r.pose_error), axis=1)
        first = e[r.t < 1.0 / CASES[case][1]].max()
        s0 = tracking(case, "full", 0.0)[1]
        print(f"{case}: first-period max {first:.3g}; ideal encoder: "
              + " ".join(f"{n} {s0[n]['max']:.2g}" for k, n in enumerate(DOF_NAMES) if amp[k] == 0.0))
    for case in CASES:
        amp, f, _ = CASES[case]
        full, vel = tracking(case, "full")[1], tracking(case, "velocity")[1]
        print(f"{case}: rms velocity / full " + " ".join(f"{vel[n]['rms'] / full[n]['rms']:.3g}"
                                                          for k, n in enumerate(DOF_NAMES) if amp[k] != 0.0))
    amp, f, t_end = CASES["heave 5 Hz"]
    s = tracking_summary(plat.simulate(sine_reference(plat.home, amp, f), t_end, feedforward="none"), f, amp)["z"]
    print(f"no FF heave 5 Hz: rms ratio {s['rms'] / tracking('heave 5 Hz', 'full')[1]['z']['rms']:.3g}, "
          f"lag {s['lag_deg']:.3f} deg, gain {s['gain']:.4f}")

    for (dof, f), guess in CURRENT_THRESHOLD.items():
        below = None
        for scale in (0.95, 1.01, 1.02, 1.1, 1.5):
            pk = limit_peaks(sine_run(dof, scale * guess, f))
            below = below or pk["err"]
            print(f"   {scale:4.2f}x: iq_ref {pk['iq_ref']:.4f} iq {pk['iq']:.5f} u {pk['u']:.2f} "
                  f"v_cmd {pk['v_cmd']:.4f} F/(K_F i_peak) {pk['F'] / (m.K_F * m.i_peak):.6f} err {pk['err']:.3e} "
                  f"err/amp {pk['err'] / (scale * guess):.2e} err/err(0.95x) {pk['err'] / below:.3g}")
        r = sine_run(dof, 1.1 * guess, f)
        iq, u, F = drive_replay(plat, r)
        print(f"   replay vs result at 1.1x: i_q_peak {np.max(np.abs(np.max(np.abs(iq), axis=1) - r.i_q_peak)):.2g}, "
              f"u_peak {np.max(np.abs(np.max(u, axis=1) - r.u_peak)):.2g}, F {np.max(np.abs(F - r.F)):.2g}")
    r = plat.simulate(sine_reference(plat.home, FIG6_AMPLITUDES, 5.0), 0.4)
    print(f"all six DOFs 5 Hz Fig. 6: max |i_q ref| {np.max(np.abs(r.i_q_ref)):.3f} A")

    for case in CONVERGENCE_CASES:
        amp, f, _ = CASES[case]
        for enc in (0.0, None):
            runs = substep_runs(case, enc)
            ref = tracking_summary(runs[8], f, amp)
            sums = {n: tracking_summary(runs[n], f, amp) for n in (1, 2, 4)}
            ex = [nm for k, nm in enumerate(DOF_NAMES) if amp[k] != 0.0]
            print(f"substeps {case}, encoder {enc}: pose "
                  f"{max(np.max(np.abs(runs[n].pose[:, :3] - runs[8].pose[:, :3])) for n in (1, 2, 4)):.2g} m "
                  f"{max(np.max(np.abs(runs[n].pose[:, 3:] - runs[8].pose[:, 3:])) for n in (1, 2, 4)):.2g} rad, "
                  f"F {max(np.max(np.abs(runs[n].F - runs[8].F)) for n in (1, 2, 4)):.2g} N, rms rel "
                  f"{max(abs(sums[n][nm]['rms'] / ref[nm]['rms'] - 1) for n in sums for nm in ex):.3g}, lag "
                  f"{max(abs(sums[n][nm]['lag_deg'] - ref[nm]['lag_deg']) for n in sums for nm in ex):.2g} deg")
    for name, off in HOLD_POSES.items():
        pose = plat.home + off
        r = plat.simulate(constant_reference(pose), 0.5, start_on_reference=False)
        e = np.abs(r.pose_error)
        print(f"hold {name}: {e[:, :3].max():.3g} m {e[:, 3:].max():.3g} rad, actuators "
              f"{np.abs(r.actuator_error).max():.3g} m, mean F - static "
              f"{np.max(np.abs(r.F.mean(axis=0) - plat.static_forces(pose))):.3g} N")
    amp, f, _ = CASES["heave 1 Hz"]
    rest = plat.simulate(sine_reference(plat.home, amp, f), 1.0, start_on_reference=False)
    err = np.abs(rest.pose_error[:, HEAVE])
    sat = np.any(np.abs(rest.i_q_ref) >= m.i_peak * (1 - 1e-12), axis=1)
    print(f"rest on 1 Hz heave: peak {err.max():.3g} at {rest.t[np.argmax(err)]:.4f} s, i_peak until "
          f"{rest.t[:-1][sat].max():.4f} s; from 0.1 / 0.25 / 0.5 s: {err[rest.t >= 0.1].max():.3g} "
          f"{err[rest.t >= 0.25].max():.3g} {err[rest.t >= 0.5].max():.3g}; other DOFs "
          f"{np.abs(np.delete(rest.pose_error, HEAVE, axis=1)).max():.2g}")

    m0 = plat.gains.tuning_mass
    for factor in (0.35, 0.4, 0.5, 0.6, 1.0, 1.5, 1.6, 1.7):
        w = step_probe(variant(plat, control={"tuning_mass": factor * m0}))
        print(f"step probe {factor:4.2f}x: " + " ".join(f"{x:.2g}" for x in w)
              + f"  (0.5-0.6 / 0.1-0.2: {w[5] / w[1]:.2g})")
    for lo, hi in ((0.40, 0.42), (1.60, 1.55)):  # (grows, decays)
        for _ in range(12):
            mid = 0.5 * (lo + hi)
            w = step_probe(variant(plat, control={"tuning_mass": mid * m0}))
            lo, hi = (mid, hi) if w[5] > w[3] else (lo, mid)
        print(f"stability boundary {hi:.4f}x = {hi * m0:.2f} kg")

    def rob(p, ff):
        r, first, second = robustness_run(p, ff)
        return (f"first {first[:, :3].max():.3g} m {first[:, 3:].max():.3g} rad, second {second[:, :3].max():.3g} m "
                f"{second[:, 3:].max():.3g} rad, max |i_q ref| {np.abs(r.i_q_ref).max():.2f} A")

    for factor in (0.5, 1.5):
        p = variant(plat, control={"tuning_mass": factor * m0})
        for ff in ("full", "velocity"):
            print(f"tuning {factor}x, {ff}: {rob(p, ff)}")
    for pm in (120.0, 180.0, 225.0):
        p = variant(plat, mass={"platform_mass": pm}, control={"tuning_mass": m0})
        print(f"plant {pm:.0f} kg, velocity: {rob(p, 'velocity')}")
        if pm < 200.0:
            for case in MISMATCH_BOUNDS:
                amp = CASES[case][0]
                s = feedforward_mismatch_run(p, plat, case)[1]
                print(f"   model FF {case}: " + " ".join(f"{n} {s[n]['max']:.3g}" for k, n in enumerate(DOF_NAMES)
                                                         if amp[k] != 0.0))
    print(f"no feed-forward: {rob(plat, 'none')}")
    prompt = variant(plat, control={"command_delay": 0})
    print(f"command_delay 0: kp_v {prompt.gains.kp_v:.0f}; {rob(prompt, 'full')}")
    for case in ("heave 5 Hz", "heave 20 Hz"):
        amp, f, t_end = CASES[case]
        s = tracking_summary(prompt.simulate(sine_reference(plat.home, amp, f), t_end), f, amp)["z"]
        print(f"   {case}: rms {s['rms']:.3g} max {s['max']:.3g} 1-gain {1 - s['gain']:.2e} lag {s['lag_deg']:.4f}")


if __name__ == "__main__":
    main()
