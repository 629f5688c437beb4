"""The wind-tunnel flights through the node graph (the model's forced oscillations wind on and wind off, as the
README's commands fly them) and what is reduced from them: the derivatives of the aero file come back, without
the tare they do not, a rig's copy of the bags gives the same, and the README's derivatives and recording tables
are what these flights give now. The six flights run side by side once for the whole file (``tunnel_bags``)."""

from __future__ import annotations

import json
import math
import re
from pathlib import Path

import derivatives_table  # benchmarks/ (conftest puts it on the path)
import flights
import pytest
import recording_table
from flights import run_cli
from readme import prose, readme_table

from stewart_lm.params import config_dir, load_params

pytest.importorskip("rclpy")
pytestmark = pytest.mark.slow


# The roll and yaw oscillations of the suite: 4 deg at 2 Hz about the model's moment reference, as the shipped
# config/manoeuvres/model_{roll,yaw}_oscillation.yaml but 2.5 s (2 s at full amplitude: 4 cycles).
SHORT_OSCILLATION = ("/**:\n  ros__parameters:\n    manoeuvre:\n      kind: sine\n      name: {axis}\n"
                     "      amplitude: {amplitude}\n      frequency: 2.0\n      duration: 2.5\n      fade: 0.25\n"
                     "      centre: [0.0, 0.0, 0.35]\n")


@pytest.fixture(scope="module")
def tunnel_bags(tmp_path_factory):
    """The model's forced oscillations, each wind on and wind off (the tare), through the composed graph with
    balance noise: pitch as the README flies it (config/manoeuvres/model_pitch_oscillation.yaml), roll and yaw
    shorter (SHORT_OSCILLATION); six flights, side by side (test/flights.py). (axis, "on" | "off") -> its bag."""
    base = tmp_path_factory.mktemp("tunnel")
    aero = str(config_dir() / "aero" / "generic_transport.yaml")
    manoeuvres = {"pitch": "model_pitch_oscillation"}
    for axis, amplitude in (("roll", "[0, 0, 0, 0.0698, 0, 0]"), ("yaw", "[0, 0, 0, 0, 0, 0.0698]")):
        manoeuvres[axis] = str(base / f"{axis}.yaml")
        (base / f"{axis}.yaml").write_text(SHORT_OSCILLATION.format(axis=axis, amplitude=amplitude))
    commands = {(axis, wind): ["run", man, "--aero", aero, *(["--wind-off"] if wind == "off" else []),
                               "--no-analyze", "--out", str(base / f"{axis}_{wind}")]
                for axis, man in manoeuvres.items() for wind in ("on", "off")}
    done = flights.fly(commands)
    for key, result in done.items():
        assert result.returncode == 0, (key, result.stdout + result.stderr)
    return {key: next((base / f"{key[0]}_{key[1]}").glob("*/bag")) for key in commands}


README_RUNS = re.compile(
    r"The suite's roll and yaw oscillations \(as `config/manoeuvres/model_\{roll,yaw\}_oscillation.yaml`, 4 "
    r"cycles\) give roll damping Cl_p (−[\d.]+) \(−[\d.]+\), yaw damping Cn_r (−[\d.]+) \(−[\d.]+\) and "
    r"−Cn_β (−[\d.]+) \(−[\d.]+\), the pitch oscillation the table's within ([\d.]+) % of the aero file; without "
    r"the tare the pitch in-phase result is \+([\d.]+)")


@pytest.fixture(scope="module")
def published() -> dict[str, str]:
    """The figures the README states for these runs ("Wind-tunnel test"), as printed."""
    text = " ".join((Path(__file__).resolve().parents[1] / "README.md").read_text().split())
    match = README_RUNS.search(text)
    assert match, "the README's sentence on the tunnel runs is not there as this test reads it"
    names = ("roll_out", "yaw_out", "yaw_in", "within_percent", "untared")
    return dict(zip(names, (g.replace("−", "-") for g in match.groups()), strict=True))


def as_printed(value: float, text: str) -> bool:
    """``value`` rounds to ``text`` (the README's figure at its printed precision)."""
    decimals = len(text.partition(".")[2])
    return abs(value - float(text)) <= 0.5 * 10.0 ** -decimals + 1e-12


@pytest.fixture(scope="module")
def tunnel_runs(tunnel_bags):
    """The suite's wind-tunnel flights (conftest.tunnel_bags) and the aero file they flew."""
    aero = load_params(config_dir() / "platform.yaml", config_dir() / "aero" / "generic_transport.yaml").aero
    return tunnel_bags, aero


def derivatives(bags, axis, *extra):
    out = bags[axis, "on"].parent / f"derivatives{''.join(extra)}"
    args = [str(bags[axis, "on"]), *([] if extra else [str(bags[axis, "off"])]), "--out", str(out), *extra]
    result = run_cli("derivatives", *args)
    assert result.returncode == 0, result.stderr
    return json.loads((out / "derivatives.json").read_text())[axis]


def test_the_graph_pair_gives_back_the_pitch_derivatives(tunnel_runs, published):
    """Against the aero file to the README's "within 0.06 %" (the table's figures themselves are held by
    test_readme_figures.py, on the same pair)."""
    bags, aero = tunnel_runs
    r = derivatives(bags, "pitch")
    assert r["cycles"] == 5 and r["airspeed_m_s"] == aero.airspeed
    within = float(published["within_percent"]) / 100
    assert r["in_phase"] == pytest.approx(aero.Cm_alpha, rel=within)  # no Cm_q_dot in the model
    assert r["out_of_phase"] == pytest.approx(aero.Cm_q + aero.Cm_alpha_dot, rel=within)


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
    """Against the aero file to 1 % (the balance noise over 4 cycles),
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
    """The same pitch pair as rig bags (namespace, wall-clock stamps 37.3 s apart, nothing else): given --aero for
    the airspeed and reference values and --frequency (a rig's bag holds no manoeuvre), the same derivatives; the
    frequency found in the motion instead is within 2e-5 of 2 Hz (the 5 cycles and the balance noise), which moves
    the in-phase part by 4e-5 (measured 3e-5: its printed fourth digit, at most); without --aero, one line saying
    so."""
    bags, aero = tunnel_runs
    on = rig_copy(bags["pitch", "on"], tmp_path / "on", 1.765e9)
    off = rig_copy(bags["pitch", "off"], tmp_path / "off", 1.765e9 + 37.3)
    aero_file = str(config_dir() / "aero" / "generic_transport.yaml")
    ours = derivatives(bags, "pitch")
    for extra, rel, name in ((["--frequency", "2"], 1e-7, "given"), ([], 1e-4, "found")):
        result = run_cli("derivatives", str(on), str(off), "--aero", aero_file, "--out", str(tmp_path / name), *extra)
        assert result.returncode == 0, result.stderr
        rig = json.loads((tmp_path / name / "derivatives.json").read_text())["pitch"]
        print(f"rig bag, frequency {name}: {rig['frequency_Hz']:.8f} Hz, in-phase {rig['in_phase']:.6f} "
              f"(ours {ours['in_phase']:.6f}), out-of-phase {rig['out_of_phase']:.5f} ({ours['out_of_phase']:.5f})")
        assert rig["tare_shift_s"] == pytest.approx(37.3, abs=1e-6)
        assert rig["frequency_Hz"] == pytest.approx(2.0, rel=rel * 0.2)
        assert rig["in_phase"] == pytest.approx(ours["in_phase"], rel=rel)
        assert rig["out_of_phase"] == pytest.approx(ours["out_of_phase"], rel=rel)
    missing = run_cli("derivatives", str(on), str(off), "--out", str(tmp_path / "e"))
    assert missing.returncode == 2 and "give --aero FILE" in missing.stderr and "Traceback" not in missing.stderr


def test_the_recording_table_is_what_a_recording_holds_now(tunnel_bags):
    """The README's wind-tunnel pitch run with the default profile, recorded now (the suite's own flight of it):
    its messages and their data in simulated time as the README prints them (the count exactly, the data to
    0.1 MB; the bag on disk holds /diagnostics too, published on wall-clock timers, and is this machine's)."""
    published = readme_table(recording_table.HEADER)[2].split(" | ")
    assert published[0] == "| `analysis` (default)"
    assert published[1] == recording_table.simulated_cell(recording_table.measure(tunnel_bags["pitch", "on"]))


def test_the_derivatives_table_is_what_the_readme_commands_give_now(tunnel_bags, tmp_path):
    """The README's three wind-tunnel commands (the pitch oscillation wind off and on through the graph: the
    suite's own flights of them, then `derivatives`): the sentence before the table and the table as printed,
    every figure at its precision."""
    r = derivatives_table.reduce_pair(tunnel_bags["pitch", "on"], tunnel_bags["pitch", "off"], tmp_path)
    text = prose()
    assert f"for the pitch run above {derivatives_table.sentence(r)}:" in text, derivatives_table.sentence(r)
    assert readme_table(derivatives_table.HEADER) == derivatives_table.table(r)
