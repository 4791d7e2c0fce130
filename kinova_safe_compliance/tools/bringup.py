"""``bringup``: start the whole graph (ros2 launch is not installable here, so the package brings this).

Each node runs as its own process (``python -m kinova_safe_compliance.nodes.<name>``) with its
``config/<name>.yaml`` and a generated overrides file for the timing mode; logs are forwarded with
a ``[name]`` prefix. The launcher waits until every node is in the ROS graph, then supervises
(:mod:`kinova_safe_compliance.tools.supervision`): on Ctrl-C (or SIGTERM) it stops every node
cleanly; when a node dies it says which and with what exit code; in realtime the rest of the
graph runs on (the driver holds the arm) and ``--restart`` starts the node again, while the
driver ending, or any node in lockstep, stops the graph. The graph's aggregate status goes to
``/diagnostics`` as ``bringup: graph``. ``--composed`` runs all nodes in this one process on one
executor instead. ``--live-view`` also starts ``live_view`` (the graph in Foxglove,
:mod:`kinova_safe_compliance.tools.live_view`) as one more process at normal priority, next to
the graph and outside its supervision: its end is reported, the graph runs on.

Mode overrides (``--mode``): lockstep sets the driver's ``clock_mode``, ``use_sim_time`` and stamp
matching in the estimator and the controller, sequence stamps in the wrench publisher, so a run is
reproducible, no real-time priorities (nothing to gain, and on two cores they would starve a
recorder) and niceness 5 (``--nice``): a lockstep graph runs as fast as the CPUs allow, and the
processes next to it (a bag recorder, a test) must come first; realtime sets the opposite and
keeps the configured priorities. The wrench publisher stays on wall time in both: its stamps come
from the RDT sequence and its timers run on the steady clock, so it has no use for ``/clock``, and
subscribed to it, its executor woke for each of the 1000 a second (44 % of a core, the busiest
node of a lockstep graph; interleaved lockstep runs: 0.55 / 0.79 / 0.60 × realtime without it,
0.47 / 0.45 / 0.60 with). ``--composed`` also delivers the 1 kHz topics in-process
(:mod:`kinova_safe_compliance.nodes.common.spin`).

Transport and discovery (``--transport``, ``--discovery``): ``shm`` (default) starts the nodes
with Fast DDS's shared-memory transport only and localhost discovery, which the measurements in
``scripts/bench`` found fastest on one host; ``udp`` with UDPv4 only; ``auto`` with Fast DDS's
default of both (processes on one host still use shared memory). Across hosts: ``udp`` or
``auto``, with ``--discovery subnet`` (multicast) or ``static_peers`` (unicast to the other
hosts). Larger shared-memory segments would let a stalled bag recorder lose less, but only an XML
profile sets them, and with localhost discovery a profile's transport came next to a second,
default one (two segments per process), and four processes held fewer deadlines in A/B runs
(0.969 / 0.979 against 0.986 / 0.992): :mod:`kinova_safe_compliance.tools.fastdds`.

Deployment (``--deployment FILE``, ``config/deployments/``): the graph spread over hosts
(:mod:`kinova_safe_compliance.tools.deployment`). This host's part (``--host``, or the host whose
address is this machine's) runs its nodes with the file's transport and discovery, and the
addresses of the F/T box; ``--nodes``, ``--transport``, ``--discovery`` and ``--ft-address`` (a
real box) override the file. docs/deployment.md has the layouts and their figures.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import yaml

from kinova_safe_compliance.contract import diagnostic_node
from kinova_safe_compliance.resources import share_dir
from kinova_safe_compliance.timing_modes import LOCKSTEP_NICE, mode_overrides
from kinova_safe_compliance.tools.deployment import (DISCOVERIES, TRANSPORTS, DeploymentError, HostPlan,
                                                    load_deployment)
from kinova_safe_compliance.tools.supervision import Action, Supervisor

__all__ = ["GRAPH", "host_plan", "live_view_command", "local_addresses", "main", "parse_overrides",
           "stop_process_groups"]

#: Node name → class, in start order: the driver comes last so that, in lockstep, its start gate
#: finds every subscriber (and the wrench publisher's stream) already there.
GRAPH = {
    "wrench_publisher": "WrenchPublisherNode",
    "torque_estimator": "TorqueEstimatorNode",
    "qp_controller": "QpControllerNode",
    "gen3_driver": "Gen3DriverNode",
}
def parse_overrides(items: list[str]) -> dict[str, dict]:
    """``node:name:=value`` strings → {node: {name: value}} (values parsed as YAML)."""
    out: dict[str, dict] = {}
    for item in items:
        head, sep, value = item.partition(":=")
        node, colon, name = head.partition(":")
        if not sep or not colon or not node or not name:
            raise SystemExit(f"bringup: -p takes node:parameter:=value, got {item!r}")
        out.setdefault(node, {})[name] = yaml.safe_load(value)
    return out


def _params_files(nodes, config_dir: Path, overrides: dict, tmp: Path) -> dict[str, list[str]]:
    files = {}
    for name in nodes:
        cfg = config_dir / f"{name}.yaml"
        if not cfg.is_file():
            raise SystemExit(f"bringup: no parameters file {cfg}")
        extra = tmp / f"{name}_overrides.yaml"
        extra.write_text(yaml.safe_dump({name: {"ros__parameters": overrides.get(name, {})}}))
        files[name] = [str(cfg), str(extra)]
    return files


def _forward(name: str, stream) -> None:
    for line in stream:
        sys.stdout.write(f"[{name}] {line}")
        sys.stdout.flush()


class _Graph:
    """The node processes and their supervision."""

    def __init__(self, env: dict | None = None, nice: int = 0):
        self.procs: dict[str, subprocess.Popen] = {}
        self.tools: dict[str, subprocess.Popen] = {}  # next to the graph (live_view), not supervised
        self._reported: set[str] = set()  # names whose end ended() has returned
        self._env = env
        self._nice = ["nice", "-n", str(nice)] if nice else []

    def start(self, name: str, params: list[str]) -> None:
        self._reported.discard(name)
        args = [*self._nice, sys.executable, "-m", f"kinova_safe_compliance.nodes.{name}", "--ros-args"]
        for path in params:
            args += ["--params-file", path]
        proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                start_new_session=True, env=self._env)
        threading.Thread(target=_forward, args=(name, proc.stdout), daemon=True).start()
        self.procs[name] = proc

    def start_live_view(self, args) -> None:
        """``live_view`` next to the graph: not niced, no real-time priority, not one of the nodes."""
        self.tools["live_view"] = _start_live_view(args, self._env)

    def tools_ended(self) -> list[tuple[str, int]]:
        """(name, exit code) of each tool process that ended since the last call."""
        ended = [(name, proc.returncode) for name, proc in self.tools.items() if proc.poll() is not None]
        for name, _ in ended:
            del self.tools[name]
        return ended

    def dead(self) -> tuple[str, int] | None:
        for name, proc in self.procs.items():
            if proc.poll() is not None:
                return name, proc.returncode
        return None

    def ended(self) -> list[tuple[str, int]]:
        """(name, exit code) of each node process that ended since the last call (the driver
        first: a finished scenario ends the others too)."""
        ended = [(name, proc.returncode) for name, proc in self.procs.items()
                 if proc.poll() is not None and name not in self._reported]
        self._reported.update(name for name, _ in ended)
        return sorted(ended, key=lambda item: item[0] != "gen3_driver")

    def stop(self, grace_s: float = 10.0) -> None:
        stop_process_groups([*self.tools.values(), *self.procs.values()], grace_s)


def stop_process_groups(procs, grace_s: float) -> None:
    """SIGINT to each process's group, then SIGKILL to those still running after ``grace_s``."""
    for proc in procs:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
    deadline = time.monotonic() + grace_s
    for proc in procs:
        try:
            proc.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def live_view_command(args) -> list[str]:
    """The ``live_view`` process of ``--live-view``: no ``nice``, no ``--ros-args`` of the nodes."""
    return [sys.executable, "-m", "kinova_safe_compliance.tools.live_view", "--port", str(args.live_view_port),
            "--rate-hz", repr(args.live_view_rate_hz), *(["--eager"] if args.live_view_eager else [])]


def _start_live_view(args, env: dict | None) -> subprocess.Popen:
    proc = subprocess.Popen(live_view_command(args), stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True, env=env)
    threading.Thread(target=_forward, args=("live_view", proc.stdout), daemon=True).start()
    return proc


def wait_for_nodes(names, timeout_s: float, dead=lambda: None) -> bool:
    """True once every node name is in the ROS graph; False on timeout or a dead process."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    context = Context()
    rclpy.init(args=[], context=context)  # not sys.argv: its -p node:name:=value read as remap rules
    probe = Node("bringup_probe", context=context)
    try:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and dead() is None:
            if set(names) <= set(probe.get_node_names()):
                return True
            time.sleep(0.1)
        return False
    finally:
        probe.destroy_node()
        rclpy.shutdown(context=context)


def _start_graph(graph: _Graph, files, timeout_s: float) -> str | None:
    """Start the nodes, the driver last once the others are in the graph; None or why not."""
    first = [name for name in files if name != "gen3_driver"]
    for stage in (first, [name for name in files if name not in first]):
        for name in stage:
            graph.start(name, files[name])
        if stage and not wait_for_nodes(list(graph.procs), timeout_s, graph.dead):
            failed = graph.dead()
            if failed == ("gen3_driver", 0):  # a short scenario ended before the probe saw it
                return None  # the supervision below reports it as a finished scenario
            return f"{failed[0]} exited with code {failed[1]}" if failed else "timed out"
    return None


def _use_environment(env: dict) -> None:
    """This process (its readiness probe, or the composed graph) on the nodes' transport."""
    os.environ.update(env)
    for key in set(os.environ) - set(env):
        del os.environ[key]


def local_addresses() -> list[str]:
    """This machine's (this network namespace's) IPv4 addresses, from ``ip -4 -o addr``."""
    done = subprocess.run(["ip", "-4", "-o", "addr", "show"], capture_output=True, text=True, timeout=10)
    return [field.split("/")[0] for line in done.stdout.splitlines()
            for prev, field in zip(line.split(), line.split()[1:]) if prev == "inet"]


def host_plan(args) -> HostPlan:
    """What this host runs: the deployment's part for it, or the whole graph on this host; the
    command line's choices override the file's."""
    if args.deployment is None:
        plan = HostPlan("localhost", tuple(GRAPH), tuple(GRAPH), args.transport or "shm",
                        args.discovery or "localhost", (), {}, ())
        if args.ft_address:
            plan = dataclasses.replace(plan, parameters={
                "wrench_publisher": {"sensor_address": args.ft_address},
                "gen3_driver": {"ft_box.enabled": False, "lockstep_wait_for_ft_client": False}})
    else:
        deployment = load_deployment(args.deployment)
        host = args.host or deployment.find_host(local_addresses())
        plan = deployment.plan(host, transport=args.transport, discovery=args.discovery,
                               ft_address=args.ft_address, ft_box_netns=args.ft_box_netns)
    if args.nodes is not None:  # alone, the graph is these nodes; in a deployment, a part of this host's
        nodes = tuple(name for name in GRAPH if name in args.nodes)
        if args.deployment and not set(nodes) <= set(plan.nodes):
            raise DeploymentError(f"--nodes {' '.join(nodes)}: host {plan.host!r} of {args.deployment} runs "
                                  f"{', '.join(plan.nodes) or 'no node'}; --nodes can only leave some of them out")
        plan = dataclasses.replace(plan, nodes=nodes, graph=plan.graph if args.deployment else nodes)
    if args.static_peers:
        if plan.discovery != "static_peers":
            raise DeploymentError(f"--static-peers needs --discovery static_peers (discovery is {plan.discovery})")
        plan = dataclasses.replace(plan, static_peers=tuple(args.static_peers.split(",")))
    plan.environment({})  # the transport's checks, before anything starts
    if not plan.nodes:
        raise DeploymentError(f"host {plan.host!r} runs none of the nodes (a box of its own): nothing to start")
    return plan


def _niceness(args) -> int:
    return args.nice if args.nice is not None else (LOCKSTEP_NICE if args.mode == "lockstep" else 0)


class _GraphReporter:
    """bringup's own node: takes the nodes' ``/diagnostics`` and publishes the graph's aggregate
    there once a second (``bringup: graph``, :meth:`Supervisor.graph_status`)."""

    def __init__(self, supervisor: Supervisor):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor

        from kinova_safe_compliance.nodes.common import qos_for
        from kinova_safe_compliance.nodes.common.inputs import checked_subscription
        from kinova_safe_compliance.wire.topics import TOPICS

        self._supervisor, self._array = supervisor, DiagnosticArray
        self._context = Context()
        rclpy.init(args=[], context=self._context)
        self._node = rclpy.create_node("bringup", context=self._context)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        qos = qos_for(TOPICS.diagnostics)
        self._pub = self._node.create_publisher(DiagnosticArray, TOPICS.diagnostics, qos)
        checked_subscription(self._node, DiagnosticArray, TOPICS.diagnostics, self._on_diagnostics, qos,
                             lambda error: None)  # a malformed array carries no node's status
        self._node.create_timer(1.0, self._publish)

    def _on_diagnostics(self, msg) -> None:
        now = time.monotonic()
        for status in msg.status:
            self._supervisor.report(diagnostic_node(status.name), status.level[0], status.message, now)  # an octet

    def _publish(self) -> None:
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

        level, message, values = self._supervisor.graph_status(time.monotonic())
        status = DiagnosticStatus(level=bytes([level]), name="bringup: graph", message=message, hardware_id="",
                                  values=[KeyValue(key=k, value=v) for k, v in values.items()])
        array = self._array(status=[status])
        array.header.stamp = self._node.get_clock().now().to_msg()
        self._pub.publish(array)

    def spin_once(self, timeout_s: float) -> None:
        self._executor.spin_once(timeout_sec=timeout_s)

    def close(self) -> None:
        import rclpy

        self._node.destroy_node()
        rclpy.shutdown(context=self._context)


def _supervise(graph: _Graph, files, args, stop: threading.Event) -> int:
    """Until Ctrl-C, the duration, or the end of the run (:class:`Supervisor`); the exit code."""
    supervisor = Supervisor(files, lockstep=args.mode == "lockstep", restart=args.restart)
    reporter = _GraphReporter(supervisor)
    try:
        deadline = time.monotonic() + args.duration if args.duration else None
        while not stop.is_set():
            for name, code in graph.tools_ended():
                print(f"bringup: {name} exited with code {code}; the graph runs on", flush=True)
            for name, code in graph.ended():
                action = supervisor.exited(name, code)
                if action is Action.FINISHED:
                    print("bringup: gen3_driver finished its scenario; stopping the graph", flush=True)
                    return 0
                if action is Action.STOP:
                    print(f"bringup: node {name} exited with code {code}; stopping the graph", flush=True)
                    return code or 1
                if action is Action.RESTART:
                    graph.start(name, files[name])
                    count = supervisor.restarted(name)
                    print(f"bringup: node {name} exited with code {code}; restarted it "
                          f"({count} of {supervisor.max_restarts})", flush=True)
                else:
                    print(f"bringup: node {name} exited with code {code}; the rest of the graph runs on "
                          "(the driver's watchdog holds the arm; --restart restarts a node)", flush=True)
            if deadline is not None and time.monotonic() > deadline:
                return 0
            reporter.spin_once(0.1)
        return 0
    finally:
        reporter.close()


def _run_processes(files, args) -> int:
    _use_environment(args.environment)
    graph = _Graph(dict(os.environ), _niceness(args))
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        why = _start_graph(graph, files, args.ready_timeout)
        if why is not None:
            print(f"bringup: the graph did not come up ({why})", flush=True)
            return 1
        print(f"bringup: graph up ({', '.join(files)}) in {args.mode} mode", flush=True)
        if args.live_view:
            graph.start_live_view(args)
        return _supervise(graph, files, args, stop)
    finally:
        graph.stop()
        print("bringup: stopped", flush=True)


def _run_composed(files, args) -> int:
    """The composed graph, with ``live_view`` next to it (started first: before nice and priority)."""
    _use_environment(args.environment)
    live_view = _start_live_view(args, dict(os.environ)) if args.live_view else None
    try:
        return _compose(files, args)
    finally:
        if live_view is not None:
            stop_process_groups([live_view], 10.0)


def _compose(files, args) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    from kinova_safe_compliance.nodes.common.main import freeze_start_up_objects, spin_nodes
    from kinova_safe_compliance.nodes.common.realtime import apply_realtime_priority

    if _niceness(args):
        os.nice(_niceness(args))
    ros_args = ["--ros-args"] + [a for name in files for path in files[name] for a in ("--params-file", path)]
    rclpy.init(args=ros_args)
    executor, nodes = SingleThreadedExecutor(), []
    try:
        for name in files:
            module = importlib.import_module(f"kinova_safe_compliance.nodes.{name}")
            nodes.append(getattr(module, GRAPH[name])())
            executor.add_node(nodes[-1])
        # One process: the highest priority any of its nodes asks for, reported as the process's.
        apply_realtime_priority(max(getattr(n, "realtime_priority", 0) for n in nodes),
                                lambda line: print(f"bringup: composed process: {line}", flush=True))
        print(f"bringup: composed graph up ({', '.join(files)}) in {args.mode} mode", flush=True)
        freeze_start_up_objects()
        if args.duration:
            stopper = threading.Timer(args.duration, rclpy.try_shutdown)
            stopper.daemon = True
            stopper.start()
        # The loop serves hot subscriptions in node order: the controller first, so that the command
        # of a step leaves before the estimator's work (in realtime it does not wait for τ̂e).
        order = {name: i for i, name in enumerate(("qp_controller", "gen3_driver", "torque_estimator"))}
        spin_nodes(sorted(nodes, key=lambda n: order.get(n.get_name(), len(order))), executor)
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0
    finally:
        for node in nodes:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bringup", description=__doc__.split("\n\n")[0])
    parser.add_argument("--mode", choices=["realtime", "lockstep"], default="realtime")
    parser.add_argument("--composed", action="store_true", help="all nodes in this process, one executor")
    parser.add_argument("--transport", choices=TRANSPORTS, default=None,
                        help="Fast DDS transports of the nodes: shm (shared memory only; the default on one "
                             "host), udp (UDPv4 only), auto (both); default: the deployment's")
    parser.add_argument("--discovery", choices=DISCOVERIES, default=None,
                        help="how the nodes find each other: localhost (the default on one host), subnet "
                             "(multicast), static_peers (unicast to the deployment's other hosts)")
    parser.add_argument("--static-peers", default="", metavar="ADDR,ADDR",
                        help="with --discovery static_peers: these addresses instead of the deployment's")
    parser.add_argument("--deployment", type=Path, default=None, metavar="FILE",
                        help="the graph spread over hosts (config/deployments/*.yaml): this host runs its part")
    parser.add_argument("--host", default=None, help="this host's name in --deployment (default: by its address)")
    parser.add_argument("--ft-address", default=None, metavar="ADDR",
                        help="a real F/T box at this address: the wrench publisher reads it, the driver serves none")
    parser.add_argument("--ft-box-netns", default="", metavar="NAME",
                        help="the simulated box answers in this network namespace (the test bed's box host)")
    parser.add_argument("--nodes", nargs="+", choices=list(GRAPH), default=None,
                        help="a subset of the graph (default: all four, or this host's part of --deployment)")
    parser.add_argument("--config-dir", type=Path, default=None, help="default: the installed config/")
    parser.add_argument("-p", "--param", action="append", default=[], metavar="NODE:NAME:=VALUE",
                        help="override one parameter of one node (repeatable)")
    parser.add_argument("--nice", type=int, default=None,
                        help="niceness of the nodes (default: lockstep 5, so that a recorder or a test at normal "
                             "priority keeps up with a graph that runs as fast as it can; realtime 0)")
    parser.add_argument("--duration", type=float, default=0.0, help="stop after this many seconds (0: run)")
    parser.add_argument("--restart", action="store_true",
                        help="realtime: start a node that died again (at most 3 times each); the driver's "
                             "faults are cleared by its ~/clear_faults service, not by a restart")
    parser.add_argument("--ready-timeout", type=float, default=60.0, help="[s] to wait for the graph")
    parser.add_argument("--live-view", action="store_true",
                        help="also serve the graph to Foxglove (live_view, at normal priority, outside the graph)")
    parser.add_argument("--live-view-port", type=int, default=8765, help="live_view's WebSocket port (0: any free one)")
    parser.add_argument("--live-view-rate-hz", type=float, default=100.0,
                        help="[Hz] live_view's rate per channel (the 1 kHz topics decimated)")
    parser.add_argument("--live-view-eager", action="store_true",
                        help="live_view builds every channel even with no browser watching (bench --live-view)")
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        plan = host_plan(args)
    except DeploymentError as error:
        raise SystemExit(f"bringup: {error}") from None
    nodes = list(plan.nodes)
    args.environment = plan.environment(os.environ)
    for line in plan.notes:
        print(f"bringup: {line}", flush=True)
    overrides = mode_overrides(args.mode, plan.graph)
    for node, values in plan.parameters.items():
        overrides.setdefault(node, {}).update(values)
    for node, values in parse_overrides(args.param).items():
        if node not in GRAPH:
            raise SystemExit(f"bringup: unknown node {node!r}; nodes: {', '.join(GRAPH)}")
        overrides.setdefault(node, {}).update(values)
    config_dir = args.config_dir or share_dir() / "config"
    with tempfile.TemporaryDirectory(prefix="bringup_") as tmp:
        files = _params_files(nodes, config_dir, overrides, Path(tmp))
        return (_run_composed if args.composed else _run_processes)(files, args)


if __name__ == "__main__":
    raise SystemExit(main())
