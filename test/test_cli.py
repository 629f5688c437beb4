"""The demo command: runs the closed loop, writes plots and metrics that say the platform tracked."""

import json

from stewart_lm.cli import main


def test_demo_writes_plots_and_metrics(tmp_path, capsys):
    assert main(["demo", "--in-process", "--duration", "1.0", "--frequency", "2.0", "--out", str(tmp_path)]) == 0
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    for name in ("x", "y", "z"):
        assert metrics[name]["max_error"] < 5e-6  # m
        assert abs(metrics[name]["gain"] - 1.0) < 1e-3
    for name in ("phi", "theta", "psi"):
        assert metrics[name]["max_error"] < 1e-4  # rad
    assert 0 < metrics["peak_current_A"] < 15.0
    assert (tmp_path / "pose_tracking.png").stat().st_size > 10_000
    assert (tmp_path / "actuators.png").stat().st_size > 10_000
    assert "peak force" in capsys.readouterr().out


def test_bad_config_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    motor:\n      K_F: -1.0\n")
    assert main(["demo", "--in-process", "--config", str(bad), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "motor.K_F" in err and "allowed" in err
