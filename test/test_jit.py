"""The numba-compiled kernels and the pure-Python fallback (STEWART_LM_NO_JIT=1) give the same numbers: one
source run two ways (a check of the compilation and of the fallback, not of the physics: the physics has its
independent checks in test_motor, test_mechanism_lagrange, test_closed_loop's energy balance)."""

import json
import os
import subprocess
import sys

import numpy as np

SCRIPT = """
import json, numpy as np
from stewart_lm import Platform, jit
from stewart_lm.reference import sine_reference, FIG6_AMPLITUDES
plat = Platform.default()
poses = plat.home + np.array([[0.01, -0.02, 0.03, 0.05, -0.04, 0.1], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
res = plat.simulate(sine_reference(plat.home, FIG6_AMPLITUDES, 2.0), 0.05)  # 200 servo cycles
print(json.dumps({"jit": jit.HAVE_NUMBA, "ik": plat.inverse_kinematics(poses).tolist(),
                  "F": plat.static_forces(poses[0]).tolist(), "pose": res.pose.tolist(), "i_q": res.i_q.tolist(),
                  "fk": plat.forward_kinematics(plat.inverse_kinematics(poses[0])).tolist()}))
"""


def run(no_jit: bool) -> dict:
    env = dict(os.environ, STEWART_LM_NO_JIT="1" if no_jit else "0")
    out = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_pure_python_fallback_matches_numba():
    compiled, python = run(False), run(True)
    assert compiled["jit"] is True and python["jit"] is False
    for key in ("ik", "F", "pose", "i_q", "fk"):  # the whole run, every cycle
        np.testing.assert_allclose(python[key], compiled[key], rtol=1e-9, atol=1e-12, err_msg=key)
