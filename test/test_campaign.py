"""Campaign files (campaign.py) and the reduction's new parts (derivatives.py) on synthetic runs: the plunge's angle
of attack from the motion, a multi-sine's derivative per frequency, an oscillation about a trim, the standard
errors against their closed form, and a tare whose motion is another flagged. (test_campaign_graph.py flies a
campaign through the node graph.)"""

from __future__ import annotations

import math

import numpy as np
import pytest

from stewart_lm.campaign import CampaignError, load_campaign, seed_of
from stewart_lm.derivatives import Run, reduce
from stewart_lm.manoeuvre import Manoeuvre, manoeuvre_from_dict
from stewart_lm.params import AeroParams

AERO = AeroParams(airspeed=40.0, reference_area=0.2, reference_chord=0.2, reference_span=1.0)
QSC = AERO.dynamic_pressure * AERO.reference_area * AERO.reference_chord
KC = AERO.reference_chord / (2 * AERO.airspeed)  # c / 2V
T = np.arange(0.0, 8.0, 1e-3)


def envelope(t, start=0.5, end=7.5, fade=0.5):
    """1 between the fades, linear ramps of ``fade`` s in and out (the runs' oscillation)."""
    return np.clip(np.minimum(t - start, end - t) / fade, 0.0, 1.0)


def trim(t, alpha0, fade=0.25):
    """A trim of alpha0 reached in ``fade`` s from t = 0.1 and left ``fade`` s before the end."""
    return alpha0 * np.clip(np.minimum(t - 0.1, 7.9 - t) / fade, 0.0, 1.0)


def plunge_run(alpha0, Z, f, cm_alpha, cm_alpha_dot, wind=True, manoeuvre=True):
    """Heave z = Z env sin(wt) at the trim alpha0 (the platform pitched -alpha0); the angle of attack in closed
    form, alpha = alpha0 - atan2(z', V); the balance's moment the air's, Cm_alpha (alpha - alpha0) + c/2V
    Cm_alpha_dot alpha' (zero wind off)."""
    w = 2 * math.pi * f
    env, denv = envelope(T), np.gradient(envelope(T), T)
    z = Z * env * np.sin(w * T)
    zd = Z * (denv * np.sin(w * T) + env * w * np.cos(w * T))
    alpha = trim(T, alpha0) - np.arctan2(zd, AERO.airspeed)
    loads = np.zeros((T.size, 6))
    if wind:
        loads[:, 4] = QSC * (cm_alpha * (alpha - trim(T, alpha0)) + KC * cm_alpha_dot * np.gradient(alpha, T))
    angles = np.zeros((T.size, 3))
    angles[:, 1] = trim(T, alpha0)  # body pitch theta_b = alpha0 at the trim
    positions = np.column_stack([np.zeros_like(T), np.zeros_like(T), 0.45 + z])
    m = Manoeuvre("plunge", "sine", np.array([0, 0, Z, 0, 0, 0.0]), f, 8.0) if manoeuvre else None
    return Run("synthetic plunge", T, angles, T, loads, manoeuvre=m, positions=positions)


def test_a_plunge_gives_cm_alpha_and_cm_alpha_dot_from_the_angle_of_attack_of_its_motion():
    """The reduction finds alpha from the positions (aero.air_data, the rates by differences): both derivatives
    to 0.1 % (the differences' error, (w dt)^2 / 6, is 6e-5), at the trim's incidence, and so from a rig's
    bag (no manoeuvre: the angles still, the heave moving)."""
    for manoeuvre in (True, False):
        on = plunge_run(0.1, 0.02, 3.0, -0.36, -3.45, manoeuvre=manoeuvre)
        off = plunge_run(0.1, 0.02, 3.0, -0.36, -3.45, wind=False, manoeuvre=manoeuvre)
        (axis, r), = reduce(on, off, AERO).items()
        assert axis == "plunge" and r["flags"] == []
        assert r["in_phase"] == pytest.approx(-0.36, rel=1e-3)
        assert r["out_of_phase"] == pytest.approx(-3.45, rel=1e-3)
        assert r["incidence_deg"] == pytest.approx(math.degrees(0.1), abs=1e-4)
        assert r["amplitude_deg"] == pytest.approx(math.degrees(math.atan(0.02 * 2 * math.pi * 3 / 40)), rel=1e-3)


def pitch_run(freqs, amplitudes, in_phase, out_of_phase, alpha0=0.0, noise=0.0, seed=0, wind=True):
    """Pitch theta_b = alpha0 (a trim) + env sum_i A_i sin(w_i t); the air moment per frequency C_s,i a_i +
    C_c,i k_i a_i' / w_i (a model whose derivatives change with frequency), plus white noise [N m] on the
    balance."""
    env = envelope(T)
    angle, coef = trim(T, alpha0), np.zeros_like(T)
    for f, A, cs, cc in zip(freqs, amplitudes, in_phase, out_of_phase, strict=True):
        w = 2 * math.pi * f
        k = w * AERO.reference_chord / (2 * AERO.airspeed)
        angle = angle + A * env * np.sin(w * T)
        coef += cs * A * env * np.sin(w * T) + cc * k * A * env * np.cos(w * T)
    angles = np.zeros((T.size, 3))
    angles[:, 1] = angle
    loads = np.zeros((T.size, 6))
    loads[:, 4] = (QSC * coef if wind else 0.0) + noise * np.random.default_rng(seed).standard_normal(T.size)
    kind = "multisine" if len(freqs) > 1 else "sine"
    m = Manoeuvre("p", kind, np.array([0, 0, 0, 0, -sum(amplitudes), 0.0]), min(freqs), 8.0,
                  frequencies=tuple(freqs) if kind == "multisine" else ())
    return Run("synthetic pitch", T, angles, T, loads, manoeuvre=m)


def test_a_multisine_gives_a_derivative_per_frequency():
    """Three frequencies in one run, each with derivatives of its own: each returned to 1e-6, about a 6 deg trim
    (its fades left out)."""
    freqs, amps = (1.0, 2.0, 3.0), (0.0175, 0.0175, 0.0175)
    cs, cc = (-0.43, -0.40, -0.36), (-10.7, -9.9, -8.8)
    on = pitch_run(freqs, amps, cs, cc, alpha0=0.1047)
    off = pitch_run(freqs, amps, cs, cc, alpha0=0.1047, wind=False)
    (axis, r), = reduce(on, off, AERO).items()
    assert axis == "pitch" and len(r["components"]) == 3 and r["flags"] == []
    for c, f, want_s, want_c in zip(r["components"], freqs, cs, cc, strict=True):
        assert c["frequency_Hz"] == f
        assert c["in_phase"] == pytest.approx(want_s, abs=1e-6)
        assert c["out_of_phase"] == pytest.approx(want_c, abs=1e-5)
    assert r["incidence_deg"] == pytest.approx(math.degrees(0.1047), abs=1e-6)
    assert r["cycles"] == 5  # the whole 1 s periods from the onset (0.225 s) inside the fades (1-7 s)


def test_the_standard_errors_are_the_regression_s_closed_form_with_white_noise():
    """sigma on the moment, N samples over the cycles: the in-phase and out-of-phase coefficients' standard errors
    are sigma / (q S c) sqrt(2 / N) / A (and / k), within 10 % (the residual's estimate of sigma from N = 6000
    samples is good to 1 %); the cycle spread's is of the same size."""
    sigma, f, A = 0.02, 1.0, 0.0349
    on = pitch_run((f,), (A,), (-0.43,), (-10.7,), noise=sigma, seed=1)
    off = pitch_run((f,), (A,), (-0.43,), (-10.7,), wind=False)
    (_, r), = reduce(on, off, AERO).items()
    n = round(r["cycles"] / f / 1e-3)
    k = r["reduced_frequency"]
    se = sigma / QSC * math.sqrt(2.0 / n) / A
    assert r["regression_se"]["in_phase"] == pytest.approx(se, rel=0.1)
    assert r["regression_se"]["out_of_phase"] == pytest.approx(se / k, rel=0.1)
    assert r["standard_error"]["in_phase"] >= r["regression_se"]["in_phase"]
    assert 0.3 * se < r["spread"]["in_phase"] / math.sqrt(r["cycles"]) < 3 * se


@pytest.mark.parametrize("tare, words", [
    (dict(amplitudes=(0.0524,)), "tare mismatch: amplitude [3.002] deg against the run's [2.0] deg"),
    (dict(freqs=(1.5,)), "tare mismatch: frequencies [1.5] Hz against the run's [1.0] Hz"),
    (dict(alpha0=0.05), "tare mismatch: incidence 2.865 deg against the run's 0.000 deg"),
])
def test_a_tare_of_another_motion_is_flagged(tare, words):
    run = dict(freqs=(1.0,), amplitudes=(0.0349,), in_phase=(-0.43,), out_of_phase=(-10.7,))
    on = pitch_run(**run)
    off = pitch_run(**{**run, **tare}, wind=False)
    (_, r), = reduce(on, off, AERO).items()
    assert words in r["flags"][0]


def test_the_shipped_campaign_is_the_grid_its_file_gives():
    c = load_campaign("pitch_incidence_sweep")
    assert len(c.points) == 13 and len(c.flights()) == 26
    pitch = next(p for p in c.points if p.axis == "pitch" and p.incidence > 0.2 and p.frequencies[0] < 1.5)
    assert pitch.frequencies[0] == pytest.approx(0.015708 * 2 * 40 / (2 * math.pi * 0.2))  # k -> f
    m = manoeuvre_from_dict(c.manoeuvre(pitch))
    assert m.offset[4] == -pitch.incidence and m.amplitude[4] == pitch.amplitude and m.trim_time == 0.75
    assert m.duration == pytest.approx(6 / pitch.frequencies[0] + 2 * (0.5 + 0.75))
    home = np.array([0, 0, 0.45, 0, 0, 0.0])
    held = m.poses(home, np.array([0.6, 0.74]))  # the trim reached, the oscillation not begun
    np.testing.assert_allclose(held[:, 4], -pitch.incidence)
    assert sum(p.kind == "multisine" for p in c.points) == 1 and sum(p.axis == "plunge" for p in c.points) == 3
    assert {f["seed"] for f in c.flights().values()} == {seed_of(name) for name in c.flights()}


def test_shared_tares_serve_every_point_of_the_same_motion(tmp_path):
    text = ("campaign:\n  aero: aero/high_alpha_transport.yaml\n  tares: {tares}\n  sets:\n    - axis: pitch\n"
            "      incidence: [0.0]\n      amplitude: [0.02]\n      frequency: [2.0]\n      repeats: 3\n")
    for tares, flights in (("per_point", 6), ("shared", 4)):
        (tmp_path / "c.yaml").write_text(text.format(tares=tares))
        c = load_campaign(tmp_path / "c.yaml")
        assert len(c.points) == 3 and len(c.flights()) == flights
    off = [f for f in c.flights().values() if f["wind_off"]]
    assert len(off) == 1 and len(off[0]["points"]) == 3


@pytest.mark.parametrize("set_text, words", [
    ("- axis: pitch\n  incidence: [0.0]\n  amplitude: [0.02]\n", "give one of 'frequency' [Hz], 'reduced_frequency'"),
    ("- axis: pitch\n  incidence: [0.0]\n  amplitude: [0.02]\n  frequency: 1\n  reduced_frequency: 0.1\n",
     "not ['frequency', 'reduced_frequency']"),
    ("- axis: heave\n  incidence: [0.0]\n  amplitude: [0.02]\n  frequency: 1\n", "'axis' = 'heave'; allowed: pitch"),
    ("- axis: pitch\n  incidence: []\n  amplitude: [0.02]\n  frequency: 1\n", "'incidence' is an empty list"),
    ("- axis: pitch\n  incidence: [0.5]\n  amplitude: [0.02]\n  frequency: 1\n", "'incidence' = 0.5 is out of range"),
    ("- axis: pitch\n  incidence: [0.0]\n  amplitude: [0.02]\n  frequency: 1\n  mach: 0.3\n",
     "unknown field(s) ['mach']"),
])
def test_a_bad_campaign_file_is_refused_naming_the_field(tmp_path, set_text, words):
    body = "".join("    " + line + "\n" for line in set_text.splitlines())
    (tmp_path / "c.yaml").write_text(f"campaign:\n  aero: aero/high_alpha_transport.yaml\n  sets:\n{body}")
    with pytest.raises(CampaignError) as info:
        load_campaign(tmp_path / "c.yaml")
    assert words in str(info.value) and "sets[0]" in str(info.value)


def test_a_campaign_without_wind_or_aero_file_is_refused(tmp_path):
    (tmp_path / "c.yaml").write_text("campaign:\n  aero: aero/none.yaml\n  sets: []\n")
    with pytest.raises(CampaignError, match="'aero' = 'aero/none.yaml': no such file"):
        load_campaign(tmp_path / "c.yaml")
    with pytest.raises(CampaignError, match="campaign file nowhere not found; shipped campaigns: pitch_incidence"):
        load_campaign("nowhere")
