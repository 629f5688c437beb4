"""What the managed (lifecycle) nodes, the drives and the controller, share: their cleanup and their destruction."""

from __future__ import annotations

from rclpy.lifecycle import LifecycleNode


class ManagedNode(LifecycleNode):
    """A lifecycle node whose ``destroy_node`` frees its rcl node at once. rclpy's LifecycleNode keeps its state
    machine, which holds the rcl node, until the garbage collector frees the Python object; the rcl node's
    finalization then unregisters the /rosout publisher of its logger name, which by then may be a newer node's
    of the same name: a drive of the next run in the same process (a composed graph, a test) lost every log line
    from that moment (``test_ros_rig.py::test_a_destroyed_drive_takes_no_newer_drive_s_log_lines_with_it``)."""

    def destroy_node(self) -> None:
        super().destroy_node()
        self._state_machine.destroy_when_not_in_use()

    def destroy_entities(self, entities) -> None:
        """Destroy publishers, subscriptions and services (``on_cleanup``)."""
        for entity in entities:
            {"Publisher": self.destroy_publisher, "Subscription": self.destroy_subscription,
             "Service": self.destroy_service}[type(entity).__name__](entity)
