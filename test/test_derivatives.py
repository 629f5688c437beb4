"""The forced-oscillation reduction: exact on synthetic signals, and through the node graph a wind-on /
wind-off pair of the simulated model gives back the derivatives of its aero file; without the tare it does not."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stewart_lm.derivatives import Run, reduce
from stewart_lm.params import AeroParams, config_dir, load_params

AERO = AeroParams(airspeed=40.0, reference_area=0.2, reference_chord=0.2, reference_span=1.0)
F, A = 1.7, math.radians(3.0)


def synthetic_run(axis_index: int, sign: float, m_index: int, delay: float, loads_of) -> Run:
    """A motion faded in and out (the rig's start and stop) and balance loads from ``loads_of(t, angle)``."""
    t = np.arange(0.0, 6.0, 1e-3)
    env = np.clip(np.minimum(t - delay, 5.0 - (t - delay)) / 0.5, 0.0, 1.0)
    w = 2 * math.pi * F
    angle = A * env * np.sin(w * (t - delay))
    rate = A * (np.gradient(env, t) * np.sin(w * (t - delay)) + env * w * np.cos(w * (t - delay)))  # exact
    angles = np.zeros((t.size, 3))  # where env is 1 (env is piecewise linear)
    angles[:, axis_index] = angle
    loads = np.zeros((t.size, 6))
    loads[:, m_index] = loads_of(angle, rate)
    return Run("synthetic", t, angles, t, loads)


@pytest.mark.parametrize("axis, index, length", [("roll", 0, 1.0), ("pitch", 1, 0.2), ("yaw", 2, 1.0)])
def test_the_reduction_returns_known_in_and_out_of_phase_parts(axis, index, length):
    """Air moment C_s a + C_c k a' / w plus an inertial load -I a'' in both runs; the tare run starts 0.375 s
    later (another time on the rig's clock): the reduction returns C_s and C_c to 1e-6."""
    C_s, C_c, inertia = -0.43, -10.74, 0.3
    w = 2 * math.pi * F
    k = w * length / (2 * AERO.airspeed)
    qSl = AERO.dynamic_pressure * AERO.reference_area * length

    def inertial(angle, rate):
        return inertia * w ** 2 * angle  # -I a'' of a sine, the tare

    def wind_on(angle, rate):
        return inertial(angle, rate) + qSl * (C_s * angle + C_c * k * rate / w)

    on = synthetic_run(index, 1.0, 3 + index, 0.0, wind_on)
    off = synthetic_run(index, 1.0, 3 + index, 0.375, inertial)
    (name, r), = reduce(on, off, AERO).items()
    assert name == axis and r["cycles"] == 6  # 4 s at full amplitude: 6.8 periods; the whole ones on the grid
    assert r["tare_shift_s"] == pytest.approx(0.375, abs=1e-9)
    assert r["frequency_Hz"] == pytest.approx(F, abs=1e-9)
    assert r["in_phase"] == pytest.approx(C_s, abs=1e-6)
    assert r["out_of_phase"] == pytest.approx(C_c, abs=1e-6 / k)
    assert r["reduced_frequency"] == pytest.approx(k)


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "stewart_lm.cli", *args], capture_output=True, text=True,
                          timeout=600)


README_RUNS = re.compile(
    r"pitch (−[\d.]+) / (−[\d.]+) \(within ([\d.]+) %\), roll damping Cl_p (−[\d.]+) \(−[\d.]+\), yaw damping "
    r"Cn_r (−[\d.]+) \(−[\d.]+\) and −Cn_β (−[\d.]+) \(−[\d.]+\); without the tare the pitch in-phase result "
    r"is \+([\d.]+)")


@pytest.fixture(scope="module")
def published() -> dict[str, str]:
    """The figures the README states for these runs ("Wind-tunnel test"), as printed."""
    text = " ".join((Path(__file__).resolve().parents[1] / "README.md").read_text().split())
    match = README_RUNS.search(text)
    assert match, "the README's sentence on the test suite's tunnel runs is not there as this test reads it"
    names = ("pitch_in", "pitch_out", "within_percent", "roll_out", "yaw_out", "yaw_in", "untared")
    return dict(zip(names, (g.replace("−", "-") for g in match.groups()), strict=True))


def as_printed(value: float, text: str) -> bool:
    """``value`` rounds to ``text`` (the README's figure at its printed precision)."""
    decimals = len(text.partition(".")[2])
    return abs(value - float(text)) <= 0.5 * 10.0 ** -decimals + 1e-12


@pytest.fixture(scope="module")
def tunnel_runs(tmp_path_factory):
    """Wind on and wind off through the composed node graph (balance noise on) for pitch, roll and yaw:
    2.5 s oscillations at 2 Hz about the model's moment reference (2 s at full amplitude)."""
    base = tmp_path_factory.mktemp("tunnel")
    aero = str(config_dir() / "aero" / "generic_transport.yaml")
    bags = {}
    for axis, amplitude in (("roll", "[0, 0, 0, 0.0698, 0, 0]"), ("pitch", "[0, 0, 0, 0, 0.0698, 0]"),
                            ("yaw", "[0, 0, 0, 0, 0, 0.0698]")):
        man = base / f"{axis}.yaml"
        man.write_text("/**:\n  ros__parameters:\n    manoeuvre:\n      kind: sine\n      name: " + axis +
                       f"\n      amplitude: {amplitude}\n      frequency: 2.0\n      duration: 2.5\n"
                       "      fade: 0.25\n      centre: [0.0, 0.0, 0.35]\n")
        for wind in ("on", "off"):
            out = base / f"{axis}_{wind}"
            result = run_cli("run", str(man), "--aero", aero, *(["--wind-off"] if wind == "off" else []),
                             "--no-analyze", "--out", str(out))
            assert result.returncode == 0, result.stdout + result.stderr
            (bags[axis, wind],) = out.glob("*/bag")
    return bags, load_params(config_dir() / "platform.yaml", aero).aero


def derivatives(bags, axis, *extra):
    out = bags[axis, "on"].parent / f"derivatives{''.join(extra)}"
    args = [str(bags[axis, "on"]), *([] if extra else [str(bags[axis, "off"])]), "--out", str(out), *extra]
    result = run_cli("derivatives", *args)
    assert result.returncode == 0, result.stderr
    return json.loads((out / "derivatives.json").read_text())[axis]


def test_the_graph_pair_gives_back_the_pitch_derivatives(tunnel_runs, published):
    """Against the aero file to the README's "within 0.05 %", and the README's figures as printed."""
    bags, aero = tunnel_runs
    r = derivatives(bags, "pitch")
    assert r["cycles"] == 3 and r["airspeed_m_s"] == aero.airspeed
    within = float(published["within_percent"]) / 100
    assert r["in_phase"] == pytest.approx(aero.Cm_alpha, rel=within)  # no Cm_q_dot in the model
    assert r["out_of_phase"] == pytest.approx(aero.Cm_q + aero.Cm_alpha_dot, rel=within)
    assert as_printed(r["in_phase"], published["pitch_in"]), r["in_phase"]
    assert as_printed(r["out_of_phase"], published["pitch_out"]), r["out_of_phase"]


def test_the_wind_on_tracking_is_reported_beside_the_wind_off_and_the_motion_is_as_defined(tunnel_runs):
    """The lift is a disturbance the cascade rejects: more heave error wind on than off, both sub-micrometre;
    with the manoeuvre node's preview the motion has the setpoint's amplitude (0.1 %) and phase (0.1 deg)."""
    from stewart_lm.report import analyse

    bags, _ = tunnel_runs
    tracking = derivatives(bags, "pitch")["tracking_rms_error"]
    assert tracking["wind_on"]["z"] > 1.5 * tracking["wind_off"]["z"]
    assert max(max(run.values()) for run in tracking.values()) < 1e-6  # m and rad
    quality = analyse(bags["pitch", "on"])[0]["motion_quality"]["theta"]
    assert abs(quality["vs_setpoint"]["amplitude_ratio"] - 1.0) < 1e-3
    assert abs(quality["vs_setpoint"]["phase_lag_deg"]) < 0.1


def test_the_graph_pair_gives_back_roll_and_yaw_damping(tunnel_runs, published):
    """Against the aero file to 1 % (measured 0.15 % roll, 0.6 % yaw damping: the balance noise over 3 cycles),
    and the README's figures as printed."""
    bags, aero = tunnel_runs
    roll = derivatives(bags, "roll")["out_of_phase"]
    assert roll == pytest.approx(aero.Cl_p, rel=0.01)
    yaw = derivatives(bags, "yaw")
    assert yaw["out_of_phase"] == pytest.approx(aero.Cn_r, rel=0.01)
    assert yaw["in_phase"] == pytest.approx(-aero.Cn_beta, rel=0.01)  # beta = -psi_body at alpha = 0
    for value, name in ((roll, "roll_out"), (yaw["out_of_phase"], "yaw_out"), (yaw["in_phase"], "yaw_in")):
        assert as_printed(value, published[name]), (name, value)


def test_without_the_tare_the_in_phase_result_is_wrong(tunnel_runs, published):
    """The model's inertia (I_yy w^2 = 0.3 kg m^2 x (4 pi)^2) is larger than its aerodynamic stiffness: the
    untared in-phase result is Cm_alpha + I_yy w^2 / (q S c) = +0.7785, measured to the README's printed digits."""
    bags, aero = tunnel_runs
    untared = derivatives(bags, "pitch", "--no-tare")["in_phase"]
    inertial = aero.model_inertia[1] * (4 * math.pi) ** 2 / (aero.dynamic_pressure * aero.reference_area *
                                                            aero.reference_chord)
    assert untared - aero.Cm_alpha == pytest.approx(inertial, rel=0.002)  # +1.2: the sign of the stiffness flips
    assert as_printed(untared, published["untared"]), untared


def rig_copy(bag, out, t0: float):
    """The pose and balance of a bag as a rig's `ros2 bag record` would hold them: under /rig_a, stamped with
    a wall clock from ``t0`` [s], no metadata of ours, written by rosbags."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from stewart_lm.bag import read_messages

    ts = get_typestore(Stores.ROS2_JAZZY)
    types = {"/platform/pose": "geometry_msgs/msg/PoseStamped", "/balance/wrench": "geometry_msgs/msg/WrenchStamped"}
    with Writer(out, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {topic: writer.add_connection("/rig_a" + topic, msgtype, typestore=ts)
                 for topic, msgtype in types.items()}
        for topic, ns, msg in read_messages(bag, set(types)):
            stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec + int(t0 * 1e9)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 10**9)
            writer.write(conns[topic], ns + int(t0 * 1e9), ts.serialize_cdr(msg, types[topic]))
    return out


def test_the_reduction_of_a_rig_bag_needs_only_pose_and_balance(tunnel_runs, tmp_path):
    """The same pitch pair as rig bags (namespace, wall-clock stamps 37.3 s apart, nothing else): the same
    derivatives, given --aero for the airspeed and reference values; without it, one line saying so."""
    bags, aero = tunnel_runs
    on = rig_copy(bags["pitch", "on"], tmp_path / "on", 1.765e9)
    off = rig_copy(bags["pitch", "off"], tmp_path / "off", 1.765e9 + 37.3)
    aero_file = str(config_dir() / "aero" / "generic_transport.yaml")
    result = run_cli("derivatives", str(on), str(off), "--aero", aero_file, "--out", str(tmp_path / "d"))
    assert result.returncode == 0, result.stderr
    rig = json.loads((tmp_path / "d" / "derivatives.json").read_text())["pitch"]
    ours = derivatives(bags, "pitch")
    assert rig["tare_shift_s"] == pytest.approx(37.3, abs=1e-6)
    assert rig["in_phase"] == pytest.approx(ours["in_phase"], rel=1e-6)
    assert rig["out_of_phase"] == pytest.approx(ours["out_of_phase"], rel=1e-6)
    missing = run_cli("derivatives", str(on), str(off), "--out", str(tmp_path / "e"))
    assert missing.returncode == 2 and "give --aero FILE" in missing.stderr and "Traceback" not in missing.stderr
