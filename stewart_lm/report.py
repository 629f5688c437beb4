"""Offline analysis of a recording (no ROS needed): metrics.json, report.md and the plots (``stewart-lm analyze``).

Per DOF: the true pose against the setpoint and the smoothed reference, and the estimate against the true
pose: RMS and max error, and at the manoeuvre frequency the amplitude ratio and phase lag (sine fit). Per
actuator: position, velocity, force, i_q, i_d, u_q, u_d against their limits, peak and RMS force and current,
continuous-current (thermal) use, electrical power and energy (eq. 25), stroke used. For a sweep: gain and
phase per DOF against frequency. Completeness: the lockstep cycles present and missing, from the
/sim/carriages stamps (one per cycle), or from /clock where a recording has no /sim/carriages (the recorder's
``analysis`` profile: one per ``clock_decimation`` cycles). Actuator states from the per-drive topics, or from
/actuators/state (all six together) where those are not recorded.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from . import plots
from .bag import BagError
from .flight_reduction import display_unit, reduce_free_flight
from .metrics import actuator_metrics, completeness, excitation, motion_quality, sweep_metrics, tracking_metrics
from .recording import Recording, read_recording

# (the pose wanted, the pose compared with it, the metrics' key)
COMPARISONS = (("setpoint", "true", "true_vs_setpoint"), ("reference", "true", "true_vs_reference"),
               ("true", "estimate", "estimate_vs_true"))


def analyse(folder: str | Path, frequency: float | None = None) -> tuple[dict, Recording]:
    """(metrics, the recording with its times from its first sample). Raises BagError when nothing in it can be
    analysed."""
    rec = read_recording(folder)
    notes = [f"{f.path.name}: {f.cut}; analysed up to there ({f.messages} messages read)" for f in rec.files if f.cut]
    series = [s for s in (*rec.poses.values(), *rec.states.values(), *rec.motor.values()) if len(s) >= 2]
    if not series:
        found = ", ".join(rec.topics) or "none"
        raise BagError(f"{folder}: nothing to analyse: no platform pose or actuator topic with two messages "
                       f"(topics found: {found})" + (f"; {'; '.join(notes)}" if notes else ""))
    rec = rec.shifted(min(s.t[0] for s in series))  # times from the first sample analysed
    man = rec.manoeuvre
    exc = excitation(rec, frequency)
    freq = exc["frequency_Hz"] if exc else None
    true = rec.true
    metrics: dict = {"recording": str(folder), "start_stamp_s": rec.start_ns * 1e-9, "samples": len(true),
                     "duration_s": float(np.ptp(true.t)) if len(true) else 0.0,
                     "manoeuvre": None if man is None else man.name, "excitation": exc,
                     "completeness": completeness(rec.cycle_stamps_ns), "notes": notes}
    if exc is not None:
        exc["whole_periods"] = int(math.floor(metrics["duration_s"] * freq + 1e-9))
    for wanted_role, actual_role, key in COMPARISONS:
        wanted, actual = rec.poses[wanted_role], rec.poses[actual_role]
        if len(wanted) < 2 or len(actual) < 2:
            continue
        inside = (actual.t >= wanted.t[0]) & (actual.t <= wanted.t[-1])
        if inside.sum() >= 2:
            ta = actual.t[inside]
            metrics[key] = tracking_metrics(ta, actual.values[inside], wanted.at(ta),
                                            freq if key != "estimate_vs_true" else None)
    if len(true) < 2:
        notes.append("no /platform/pose: the tracking of the true pose is not computed")
    elif len(rec.setpoint) < 2:
        notes.append("no /platform/pose_setpoint: tracking against the setpoint is not computed")
    if freq is None and "true_vs_setpoint" in metrics:
        notes.append("no oscillation found (and no --frequency): amplitude ratio and phase lag not computed")
    if freq is not None and len(true) >= 16:
        metrics["motion_quality"] = motion_quality(true.t, true.values, freq, rec.setpoint,
                                                   None if man is None else man.centre)
    metrics["actuators"] = actuator_metrics(rec)
    if not metrics["actuators"]:
        notes.append("no actuator states or motor values: the actuator table is not computed")
    if man is not None and man.kind == "chirp" and len(rec.setpoint) >= 2 and len(true) >= 2:
        metrics["sweep"] = sweep_metrics(true.t, true.values, rec.setpoint.at(true.t), man)
    free = reduce_free_flight(rec)
    if free is not None:
        metrics["free_flight"] = free
    return metrics, rec


def write_report(folder: str | Path, out: str | Path, frequency: float | None = None
                 ) -> tuple[Path, Path, list[Path]]:
    """metrics.json, report.md and PNG plots (of what the recording has) in ``out``."""
    metrics, rec = analyse(folder, frequency)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2))
    figures = []
    if any(len(s) for s in rec.poses.values()):
        figures.append(plots.recorded_poses(rec, out / "tracking.png"))
    if metrics["actuators"]:
        figures.append(plots.recorded_actuators(rec, out / "actuators.png"))
    if "free_flight" in metrics:
        figures.append(plots.free_response(rec, metrics["free_flight"], out / "free_response.png"))
    (out / "report.md").write_text("\n".join(report_lines(folder, metrics, figures)))
    return out / "report.md", out / "metrics.json", figures


def _cell(entry: dict, key: str, spec: str) -> str:
    """A table cell: the value at its format, or a dash where the recording does not give it."""
    return f"{entry[key]:{spec}}" if key in entry else "—"


def report_lines(folder, metrics: dict, figures: list[Path]) -> list[str]:
    """report.md: only the sections the recording has data for, and one line for each that it has not; a dash
    where a figure does not apply (the gain and lag of a DOF the manoeuvre does not move)."""
    lines = [f"# Recording {folder}", "", f"Manoeuvre: {metrics['manoeuvre'] or 'not in the metadata'}, "
             f"{metrics['duration_s']:.2f} s, {metrics['samples']} pose samples.", ""]
    exc = metrics["excitation"]
    if exc is not None:
        lines += [f"Excitation: {exc['frequency_Hz']:.6g} Hz ({exc['source']}); gains and lags from "
                  f"{exc['whole_periods']} whole periods.", ""]
    c = metrics["completeness"]
    if c is not None:
        lines += [f"Lockstep cycles ({c['cycle_s'] * 1e6:g} us): {c['cycles_recorded']} recorded from "
                  f"{c['first_s']:.4f} s to {c['last_s']:.4f} s, "
                  + ("none missing." if c["cycles_missing"] == 0 else f"**{c['cycles_missing']} missing**."), ""]
    lines += [f"Note: {n}." for n in metrics["notes"]] + ([""] if metrics["notes"] else [])
    for _, _, key in COMPARISONS:
        if key in metrics:
            gains = any("amplitude_ratio" in e for e in metrics[key].values())
            header = "| DOF | RMS error | max error |" + (" amplitude ratio | lag [deg] |" if gains else "")
            lines += [f"## {key.replace('_', ' ')}", "", header, "| --- " * (5 if gains else 3) + "|"]
            for name, e in metrics[key].items():
                row = f"| {name} | {e['rms_error']:.3e} | {e['max_error']:.3e} |"
                if gains:
                    row += f" {_cell(e, 'amplitude_ratio', '.5f')} | {_cell(e, 'phase_lag_deg', '.3f')} |"
                lines.append(row)
            lines.append("")
    if metrics.get("motion_quality"):
        lines += ["## Motion quality (true pose, whole periods)", "",
                  "| DOF | amplitude | phase [deg] | vs setpoint: ratio, lag [deg] | THD | largest cross-axis | "
                  "repeatability: amplitude, phase [deg] |", "| --- | --- | --- | --- | --- | --- | --- |"]
        for name, e in metrics["motion_quality"].items():
            vs = e.get("vs_setpoint")
            rep = e.get("repeatability")
            other, frac = max(e["cross_axis"].items(), key=lambda kv: kv[1])
            lines.append(f"| {name} | {e['amplitude']:.5g} | {e['phase_deg']:.3f} | "
                         + (f"{vs['amplitude_ratio']:.5f}, {vs['phase_lag_deg']:.3f}" if vs else "—")
                         + f" | {e['thd']:.2e} | {other} {frac:.2e} | "
                         + (f"{rep['amplitude']:.1e}, {rep['phase_deg']:.3f}" if rep else "—") + " |")
        lines.append("")
    if metrics["actuators"]:
        lines += ["## Actuators", "", "| actuator | stroke used [m] | peak F [N] | peak i_q [A] | thermal use | "
                  "peak u_dq [V] | energy [J] | winding rise, end (peak) [K] |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- |"]
        for name, e in metrics["actuators"].items():
            cells = [_cell(e, k, f) for k, f in (("stroke_used_m", ".4f"), ("peak_force_N", ".1f"),
                                                  ("peak_i_q_A", ".2f"), ("thermal_use", ".2f"),
                                                  ("peak_u_dq_V", ".1f"), ("energy_J", ".1f"))]
            w = e.get("winding_rise_K")
            cells.append(f"{w['end']:.3f} ({w['peak']:.3f})" if w else "—")
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        lines.append("")
    if "free_flight" in metrics:
        lines += free_flight_lines(metrics["free_flight"])
    lines += [f"![{p.stem}]({p.name})" for p in figures] + [""]
    return lines


FIGURES = {"frequency_hz": ("natural frequency [Hz]", ".4f"), "damping_ratio": ("damping ratio", ".4f"),
           "time_constant_s": ("time constant [s]", ".4f")}


def free_flight_lines(f: dict) -> list[str]:
    """The free flight's section: identified against the linear model of the aero file."""
    scale, unit = display_unit(f["freed"])
    lines = [f"## Free flight: {f['freed']} freed, released at {scale * f['release'][0]:.2f} {unit}, "
             f"{scale * f['release'][1]:.2f} {unit}/s; latency compensation {'on' if f['compensation'] else 'off'}",
             "", f"The {f['kind']} identified over {f['free_s']:.2f} s of free flight; the measured motion lags the "
             f"emulated one by {f['measured_lag_ms']:.2f} ms.", "",
             "| figure | linear model | emulated | error | measured | error |", "| --- | --- | --- | --- | --- | --- |"]
    for key, want in f["predicted"].items():
        name, spec = FIGURES[key]
        lines.append(f"| {name} | {want:{spec}} | {f['emulated'][key]:{spec}} | {f['emulated_error_pct'][key]:+.2f} % "
                     f"| {f['measured'][key]:{spec}} | {f['measured_error_pct'][key]:+.2f} % |")
    return [*lines, ""]
