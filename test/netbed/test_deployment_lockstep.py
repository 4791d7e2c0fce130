"""A lockstep run is the same run wherever its nodes are: the driver's final state digest of a short
scenario on one host equals that of the graph spread over the test bed's hosts as the shipped
deployments place it (config/deployments/two_hosts.yaml, ft_box_host.yaml: the F/T box answering
on a host of its own, so that its RDT records cross that host's link)."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

from kinova_safe_compliance.experiments.processes import free_udp_port
from kinova_safe_compliance.tools.deployment import load_deployment
from kinova_safe_compliance.tools.netbed import Bed, LinkSpec

from ..conftest import PYTHON, ros_environment

pytestmark = [pytest.mark.integration, pytest.mark.timeout(240)]

ROOT = Path(__file__).resolve().parents[2]
DEPLOYMENTS = ROOT / "config" / "deployments"
LINK = LinkSpec(delay_ms=0.1, jitter_ms=0.02)
RUN_S = 120.0  # [s] bound on one layout's run (about 9 s here)
SCENARIO = """\
- {t: 0.0, action: attach_payload, mass: 1.25}
- {t: 0.1, action: start_torque_mode}
- {t: 1.0, action: end}
"""
DIGEST = re.compile(r"scenario ended at t = 1\.000 s, state digest ([0-9a-f]+)")


def bringup(*args: str) -> list[str]:
    return [PYTHON, "-m", "kinova_safe_compliance.tools.bringup", "--mode", "lockstep", *args]


def environment() -> dict:
    """The session's ROS domain, PYTHONUNBUFFERED=1 and the session's marker (bringup sets the
    transport and discovery range from the deployment)."""
    env = ros_environment()
    assert env["PYTHONUNBUFFERED"] == "1" and env["ROS_DOMAIN_ID"].isdigit()
    return env


def scenario_file(tmp_path: Path) -> Path:
    path = tmp_path / "scenario.yaml"
    path.write_text(SCENARIO)
    return path


def finished(process: subprocess.Popen, log: Path, what: str) -> str:
    """``process``'s log once it exited 0 within :data:`RUN_S` (the test fails otherwise)."""
    try:
        process.wait(timeout=RUN_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f"{what} still running after {RUN_S} s:\n{log.read_text()[-4000:]}")
    text = log.read_text()
    assert process.returncode == 0, f"{what} exited with code {process.returncode}:\n{text[-4000:]}"
    return text


def digest_of(text: str, what: str) -> str:
    found = DIGEST.findall(text)
    assert len(found) == 1, f"{what}: {len(found)} digest lines:\n{text[-4000:]}"
    return found[0]


@pytest.fixture(scope="module")
def one_host_digest(tmp_path_factory) -> str:
    """(a) The whole graph on this host (shared memory, localhost discovery), on a free F/T port."""
    tmp = tmp_path_factory.mktemp("one_host")
    port = free_udp_port()
    log = tmp / "bringup.log"
    with log.open("w") as out:
        process = subprocess.Popen(
            bringup("-p", f"gen3_driver:scenario_file:={scenario_file(tmp)}", "-p", f"gen3_driver:ft_box.port:={port}",
                    "-p", f"wrench_publisher:sensor_port:={port}"),
            stdout=out, stderr=subprocess.STDOUT, env=environment(), start_new_session=True)
    try:
        text = finished(process, log, "the one-host bringup")
    finally:
        if process.poll() is None:
            subprocess.run(["kill", "-INT", f"-{process.pid}"], check=False)
            process.wait(timeout=30)
    assert "bringup: gen3_driver finished its scenario; stopping the graph" in text
    return digest_of(text, "one host")


def spread(bed: Bed, deployment: str, tmp_path: Path, robot_args=(), both_args=()) -> tuple[str, dict]:
    """The graph over ``bed`` as ``deployment`` places it: the robot's log once its bringup ended,
    and the relay's figures (before the control side is ended by the bed's teardown)."""
    path = DEPLOYMENTS / deployment
    placed = load_deployment(path)
    assert {host: placed.address(host) for host in placed.hosts} == bed.addresses  # 10.77.0.1, .2 (, .3)
    logs, processes = {}, {}
    for host, extra in (("control", ()), ("robot", ("-p", f"gen3_driver:scenario_file:={scenario_file(tmp_path)}",
                                                     *robot_args))):
        logs[host] = tmp_path / f"{host}.log"
        with logs[host].open("w") as out:
            processes[host] = bed.run(host, bringup("--deployment", str(path), "--host", host, *both_args, *extra),
                                      stdout=out, stderr=subprocess.STDOUT, env=environment())
    text = finished(processes["robot"], logs["robot"], f"the robot's bringup ({deployment})")
    stats = bed.stats()
    # Not the control side's "graph up": its readiness probe may see its own nodes only after the
    # run (under load, once after the robot's bringup had ended); the run itself does not wait for it.
    assert "bringup: graph up (gen3_driver) in lockstep mode" in text
    assert "records from " in logs["control"].read_text()  # the wrench publisher got the box's stream
    return text, stats


@pytest.mark.parametrize("discovery", ["subnet", "static_peers"])
def test_two_hosts_run_gives_the_one_host_state_digest(bed_allowed, one_host_digest, tmp_path, discovery):
    """Multicast discovery (the file's) and unicast to the other host (``ROS_STATIC_PEERS``, for
    networks that drop multicast) find the same graph."""
    with Bed(["robot", "control"], LINK) as bed:
        assert bed.addresses == {"robot": "10.77.0.1", "control": "10.77.0.2"}
        text, stats = spread(bed, "two_hosts.yaml", tmp_path, both_args=("--discovery", discovery))
    assert digest_of(text, "two hosts") == one_host_digest
    assert stats["links"]["robot>control"]["frames"] > 500  # the records and the states crossed the link
    assert bed.residue() == []


def test_ft_box_host_run_gives_the_one_host_state_digest_over_the_box_link(bed_allowed, one_host_digest, tmp_path):
    with Bed(["robot", "control", "ftbox"], LINK) as bed:
        assert bed.addresses == {"robot": "10.77.0.1", "control": "10.77.0.2", "ftbox": "10.77.0.3"}
        text, stats = spread(bed, "ft_box_host.yaml", tmp_path, ("--ft-box-netns", bed.namespaces["ftbox"]))
    assert digest_of(text, "F/T box host") == one_host_digest
    assert stats["links"]["ftbox>control"]["frames"] > 500, stats["links"]  # the box's RDT records, on its link
    assert stats["links"]["control>ftbox"]["frames"] >= 1  # the wrench publisher's start request
    assert bed.residue() == []
