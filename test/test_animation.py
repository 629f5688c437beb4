"""The 3D animation: one GIF frame per resampled pose; the drawing follows the pose (the title aside)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("matplotlib")
from PIL import Image  # noqa: E402

from stewart_lm import Platform  # noqa: E402
from stewart_lm.plots import animation  # noqa: E402
from stewart_lm.recording import Recording, Series  # noqa: E402
from stewart_lm.reference import DOF_NAMES  # noqa: E402


def test_gif_has_a_frame_per_pose_and_draws_the_pose(tmp_path):
    plat = Platform.default()
    t = np.arange(0.0, 0.5, 0.001)
    true = plat.home + np.outer(np.sin(2 * np.pi * 2.0 * t), [0, 0, 0.01, 0, np.radians(2.0), 0])
    empty = Series.of([], DOF_NAMES)
    rec = Recording(tmp_path, 0, {"true": Series(t, true, DOF_NAMES), "setpoint": empty}, {}, {}, empty,
                    np.zeros(0, np.int64), None, None)
    gif = animation(plat, rec, tmp_path / "platform.gif", fps=20.0)  # frames at 0, 0.05, ... 0.45 s
    with Image.open(gif) as img:
        assert img.n_frames == 10
        frames = []
        for k in range(img.n_frames):
            img.seek(k)
            rgb = np.asarray(img.convert("RGB"), float)
            frames.append(rgb[rgb.shape[0] // 8:])  # below the title

    def changed(a, b):  # pixels that changed colour, not only shade (each GIF frame has its own palette)
        return int((np.abs(frames[a] - frames[b]).max(axis=2) > 60).sum())

    # t = 0 and t = 0.25 s are both home (sin 0 = sin pi); t = 0.1 s is 9.5 mm and 1.9 deg away
    assert changed(0, 5) <= 20
    assert changed(0, 2) > 1000
