"""Settings merging, config/experiments.yaml itself, the trial's command lines, process cleanup."""

import dataclasses
import re
import socket
import sys
import time
from pathlib import Path

import pytest
import yaml

from kinova_safe_compliance.experiments.processes import (FREE_PORT_RANGE, ManagedProcess, RosEnvironment, descendants,
                                                          free_udp_port)
from kinova_safe_compliance.experiments.registry import EXPERIMENTS, load_experiment
from kinova_safe_compliance.experiments.settings import SettingsError, load_settings, merge
from kinova_safe_compliance.experiments.trial import Trial, TrialError, TrialRunner, format_parameter
from kinova_safe_compliance.resources import config_path

DEFAULTS = {"run": {"retries": 1}, "table1": {"trials": 74, "window_s": 1.0, "controller": {"a": 1}}}


def test_merge_replaces_values_and_merges_mappings():
    out = merge(DEFAULTS, {"table1": {"window_s": 0.5, "controller": {"b": 2}}})
    assert out["table1"] == {"trials": 74, "window_s": 0.5, "controller": {"a": 1, "b": 2}}
    assert DEFAULTS["table1"]["window_s"] == 1.0  # the defaults are not modified


def test_an_unknown_key_is_an_error_naming_the_valid_ones():
    with pytest.raises(SettingsError, match=r"unknown setting 'table1.windows'; valid here: trials, window_s, controller"):
        merge(DEFAULTS, {"table1": {"windows": 0.5}})
    with pytest.raises(SettingsError, match="'table1.controller' must be a mapping"):
        merge(DEFAULTS, {"table1": {"controller": 3}})


def test_load_settings_applies_file_and_trials(tmp_path):
    user = tmp_path / "small.yaml"
    user.write_text("table1:\n  window_s: 0.2\nrun:\n  retries: 0\n")
    settings, run = load_settings("table1", user, trials=2)
    assert settings["trials"] == 2 and settings["window_s"] == 0.2 and run["retries"] == 0
    with pytest.raises(SettingsError, match="experiment 'fig2' has no trials to set"):
        load_settings("fig2", trials=3)
    with pytest.raises(SettingsError, match="no settings for experiment 'table9'"):
        load_settings("table9")
    with pytest.raises(SettingsError, match="trials must be an integer >= 1"):
        load_settings("table1", trials=0)


def test_every_registered_experiment_has_settings_and_a_run_function():
    defaults = yaml.safe_load(config_path("experiments.yaml").read_text())
    for name in EXPERIMENTS:
        assert name in defaults
        module = load_experiment(name)
        assert callable(module.run) and module.DESCRIPTION
    with pytest.raises(KeyError, match="unknown experiment 'x'; experiments: table1, fig2"):
        load_experiment("x")


def test_every_value_of_experiments_yaml_carries_its_unit():
    # A leaf line "key: value  # [unit] why"; mapping headers ("key:" alone) need no unit.
    for number, line in enumerate(config_path("experiments.yaml").read_text().splitlines(), 1):
        code = line.split("#", 1)[0]
        if not code.strip() or re.fullmatch(r"\s*[\w.]+:\s*", code):
            continue
        assert re.search(r"#\s*\[[^\]]+\]", line), f"line {number} has no [unit] comment: {line!r}"


@pytest.mark.parametrize("value, text", [
    ([0, 0.5, -1], "[0.0, 0.5, -1.0]"),  # ROS refuses a double array with an int in it
    (True, "true"), (10.0, "10.0"), (3, "3"), ("/tmp/a b.yaml", "/tmp/a b.yaml"), ([], "[]"),
])
def test_parameters_are_written_as_ros_parses_them(value, text):
    assert format_parameter(value) == text
    assert yaml.safe_load(text) == (value if not isinstance(value, list) else [float(x) for x in value])


def test_a_trial_must_end_and_the_runner_adds_ports_and_the_recorder_gate(tmp_path):
    with pytest.raises(TrialError, match="must end with an 'end' action"):
        Trial("t", ({"t": 0.0, "action": "start_torque_mode"},), {}, ())
    trial = Trial("t", ({"t": 0.0, "action": "attach_payload", "mass": 1.0}, {"t": 0.5, "action": "end"}),
                  {"gen3_driver": {"seed": 4}, "qp_controller": {"tasks.ee_pose.gamma": 1.0}}, ("/gen3/joint_states",))
    runner = TrialRunner(RosEnvironment(42))
    params = runner._parameters(trial, tmp_path / "scenario.yaml")
    port = params["gen3_driver"]["ft_box.port"]
    assert params["wrench_publisher"]["sensor_port"] == port and 0 < port < 65536
    assert params["gen3_driver"]["lockstep_min_subscribers"] == 3 and params["gen3_driver"]["seed"] == 4
    assert params["wrench_publisher"]["min_subscribers"] == 1  # the estimator: the wrench is not recorded
    assert params["gen3_driver"]["lockstep_recorder_lag_s"] == 0.05  # the joint states are recorded: paced
    unrecorded = dataclasses.replace(trial, topics=("/ft_sensor/wrench",))
    assert runner._parameters(unrecorded, tmp_path / "scenario.yaml")["gen3_driver"]["lockstep_recorder_lag_s"] == 0.0
    recorded = dataclasses.replace(trial, topics=("/gen3/joint_states", "/ft_sensor/wrench"))
    assert runner._parameters(recorded, tmp_path / "scenario.yaml")["wrench_publisher"]["min_subscribers"] == 2
    args = runner._bringup_args(params)
    assert args[1:5] == ["-m", "kinova_safe_compliance.tools.bringup", "--mode", "lockstep"]
    assert "qp_controller:tasks.ee_pose.gamma:=1.0" in args
    assert trial.parameters == {"gen3_driver": {"seed": 4}, "qp_controller": {"tasks.ee_pose.gamma": 1.0}}


def test_ros_environment_isolates_the_run():
    env = RosEnvironment(17).variables({"ROS_LOCALHOST_ONLY": "1", "PATH": "/bin"})
    assert env["ROS_DOMAIN_ID"] == "17" and env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert "ROS_LOCALHOST_ONLY" not in env and env["PATH"] == "/bin"
    with pytest.raises(ValueError, match="0..232"):
        RosEnvironment(300)



def test_a_free_udp_port_is_outside_the_ephemeral_range_and_skips_bound_ones():
    low = int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    ports = {free_udp_port() for _ in range(20)}
    assert all(port in FREE_PORT_RANGE and port < low and port < 7000 for port in ports), ports
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", FREE_PORT_RANGE.start))
        assert free_udp_port(rng=_Picks(FREE_PORT_RANGE.start, FREE_PORT_RANGE.start + 1)) == FREE_PORT_RANGE.start + 1


class _Picks:
    """A random source that picks the given ports in turn."""

    def __init__(self, *ports: int):
        self._ports = iter(ports)

    def randrange(self, start: int, stop: int) -> int:
        return next(self._ports)


STUBBORN = """
import signal, subprocess, sys, time
signal.signal(signal.SIGINT, signal.SIG_IGN)
child = subprocess.Popen([sys.executable, "-c", "import signal, time; signal.signal(signal.SIGINT, signal.SIG_IGN); time.sleep(60)"],
                         start_new_session=True)
print("child", child.pid, flush=True)
time.sleep(60)
"""


@pytest.mark.integration  # starts a process
def test_stop_escalates_and_takes_the_detached_children_along(tmp_path):
    proc = ManagedProcess([sys.executable, "-c", STUBBORN], tmp_path / "log", {})
    assert proc.wait_for_output("child", 10.0)
    child = int(proc.log_text().split()[1])
    assert descendants(proc.pid) == [child]
    start = time.monotonic()
    assert proc.stop(grace_s=0.5) == -9
    assert time.monotonic() - start < 5.0
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and _alive(child):
        time.sleep(0.05)
    assert not _alive(child)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[-1].split()[0] != "Z"
    except OSError:
        return False
