"""Live parameter changes during a trial, at given simulation times, through the parameter service.

This is what a user does with ``ros2 param set /qp_controller tasks.posture.gamma 1.0`` while the
arm runs: the same ``rcl_interfaces/srv/SetParameters`` call, sent when ``/clock`` passes the
requested time. In lockstep the graph keeps stepping while the call is in flight, so a change
lands a few steps after its time; every answer (accepted or refused, with the reason and the
simulation time it was sent at) is kept for the report.
"""

from __future__ import annotations

import dataclasses
import os
import threading

__all__ = ["LiveChange", "ParameterScheduler"]


@dataclasses.dataclass
class LiveChange:
    """One parameter change: requested at ``t`` [s] of simulation time."""

    t: float
    node: str
    name: str
    value: object
    sent_at: float | None = None
    accepted: bool | None = None
    reason: str = ""


class ParameterScheduler(threading.Thread):
    """A background thread with its own rclpy context that sends ``changes`` on time.

    Args:
        domain_id: the run's ROS_DOMAIN_ID (the graph's).
        changes: the changes, in any order.
    """

    def __init__(self, domain_id: int, changes: list[LiveChange]):
        super().__init__(name="parameter-scheduler", daemon=True)
        self.domain_id = domain_id
        self.changes = sorted(changes, key=lambda c: c.t)
        self._done = threading.Event()
        self.error: str | None = None

    def stop(self) -> None:
        self._done.set()
        self.join(timeout=10.0)

    def run(self) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # as the run's processes
        context = Context()
        rclpy.init(args=[], context=context, domain_id=self.domain_id)  # the CLI's arguments are not ROS's
        try:
            node = self._make_node(context)
            executor = SingleThreadedExecutor(context=context)
            executor.add_node(node)
            while not self._done.is_set() and context.ok():
                executor.spin_once(timeout_sec=0.05)
            node.destroy_node()
        except Exception as error:  # reported, never raised into the trial
            self.error = f"{type(error).__name__}: {error}"
        finally:
            if context.ok():
                rclpy.shutdown(context=context)

    def _make_node(self, context):
        from rcl_interfaces.srv import SetParameters
        from rclpy.node import Node
        from rclpy.parameter import Parameter
        from rosgraph_msgs.msg import Clock

        from kinova_safe_compliance.nodes.common import qos_for
        from kinova_safe_compliance.wire.topics import TOPICS

        node = Node("demo_parameter_scheduler", context=context)
        clients = {c.node: node.create_client(SetParameters, f"/{c.node}/set_parameters") for c in self.changes}
        pending = list(self.changes)

        def on_clock(msg: Clock) -> None:
            now = msg.clock.sec + msg.clock.nanosec * 1e-9
            while pending and pending[0].t <= now + 1e-9:
                change = pending.pop(0)
                change.sent_at = now
                request = SetParameters.Request(parameters=[Parameter(change.name, value=change.value).to_parameter_msg()])
                future = clients[change.node].call_async(request)
                future.add_done_callback(lambda f, c=change: self._answered(c, f))

        node.create_subscription(Clock, TOPICS.clock, on_clock, qos_for(TOPICS.clock))
        return node

    @staticmethod
    def _answered(change: LiveChange, future) -> None:
        result = future.result().results[0]
        change.accepted, change.reason = result.successful, result.reason
