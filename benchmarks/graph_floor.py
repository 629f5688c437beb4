"""The floor of the lockstep graph: the same nodes, topics, QoS, message bytes and order of a cycle as the
product graph (docs/ros_interface.md, "The cycle"), with no physics, no control law and no checks.

    python benchmarks/graph_floor.py composed SECONDS      # all ten nodes in one process
    python benchmarks/graph_floor.py processes SECONDS     # ten processes

Prints the wall time per cycle once ``platform_sim`` has run SECONDS of wall time (the first fifth skipped).
What the product graph costs above this is the Python work of its nodes; this is what rclpy and DDS cost.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import rclpy
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from stewart_lm.ros import cdr
from stewart_lm.ros import interface as ifc
from stewart_lm.ros.executor import spin
from stewart_lm.ros.timing import wall_timer

PERIOD = 250_000  # ns, the 4 kHz servo cycle
CLOCK_EVERY = OBSERVE_EVERY = 4


class Sim(Node):
    def __init__(self, seconds: float):
        super().__init__("floor_sim")
        self.k, self.got, self.seconds, self.marks = 0, 0, seconds, []
        self.pub_clock = self.create_publisher(Clock, ifc.CLOCK, ifc.LOCKSTEP_QOS)
        self.pub_car = self.create_publisher(JointState, ifc.CARRIAGES, ifc.LOCKSTEP_QOS)
        for j in range(1, 7):
            self.create_subscription(JointState, ifc.force_topic(j), self.on_force, ifc.LOCKSTEP_QOS, raw=True)
        self.values = [0.0] * 12
        self.finished = False
        self.timer = wall_timer(self, 0.05, self.start)

    def start(self) -> None:
        if self.pub_car.get_subscription_count() >= 6 and self.count_publishers(ifc.REFERENCE) and \
                all(self.count_publishers(ifc.force_topic(j)) for j in range(1, 7)):
            self.destroy_timer(self.timer)
            time.sleep(0.5)
            self.t0 = time.perf_counter()
            self.publish()

    def publish(self) -> None:
        ns = self.k * PERIOD
        if self.k % CLOCK_EVERY == 0:
            self.pub_clock.publish(cdr.encode_clock(ns))
        self.pub_car.publish(ifc.CARRIAGES_CDR.encode(ns, self.values))

    def on_force(self, raw: bytes) -> None:
        self.got += 1
        if self.got == 6:
            self.got = 0
            self.k += 1
            self.marks.append(time.perf_counter())
            if self.marks[-1] - self.t0 >= self.seconds:
                self.finished = True
                n = len(self.marks)
                steady = self.marks[n // 5:]
                print(f"floor: {(steady[-1] - steady[0]) / (len(steady) - 1) * 1e6:.1f} us per cycle", flush=True)
                return
            self.publish()


class Drive(Node):
    def __init__(self, j: int):
        super().__init__(f"floor_drive_{j}")  # topics actuator_<j>/... in the root namespace
        self.state_cdr, self.force_cdr = ifc.state_cdr(j), ifc.effort_cdr(j)
        self.pub_state = self.create_publisher(JointState, ifc.actuator_topic(j, "state"), ifc.LOCKSTEP_QOS)
        self.pub_force = self.create_publisher(JointState, ifc.force_topic(j), ifc.LOCKSTEP_QOS)
        self.pub_motor = self.create_publisher(JointState, ifc.actuator_topic(j, "motor"), ifc.LOCKSTEP_QOS)
        self.create_subscription(JointState, ifc.CARRIAGES, self.on_carriages, ifc.LOCKSTEP_QOS, raw=True)
        self.create_subscription(JointState, ifc.actuator_topic(j, "command"), self.on_command, ifc.LOCKSTEP_QOS,
                                 raw=True)
        self.pending, self.commands = None, set()

    def on_carriages(self, raw: bytes) -> None:
        ns = cdr.header_stamp(raw)
        self.pub_state.publish(self.state_cdr.encode(ns, (0.0, 0.0, 0.0)))
        self.pending = ns
        self.run()

    def on_command(self, raw: bytes) -> None:
        self.commands.add(cdr.header_stamp(raw))
        self.run()

    def run(self) -> None:
        if self.pending is not None and self.pending in self.commands:
            ns, self.pending = self.pending, None
            self.commands.discard(ns)
            self.pub_force.publish(self.force_cdr.encode(ns, (0.0,)))
            if ns // PERIOD % OBSERVE_EVERY == 0:
                self.pub_motor.publish(ifc.MOTOR_CDR.encode(ns, (0.0,) * 6))


class Controller(Node):
    def __init__(self):
        super().__init__("floor_controller")
        self.cmd_cdr = [ifc.effort_cdr(j) for j in range(1, 7)]
        self.pubs = [self.create_publisher(JointState, ifc.actuator_topic(j, "command"), ifc.LOCKSTEP_QOS)
                     for j in range(1, 7)]
        self.pub_states = self.create_publisher(JointState, ifc.ACTUATORS_STATE, ifc.LOCKSTEP_QOS)
        self.create_subscription(JointState, ifc.REFERENCE, self.on_reference, ifc.LOCKSTEP_QOS, raw=True)
        for j in range(1, 7):
            self.create_subscription(JointState, ifc.actuator_topic(j, "state"), self.on_state, ifc.LOCKSTEP_QOS,
                                     raw=True)
        self.states, self.refs = {}, set()
        self.timer = wall_timer(self, 0.05, self.start)

    def start(self) -> None:
        if all(p.get_subscription_count() for p in self.pubs):
            self.destroy_timer(self.timer)
            for j in range(6):
                self.pubs[j].publish(self.cmd_cdr[j].encode(0, (0.0,)))

    def on_reference(self, raw: bytes) -> None:
        ns = cdr.header_stamp(raw)
        self.refs.add(ns)
        self.step(ns)

    def on_state(self, raw: bytes) -> None:
        ns = cdr.header_stamp(raw)
        self.states[ns] = self.states.get(ns, 0) + 1
        self.step(ns)

    def step(self, ns: int) -> None:
        if self.states.get(ns) == 6 and ns in self.refs:
            del self.states[ns]
            self.refs.discard(ns)
            if ns // PERIOD % OBSERVE_EVERY == 0:
                self.pub_states.publish(ifc.ACTUATORS_STATE_CDR.encode(ns, (0.0,) * 18))
            for j in range(6):
                self.pubs[j].publish(self.cmd_cdr[j].encode(ns + PERIOD, (0.0,)))


class InverseKinematics(Node):
    def __init__(self):
        super().__init__("floor_inverse_kinematics")
        self.pub = self.create_publisher(JointState, ifc.REFERENCE, ifc.LOCKSTEP_QOS)
        self.create_subscription(Clock, ifc.CLOCK, self.on_clock, ifc.LOCKSTEP_QOS, raw=True)

    def on_clock(self, raw: bytes) -> None:
        ns = cdr.decode_clock(raw)
        for k in range(CLOCK_EVERY):
            self.pub.publish(ifc.REFERENCE_CDR.encode(ns + k * PERIOD, (0.0,) * 18))


class ForwardKinematics(Node):
    def __init__(self):
        super().__init__("floor_forward_kinematics")
        self.create_subscription(JointState, ifc.ACTUATORS_STATE, lambda raw: None, ifc.LOCKSTEP_QOS, raw=True)


def build(role: str, seconds: float) -> list[Node]:
    if role == "sim":
        return [Sim(seconds)]
    if role.startswith("drive"):
        return [Drive(int(role[5:]))]
    return [{"controller": Controller, "ik": InverseKinematics, "fk": ForwardKinematics}[role]()]


ROLES = ["sim", "ik", "controller", "fk", *(f"drive{j}" for j in range(1, 7))]


def main() -> int:
    how, seconds = sys.argv[1], float(sys.argv[2])
    # use_sim_time as in the product graph: every node's time source takes /clock
    args = ["floor", "--ros-args", "-p", "use_sim_time:=true"]
    if how == "processes":
        procs = [subprocess.Popen([sys.executable, __file__, "role", str(seconds), r], env=os.environ)
                 for r in ROLES[1:]]
        try:
            return subprocess.call([sys.executable, __file__, "role", str(seconds), "sim"])
        finally:
            for p in procs:
                p.kill()
    rclpy.init(args=args)
    nodes = build(sys.argv[3], seconds) if how == "role" else [n for r in ROLES for n in build(r, seconds)]
    spin(nodes, until=lambda: getattr(nodes[0], "finished", False), linger=0.0)
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
