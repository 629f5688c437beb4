"""``bringup``: takes the managed nodes of a platform through their lifecycle transitions, as nav2's
lifecycle_manager does: configure every one, then activate them in order (the six drives, then the
controller: a controller must never command a drive that does not follow). Runs in the platform's
namespace; ``node_names`` are relative to it (default ``interface.MANAGED_NODES``). A service answer lost in
the first moments after discovery (DDS can match a client's request before its reply) is recovered by asking
the node's state after 2 s. A transition that fails is reported (log and /diagnostics, naming the node) and
the bring-up stops there: nothing after it is activated. With ``exit_when_done`` it ends once all are active
(``stewart-lm sim`` keeps it up).
"""

from __future__ import annotations

import time

from diagnostic_msgs.msg import DiagnosticStatus
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.node import Node

from . import interface as ifc
from .diagnostics import Diagnostics
from .executor import main_for
from .parameters import declare
from .timing import wall_timer

CONFIGURE, ACTIVATE = Transition.TRANSITION_CONFIGURE, Transition.TRANSITION_ACTIVATE
GOAL = {CONFIGURE: State.PRIMARY_STATE_INACTIVE, ACTIVATE: State.PRIMARY_STATE_ACTIVE}


class Bringup(Node):
    ANSWER_TIMEOUT = 2.0  # [s] a service answer can be lost right after discovery: then the state is asked
    SETTLE = 0.5  # [s] a service found is called this much later (a request at the moment of discovery can be lost)

    def __init__(self, **kwargs):
        super().__init__("bringup", **kwargs)
        names = declare(self, "node_names", list(ifc.MANAGED_NODES), "the managed nodes, in the order of activation, "
                                                                     "relative to this node's namespace")
        self.exit_when_done = declare(self, "exit_when_done", False, "end once every managed node is active")
        self.steps = [(CONFIGURE, n) for n in names] + [(ACTIVATE, n) for n in names]
        self.change_state = {n: self.create_client(ChangeState, f"{n}/change_state") for n in names}
        self.get_state = {n: self.create_client(GetState, f"{n}/get_state") for n in names}
        self.asked = None  # (future, wall time, what was asked: "change" | "state") of the step under way
        self.ready_since: dict[str, float] = {}  # when each node's change_state service was found
        self.failed = False
        self.finished = False
        self.diag = Diagnostics(self)
        self.diag.set(DiagnosticStatus.OK, f"waiting for {', '.join(names)}")
        wall_timer(self, 0.05, self.on_timer)

    def on_timer(self) -> None:
        while self.steps and not self.failed and self._step():
            pass

    def _step(self) -> bool:
        """Advance the first step; True when it is done (go on with the next one)."""
        transition, name = self.steps[0]
        verb = "configure" if transition == CONFIGURE else "activate"
        if self.asked is None:
            client = self.change_state[name]
            if not client.service_is_ready():
                self.ready_since.pop(name, None)
            elif time.monotonic() - self.ready_since.setdefault(name, time.monotonic()) >= self.SETTLE:
                future = client.call_async(ChangeState.Request(transition=Transition(id=transition)))
                self.asked = (future, time.monotonic(), "change")
            return False
        future, sent, what = self.asked
        if not future.done():
            if time.monotonic() - sent > self.ANSWER_TIMEOUT:  # the node still in its constructor (a cold numba
                # compile takes seconds: its lifecycle services exist already), or the answer lost: ask its state
                self.get_logger().info(f"{name}: no answer to {verb} within {self.ANSWER_TIMEOUT} s (still starting, "
                                       "or the answer was lost); asking its state")
                self.asked = (self.get_state[name].call_async(GetState.Request()), time.monotonic(), "state")
            return False
        self.asked = None
        if what == "state":
            state = future.result().current_state.id
            if state != GOAL[transition]:
                return False  # not there: ask for the transition again
        elif not future.result().success:
            self.failed = True
            message = f"{verb} of {name} failed (its log and /diagnostics say why); bring-up stopped"
            self.get_logger().error(message)
            self.diag.set(DiagnosticStatus.ERROR, message)
            return False
        self.get_logger().info(f"{name}: {verb}d")
        self.steps.pop(0)
        if not self.steps:
            self.diag.set(DiagnosticStatus.OK, "all active")
            self.finished = self.exit_when_done
        return True


def bring_up(nodes) -> None:
    """The same order for managed nodes in this process (composed): configure all, then activate each;
    raises RuntimeError naming the node whose transition failed."""
    from rclpy.lifecycle import TransitionCallbackReturn

    for verb in ("configure", "activate"):
        for node in nodes:
            if getattr(node, f"trigger_{verb}")() != TransitionCallbackReturn.SUCCESS:
                raise RuntimeError(f"{verb} of {node.get_fully_qualified_name()} failed (its log says why)")


def main(argv=None) -> int:
    return main_for(Bringup, argv)


if __name__ == "__main__":
    raise SystemExit(main())
