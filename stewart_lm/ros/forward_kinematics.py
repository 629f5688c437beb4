"""``forward_kinematics``: the six /actuator_j/state positions -> /platform/pose_estimate (Newton, warm start).

What a user without a pose sensor runs on hardware. A cycle whose solve fails is not published: the
failure goes to the log and /diagnostics instead of a wrong pose.
"""

from __future__ import annotations

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from rclpy.node import Node
from sensor_msgs.msg import JointState

from . import interface as ifc
from .node_support import declare, declare_platform, main_for, warm_platform


class ForwardKinematics(Node):
    def __init__(self, **kwargs):
        super().__init__("forward_kinematics", **kwargs)
        self.plat = warm_platform(declare_platform(self))
        self.every = declare(self, "observation_decimation", 4, 1, 100000)
        self.tol = declare(self, "tolerance", 1e-12, 1e-15, 1e-3)
        self.guess = np.array(declare(self, "initial_pose", list(self.plat.home)))
        self.cycles: dict[int, np.ndarray] = {}
        self.count = 0
        self.diag = ifc.Diagnostics(self, "forward_kinematics")
        self.pub = self.create_publisher(PoseStamped, ifc.POSE_ESTIMATE, ifc.LOCKSTEP_QOS)
        for j in range(1, 7):
            self.create_subscription(JointState, ifc.actuator_topic(j, "state"), lambda m, j=j: self.on_state(j, m),
                                     ifc.LOCKSTEP_QOS)
        self.diag.set(DiagnosticStatus.OK, "waiting for actuator states")

    def on_state(self, j: int, msg: JointState) -> None:
        ns = ifc.time_ns(msg.header.stamp)
        if len(msg.position) != 1:
            self.diag.reject("state", f"state of actuator {j} rejected: need one position")
            return
        dV = self.cycles.setdefault(ns, np.full(6, np.nan))
        dV[j - 1] = msg.position[0]
        if np.isnan(dV).any():
            return
        for old in [c for c in self.cycles if c <= ns]:
            del self.cycles[old]
        self.count += 1
        if (self.count - 1) % self.every:
            return
        try:
            result = self.plat.forward_kinematics_solve(dV, self.guess, tol=self.tol)
        except ValueError as exc:
            self.diag.set(DiagnosticStatus.ERROR, f"forward kinematics failed: {exc}")
            return
        if not result.converged:
            self.diag.set(DiagnosticStatus.ERROR, f"forward kinematics did not converge: residual "
                                                  f"{result.residual:.2e} m")
            return
        self.guess = result.pose
        self.pub.publish(ifc.pose_msg(result.pose, ns))
        if self.diag.level != DiagnosticStatus.OK:
            self.diag.set(DiagnosticStatus.OK, "estimating")


def main(argv=None) -> int:
    return main_for(ForwardKinematics, argv)


if __name__ == "__main__":
    raise SystemExit(main())
