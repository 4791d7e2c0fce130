"""bringup: the graph as processes or composed, its supervision, and what each mode sets."""

from __future__ import annotations

import os
import signal
import time

import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from kinova_safe_compliance.experiments.processes import descendants, free_udp_port
from kinova_safe_compliance.nodes.common import qos_for
from kinova_safe_compliance.timing_modes import mode_overrides
from kinova_safe_compliance.tools.deployment import transport_environment

from ..conftest import PYTHON, ros_environment

def bringup(*args: str) -> list[str]:
    """The bringup command on a free F/T port (RDT's 49152 may be taken by another graph)."""
    port = free_udp_port()
    return [PYTHON, "-m", "kinova_safe_compliance.tools.bringup", *args,
            "-p", f"gen3_driver:ft_box.port:={port}", "-p", f"wrench_publisher:sensor_port:={port}"]


def torque_mode(tmp_path) -> list[str]:
    """bringup arguments for a driver that starts torque mode at t = 0 (the controller is idle
    until the driver's LOW_LEVEL servoing; the actuators switch at its first command)."""
    scenario = tmp_path / "torque_mode.yaml"
    scenario.write_text("- {t: 0.0, action: start_torque_mode}\n")
    return ["-p", f"gen3_driver:scenario_file:={scenario}"]


def _call(rclpy_context, service: str, timeout: float = 30.0):
    """A std_srvs/Trigger call, as ``ros2 service call`` makes it: the response."""
    node = rclpy.create_node("bringup_test_caller", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    try:
        client = node.create_client(Trigger, service)
        deadline = time.monotonic() + timeout
        while not client.service_is_ready():
            assert time.monotonic() < deadline, f"no {service}"
            executor.spin_once(timeout_sec=0.01)
        future = client.call_async(Trigger.Request())
        executor.spin_until_future_complete(future, timeout_sec=max(0.1, deadline - time.monotonic()))
        assert future.done(), f"{service} did not answer"
        return future.result()
    finally:
        node.destroy_node()


def _commands(rclpy_context, proc, count: int, timeout: float = 60.0) -> list[JointState]:
    node = rclpy.create_node("bringup_test_probe", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    got = []
    node.create_subscription(JointState, "/gen3/joint_command", got.append, qos_for("/gen3/joint_command"))
    try:
        deadline = time.monotonic() + timeout
        while len(got) < count and time.monotonic() < deadline and proc.poll() is None:
            executor.spin_once(timeout_sec=0.01)
    finally:
        node.destroy_node()
    return got


def test_lockstep_turns_priorities_off_and_realtime_keeps_them(monkeypatch):
    lockstep, realtime = mode_overrides("lockstep"), mode_overrides("realtime")
    assert all(values["realtime_priority"] == 0 for values in lockstep.values())
    assert all("realtime_priority" not in values for values in realtime.values())  # config's
    # Sim time where it is used; the wrench publisher (sequence stamps, steady timers) takes no /clock.
    assert [lockstep[node]["use_sim_time"] for node in ("wrench_publisher", "torque_estimator", "qp_controller")] == [
        False, True, True]
    assert lockstep["wrench_publisher"]["stamp_mode"] == "sequence"
    # The first wrench waits for the estimator in lockstep (its start gate), not in realtime.
    assert lockstep["wrench_publisher"]["min_subscribers"] == 1 and realtime["wrench_publisher"]["min_subscribers"] == 0
    assert mode_overrides("lockstep", ("wrench_publisher", "gen3_driver"))["wrench_publisher"]["min_subscribers"] == 0
    monkeypatch.delenv("FASTDDS_BUILTIN_TRANSPORTS", raising=False)
    shm, default = (transport_environment(os.environ, "shm", "localhost"),
                    transport_environment(os.environ, "auto", "localhost"))
    assert shm["FASTDDS_BUILTIN_TRANSPORTS"] == "SHM" and shm["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert "FASTDDS_BUILTIN_TRANSPORTS" not in default


@pytest.mark.stress
@pytest.mark.timeout(120)
def test_realtime_graph_commands_the_arm_and_stops_cleanly_on_sigint(spawn, rclpy_context, tmp_path):
    proc = spawn(bringup("--mode", "realtime", *torque_mode(tmp_path)))
    got = _commands(rclpy_context, proc, 200)
    assert len(got) >= 200, proc.stdout.read() if proc.poll() is not None else "too few commands"
    assert all(len(m.effort) == 7 for m in got)
    nodes = _node_pids(proc.pid)
    assert len(nodes) == 4
    assert [os.getpriority(os.PRIO_PROCESS, pid) for pid in nodes] == [os.getpriority(os.PRIO_PROCESS, 0)] * 4
    os.killpg(proc.pid, signal.SIGINT)
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, out
    assert "bringup: stopped" in out, out
    assert "Traceback" not in out, out[max(out.find("Traceback") - 300, 0):][:4000]
    assert not any(os.path.exists(f"/proc/{pid}") for pid in nodes)


def _graph_up(spawn, tmp_path, *args: str, **kwargs):
    """bringup ``args`` with its output in ``tmp_path/bringup.log``, once its graph is up: (proc, log)."""
    log = tmp_path / "bringup.log"
    with open(log, "w") as out:
        proc = spawn(bringup(*args), stdout=out, **kwargs)
    _wait_for_graph_up(proc, log)
    return proc, log


def _wait_for_graph_up(proc, log, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while "graph up" not in log.read_text():  # supervising (before, a death is "did not come up")
        assert time.monotonic() < deadline and proc.poll() is None, log.read_text()
        time.sleep(0.1)


@pytest.mark.stress
@pytest.mark.timeout(120)
def test_shared_memory_graph_comes_up_from_a_shell_without_a_discovery_range(spawn, tmp_path):
    # A plain shell has no ROS_AUTOMATIC_DISCOVERY_RANGE: SHM-only participants then never found
    # each other under the default SUBNET range. The domain id alone keeps this run apart.
    env = ros_environment()
    env.pop("ROS_AUTOMATIC_DISCOVERY_RANGE")
    proc, log = _graph_up(spawn, tmp_path, "--mode", "realtime", "--ready-timeout", "30", env=env)
    os.killpg(proc.pid, signal.SIGINT)
    assert proc.wait(timeout=30) == 0, log.read_text()


@pytest.mark.timeout(120)
def test_lockstep_nodes_yield_to_processes_at_normal_priority(spawn, tmp_path):
    proc, log = _graph_up(spawn, tmp_path, "--mode", "lockstep")
    nodes = _node_pids(proc.pid)
    assert len(nodes) == 4
    # niceness 5 above this process's: a recorder next to the graph keeps up (see bringup)
    assert [os.getpriority(os.PRIO_PROCESS, pid) for pid in nodes] == [os.getpriority(os.PRIO_PROCESS, 0) + 5] * 4
    os.killpg(proc.pid, signal.SIGINT)
    assert proc.wait(timeout=30) == 0, log.read_text()


def _node_pids(bringup_pid: int, name: str = "") -> list[int]:
    """bringup's node processes (of ``name``): not a short-lived helper a node may run, such as
    the ``ldconfig`` of ctypes' library lookup."""
    pids = []
    for pid in descendants(bringup_pid):
        try:
            if f"kinova_safe_compliance.nodes.{name}".encode() in open(f"/proc/{pid}/cmdline", "rb").read():
                pids.append(pid)
        except OSError:  # it ended meanwhile
            pass
    return pids


def _node_pid(bringup_pid: int, name: str) -> int:
    (pid,) = _node_pids(bringup_pid, name)
    return pid


def _graph_status(rclpy_context, predicate, timeout: float = 30.0):
    """The first ``bringup: graph`` status on /diagnostics for which ``predicate`` holds, or None."""
    from diagnostic_msgs.msg import DiagnosticArray

    node = rclpy.create_node("graph_status_probe", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    found = []

    def take(msg):
        found.extend(s for s in msg.status if s.name == "bringup: graph" and predicate(s))

    node.create_subscription(DiagnosticArray, "/diagnostics", take, qos_for("/diagnostics"))
    try:
        deadline = time.monotonic() + timeout
        while not found and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
    finally:
        node.destroy_node()
    return found[0] if found else None


@pytest.mark.stress
@pytest.mark.timeout(120)
def test_a_node_that_dies_is_named_and_the_driver_holds_on(spawn, tmp_path, rclpy_context):
    proc, log = _graph_up(spawn, tmp_path, "--mode", "realtime", *torque_mode(tmp_path))
    os.kill(_node_pid(proc.pid, "torque_estimator"), signal.SIGKILL)
    status = _graph_status(rclpy_context, lambda s: s.level == b"\x02")
    assert status is not None, log.read_text()
    values = {kv.key: kv.value for kv in status.values}
    assert values["torque_estimator process"] == "exited (-9)" and values["gen3_driver process"] == "running"
    assert "torque_estimator: exited with code -9" in status.message
    assert proc.poll() is None, log.read_text()
    assert "node torque_estimator exited with code -9; the rest of the graph runs on" in log.read_text()
    assert len(_commands(rclpy_context, proc, 100)) == 100  # the controller still commands the driver


@pytest.mark.stress
@pytest.mark.timeout(120)
def test_restart_brings_a_dead_node_back(spawn, tmp_path, rclpy_context):
    proc, log = _graph_up(spawn, tmp_path, "--mode", "realtime", "--restart", *torque_mode(tmp_path))
    assert len(_commands(rclpy_context, proc, 100)) == 100, log.read_text()
    first = _node_pid(proc.pid, "qp_controller")
    os.kill(first, signal.SIGKILL)
    status = _graph_status(rclpy_context, lambda s: {kv.key: kv.value for kv in s.values}.get(
        "qp_controller restarts") == "1" and {kv.key: kv.value for kv in s.values}.get("qp_controller level") != "STALE")
    assert status is not None, log.read_text()
    assert "node qp_controller exited with code -9; restarted it (1 of 3)" in log.read_text()
    assert _node_pid(proc.pid, "qp_controller") != first
    # The silent stream tripped the driver's watchdog (Kortex); as a user would, clear and start again.
    assert "WATCHDOG_TRIGGERED" in log.read_text()
    assert _call(rclpy_context, "/gen3_driver/clear_faults").success
    assert _call(rclpy_context, "/gen3_driver/start_torque_mode").success
    assert len(_commands(rclpy_context, proc, 100)) == 100, log.read_text()  # the new controller commands


@pytest.mark.timeout(120)
def test_in_lockstep_a_node_that_dies_stops_the_graph(spawn, tmp_path):
    proc, log = _graph_up(spawn, tmp_path, "--mode", "lockstep")
    nodes = _node_pids(proc.pid)
    os.kill(_node_pid(proc.pid, "torque_estimator"), signal.SIGKILL)
    proc.wait(timeout=30)
    assert proc.returncode != 0
    assert "node torque_estimator exited with code -9; stopping the graph" in log.read_text()
    assert not any(os.path.exists(f"/proc/{pid}") for pid in nodes)


@pytest.mark.stress
@pytest.mark.timeout(120)
def test_composed_graph_runs_in_one_process_and_ends_with_its_duration(spawn, rclpy_context, tmp_path):
    proc = spawn(bringup("--mode", "realtime", "--composed", "--duration", "8", *torque_mode(tmp_path)))
    got = _commands(rclpy_context, proc, 200)
    assert len(got) >= 200, proc.stdout.read() if proc.poll() is not None else "too few commands"
    assert descendants(proc.pid) == []  # no node processes: all four in bringup's
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, out
    assert "composed graph up" in out and "Traceback" not in out


@pytest.mark.timeout(120)
def test_composed_lockstep_graph_runs_a_scenario_to_its_end_with_nothing_rejected(spawn, tmp_path):
    """In one process the 1 kHz topics go in-process; in lockstep a command makes the next state at
    once, so each subscription must still get its messages in order (the estimator refuses a state
    stamped before the previous one, the controller and the driver count late ones)."""
    scenario = tmp_path / "scenario.yaml"
    scenario.write_text("- {t: 0.0, action: attach_payload, mass: 1.25}\n- {t: 0.2, action: start_torque_mode}\n"
                        "- {t: 1.0, action: end}\n")
    proc = spawn(bringup("--mode", "lockstep", "--composed", "-p", f"gen3_driver:scenario_file:={scenario}"))
    out, _ = proc.communicate(timeout=90)
    assert proc.returncode == 0, out
    assert "scenario ended at t = 1.000 s" in out, out
    assert "rejected" not in out and "Traceback" not in out, out


class _FakeGraph:
    """Nodes that 'start' instantly; the driver is gone (code ``driver_code``) once started."""

    def __init__(self, driver_code):
        self.procs, self.driver_code = {}, driver_code

    def start(self, name, files):
        self.procs[name] = files

    def dead(self):
        return ("gen3_driver", self.driver_code) if "gen3_driver" in self.procs else None


@pytest.mark.parametrize("code, why", [(0, None), (3, "gen3_driver exited with code 3")])
def test_a_scenario_that_ends_before_the_probe_sees_the_driver_is_a_finished_run(monkeypatch, code, why):
    from kinova_safe_compliance.tools import bringup as module

    # the probe never sees the driver: it is dead before discovery (a 0.5 s lockstep scenario)
    monkeypatch.setattr(module, "wait_for_nodes", lambda names, timeout_s, dead: dead() is None)
    files = {name: [] for name in ("wrench_publisher", "torque_estimator", "qp_controller", "gen3_driver")}
    assert module._start_graph(_FakeGraph(code), files, 1.0) == why
