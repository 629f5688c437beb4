"""``forward_kinematics``: /actuators/state (the six synchronized encoder positions) -> /platform/pose_estimate.

What a user without a pose sensor runs on hardware: Newton with a warm start from the last estimate. The
controller publishes /actuators/state every ``observation_decimation`` cycles, so the estimate comes at the
observation rate. A cycle whose solve fails is not published: the failure goes to the log and /diagnostics
instead of a wrong pose.
"""

from __future__ import annotations

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from . import interface as ifc
from .diagnostics import Diagnostics
from .executor import main_for
from .parameters import declare, declare_initial_pose, declare_mode, declare_platform
from .warmup import warm_platform


class ForwardKinematics(Node):
    def __init__(self, **kwargs):
        super().__init__("forward_kinematics", **kwargs)
        self.plat = warm_platform(declare_platform(self))
        self.tol = declare(self, "tolerance", 1e-12, "[m] Newton's tolerance on the actuator positions", 1e-15, 1e-3)
        self.guess = np.array(declare_initial_pose(self, self.plat.home))
        self.diag = Diagnostics(self)
        qos = ifc.cycle_qos(declare_mode(self))
        self.pub = self.create_publisher(PoseStamped, ifc.POSE_ESTIMATE, qos)
        self.create_subscription(JointState, ifc.ACTUATORS_STATE, self.on_states, qos, raw=True)
        self.diag.set(DiagnosticStatus.OK, "waiting for actuator states")

    def on_states(self, raw: bytes) -> None:
        got = ifc.read(ifc.ACTUATORS_STATE_CDR, raw)
        if isinstance(got, str) or not all(math.isfinite(v) for v in got[1][:6]):
            self.diag.reject("state", f"actuator states rejected: need six finite positions; got {got}")
            return
        ns, values = got
        try:
            result = self.plat.forward_kinematics_solve(np.array(values[:6]), self.guess, tol=self.tol)
        except ValueError as exc:
            self.diag.set(DiagnosticStatus.ERROR, f"forward kinematics failed: {exc}")
            return
        if not result.converged:
            self.diag.set(DiagnosticStatus.ERROR, f"forward kinematics did not converge: residual "
                                                  f"{result.residual:.2e} m")
            return
        self.guess = result.pose
        self.pub.publish(ifc.pose_bytes(result.pose, ns))
        self.diag.cycle()
        if self.diag.level != DiagnosticStatus.OK or self.diag.message != "estimating":
            self.diag.set(DiagnosticStatus.OK, "estimating")


def main(argv=None) -> int:
    return main_for(ForwardKinematics, argv)


if __name__ == "__main__":
    raise SystemExit(main())
