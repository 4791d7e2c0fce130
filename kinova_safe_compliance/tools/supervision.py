"""What bringup does when a node process ends, and the graph's status (no ROS import).

The robot's side of the graph outlives the rest, as a real arm outlives the PC that commands it:
when the controller, the estimator or the F/T publisher dies in realtime mode, the driver keeps
running and its command watchdog holds the arm, bringup names the node and its exit code, and
restarts it if asked to (``--restart``, at most ``max_restarts`` times per node). The driver
ending stops the graph: with code 0 it finished its scenario, otherwise the robot is gone. In
lockstep a lost node ends the run too, since what follows is no longer what the scenario says.

:class:`Supervisor` also aggregates the nodes' own diagnostics into one status for the graph
(worst level first, as ROS's diagnostic aggregator does; a node silent for ``stale_after_s`` is
STALE), which bringup publishes on ``/diagnostics`` as ``bringup: graph``.
"""

from __future__ import annotations

import dataclasses
import enum

__all__ = ["Action", "OK", "WARN", "ERROR", "STALE", "Supervisor"]

OK, WARN, ERROR, STALE = 0, 1, 2, 3  # diagnostic_msgs/DiagnosticStatus levels
_LEVEL_NAMES = {OK: "OK", WARN: "WARN", ERROR: "ERROR", STALE: "STALE"}
_DRIVER = "gen3_driver"


class Action(enum.Enum):
    """What to do about a node process that ended."""

    FINISHED = "finished"  # the driver's scenario ended: stop the graph, exit 0
    STOP = "stop"          # stop the graph, exit non-zero
    RESTART = "restart"    # start the node again
    KEEP = "keep"          # the rest of the graph runs on without it


@dataclasses.dataclass
class _Node:
    running: bool = True
    code: int | None = None
    restarts: int = 0
    level: int | None = None
    message: str = ""
    reported_at: float | None = None


class Supervisor:
    """The policy above for the nodes ``names``.

    Args:
        names: the node processes bringup started.
        lockstep: the graph's timing mode is lockstep.
        restart: restart a node that died (realtime only).
        max_restarts: restarts per node before it is left down.
        stale_after_s: a running node whose last diagnostics are older than this is STALE [s].
    """

    def __init__(self, names, lockstep: bool, restart: bool, max_restarts: int = 3, stale_after_s: float = 3.0):
        self.nodes = {name: _Node() for name in names}
        self.lockstep, self.restart, self.max_restarts = lockstep, restart, max_restarts
        self.stale_after_s = stale_after_s

    def exited(self, name: str, code: int) -> Action:
        """Record that ``name`` ended with ``code``; what to do about it."""
        node = self.nodes[name]
        node.running, node.code = False, code
        if name == _DRIVER:
            return Action.FINISHED if code == 0 else Action.STOP
        if self.lockstep:
            return Action.STOP
        if self.restart and node.restarts < self.max_restarts:
            return Action.RESTART
        return Action.KEEP

    def restarted(self, name: str) -> int:
        """Record a restart of ``name``; returns how many it has had."""
        node = self.nodes[name]
        node.running, node.code, node.reported_at = True, None, None
        node.restarts += 1
        return node.restarts

    def report(self, name: str, level: int, message: str, now: float) -> None:
        """A node's own diagnostics (a status whose name is the node's) arrived at ``now``."""
        node = self.nodes.get(name)
        if node is not None:
            node.level, node.message, node.reported_at = int(level), message, now

    def graph_status(self, now: float) -> tuple[int, str, dict[str, str]]:
        """(level, message, values) of the whole graph: the worst of its nodes."""
        worst, problems, values = OK, [], {}
        for name, node in self.nodes.items():
            if not node.running:
                level, text = ERROR, f"exited with code {node.code}"
            elif node.reported_at is None or now - node.reported_at > self.stale_after_s:
                level, text = STALE, "no diagnostics" if node.reported_at is None else (
                    f"diagnostics {now - node.reported_at:.1f} s old")
            else:
                level, text = node.level, node.message
            if level != OK:
                problems.append(f"{name}: {text}")
            worst = max(worst, level)
            values[f"{name} process"] = "running" if node.running else f"exited ({node.code})"
            values[f"{name} restarts"] = str(node.restarts)
            values[f"{name} level"] = _LEVEL_NAMES.get(level, str(level))
            values[f"{name} message"] = text
        return worst, "; ".join(problems) or "all nodes OK", values
