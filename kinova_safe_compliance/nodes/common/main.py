"""The common main() of every node: init, priority, spin, clean shutdown on Ctrl-C or external shutdown."""

from __future__ import annotations

import gc
import inspect
import os
import signal
import sys
import threading

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

from kinova_safe_compliance.nodes.common.realtime import apply_realtime_priority
from kinova_safe_compliance.nodes.common.spin import FastLoop, run_standard

__all__ = ["freeze_start_up_objects", "run_node", "spin_nodes"]


def spin_nodes(nodes, executor) -> None:
    """Spin ``nodes`` (already on ``executor``) until shutdown: on the :class:`FastLoop` when every
    node asks for ``spin_mode: waitset`` (a node without the parameter has no hot path and does not
    care), else on the standard executor."""
    modes = {getattr(node, "spin_mode", None) for node in nodes} - {None}
    if modes == {"waitset"}:
        FastLoop(nodes, executor).spin()
    else:
        run_standard(nodes, executor)


def freeze_start_up_objects() -> None:
    """Collect once, then exempt everything alive (modules, models, the node) from later
    collections. A process holding MuJoCo, Pinocchio and rclpy has ~10⁵ long-lived objects; a
    full collection over them stalled the driver's loop ~90 ms (measured: one such gap early in
    a run), now only the objects made since are ever scanned.

    Before that, inspect's module-by-file map is filled: rclpy's logger looks its caller up there,
    and the first lookup in a process walks every loaded module (~35 ms measured: the first
    warning of a run stalled the node's loop that long; ~1 ms once filled)."""
    inspect.getmodule(freeze_start_up_objects.__code__)  # a code object: the full walk, once
    gc.collect()
    gc.freeze()


#: A directory here makes every node write ``<dir>/<node name>.prof`` (cProfile, pstats format)
#: of its spin at exit: where a node's CPU goes in the running graph.
PROFILE_DIR_VARIABLE = "KSC_PROFILE_DIR"


def _spin_profiled(nodes, executor, directory: str | None) -> None:
    if not directory:
        spin_nodes(nodes, executor)
        return
    import cProfile

    profile = cProfile.Profile()
    try:
        profile.runcall(spin_nodes, nodes, executor)
    finally:
        os.makedirs(directory, exist_ok=True)
        profile.dump_stats(os.path.join(directory, f"{nodes[0].get_name()}.prof"))


#: Called once on Ctrl-C or SIGTERM before the context shuts down: the node's final report.
_before_shutdown: list = []


def _final_reports_then_shutdown() -> None:
    for report in _before_shutdown:
        try:
            report()
        except Exception as error:  # a report that fails must not keep the node from stopping
            print(f"final report failed: {type(error).__name__}: {error}", file=sys.stderr)
    rclpy.try_shutdown()


def _shut_down(signum, frame) -> None:
    # Not in the handler itself: it runs between two bytecodes of the main thread, possibly inside
    # rclpy's Context.ok(), which holds the context's lock (not reentrant) that try_shutdown takes
    # too: it then waited for ever (a driver, which asks ok() every loop turn, once in a few
    # stops never exited). A thread takes the lock as soon as the main thread lets go of it.
    threading.Thread(target=_final_reports_then_shutdown, name="shutdown", daemon=True).start()


def run_node(node_class, args=None) -> int:
    """Run one node until shutdown; returns the process exit code.

    A node that fails to start (for example a parameter file value out of range) logs why and
    exits with 1 instead of printing a traceback. A node's ``realtime_priority`` (if it has one)
    is applied to the whole process once the node exists, so the DDS threads get it too.

    Ctrl-C and SIGTERM shut the context down (the loops see it and return) instead of raising
    KeyboardInterrupt: raised inside a message's conversion in ``take_message`` it surfaced as a
    pybind RuntimeError and a traceback at exit. Before that, a node's ``publish_final_report()``
    (if it has one) publishes its last counters, while the context can still carry them: the
    experiments read them from the recorded ``/diagnostics`` to tell a lockstep run that stayed
    exact from one where a wall-clock timeout fired.
    """
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _shut_down)
    node = None
    code = 0
    try:
        node = node_class()
        if callable(getattr(node, "publish_final_report", None)):
            _before_shutdown.append(node.publish_final_report)
        apply_realtime_priority(getattr(node, "realtime_priority", 0), node.get_logger().info)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        freeze_start_up_objects()
        _spin_profiled([node], executor, os.environ.get(PROFILE_DIR_VARIABLE))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    # Start-up validation failed: say why, no traceback. rclpy raises ParameterException (not a
    # ValueError) when a params-file value breaks its descriptor (range, type).
    except (ValueError, ParameterException) as error:
        print(f"[{node_class.__name__}] cannot start: {error}", file=sys.stderr)
        code = 1
    except Exception:
        if rclpy.ok():
            raise
        # Ctrl-C tore the context down under a call in flight: a clean stop all the same.
    finally:
        if node is not None:
            code = code or getattr(node, "exit_code", 0)  # a node that stopped itself on a failure
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return code
