"""Deployments (config/deployments/*.yaml): what each host of a layout runs, with which addresses and
transports, the files that cannot run and why, and bringup's choice of this host's part."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from kinova_safe_compliance.timing_modes import NODES
from kinova_safe_compliance.tools import bringup
from kinova_safe_compliance.tools.deployment import (Deployment, DeploymentError, load_deployment,
                                                    transport_environment)

ROOT = Path(__file__).resolve().parents[2]
DEPLOYMENTS = ROOT / "config" / "deployments"
SHIPPED = ("one_host", "two_hosts", "ft_box_host")
CONTROL = ("wrench_publisher", "torque_estimator", "qp_controller")

TWO_HOSTS = """\
deployment:
  transport: {transport}
  discovery: {discovery}
  ft_box: {ft_box}
  hosts:
    robot: {{address: {robot}, nodes: [{robot_nodes}]}}
    control: {{address: {control}, nodes: [{control_nodes}]}}
"""


def two_hosts(tmp_path, **changes) -> Path:
    """A two-host deployment file like the shipped one, with ``changes``."""
    values = {"transport": "udp", "discovery": "subnet", "ft_box": "robot", "robot": "10.77.0.1",
              "control": "10.77.0.2", "robot_nodes": "gen3_driver", "control_nodes": ", ".join(CONTROL)}
    path = tmp_path / "deployment.yaml"
    path.write_text(TWO_HOSTS.format(**{**values, **changes}))
    return path


def refusal(path: Path) -> str:
    with pytest.raises(DeploymentError) as raised:
        load_deployment(path)
    return str(raised.value)


# -- the shipped files ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", SHIPPED)
def test_each_shipped_deployment_loads_and_places_every_node_once(name):
    deployment = load_deployment(DEPLOYMENTS / f"{name}.yaml")
    placed = [node for spec in deployment.hosts.values() for node in spec["nodes"]]
    assert sorted(placed) == sorted(NODES) and len(placed) == 4
    assert {node: deployment.host_of(node) for node in NODES} == {
        "one_host": dict.fromkeys(NODES, "pc"),
        "two_hosts": {**dict.fromkeys(CONTROL, "control"), "gen3_driver": "robot"},
        "ft_box_host": {**dict.fromkeys(CONTROL, "control"), "gen3_driver": "robot"},
    }[name]
    assert deployment.source == str(DEPLOYMENTS / f"{name}.yaml")


def test_one_host_runs_the_whole_graph_on_shared_memory_with_the_box_on_loopback():
    deployment = load_deployment(DEPLOYMENTS / "one_host.yaml")
    plan = deployment.plan("pc")
    assert plan.nodes == NODES and plan.graph == NODES
    assert (plan.transport, plan.discovery, plan.static_peers) == ("shm", "localhost", ())
    assert plan.parameters == {"wrench_publisher": {"sensor_address": "127.0.0.1"},
                               "gen3_driver": {"ft_box.address": "127.0.0.1", "ft_box.network_namespace": ""}}
    assert plan.notes == ()
    assert deployment.find_host(["127.0.0.1", "192.168.1.5"]) == "pc"


def test_two_hosts_gives_each_host_its_nodes_and_the_robots_address_for_the_box():
    deployment = load_deployment(DEPLOYMENTS / "two_hosts.yaml")
    robot, control = deployment.plan("robot"), deployment.plan("control")
    assert robot.nodes == ("gen3_driver",)
    assert control.nodes == CONTROL
    assert robot.graph == control.graph == NODES  # the lockstep gates count the whole graph
    assert control.parameters == {"wrench_publisher": {"sensor_address": "10.77.0.1"}}
    assert robot.parameters == {"gen3_driver": {"ft_box.address": "10.77.0.1", "ft_box.network_namespace": ""}}
    assert [(p.transport, p.discovery) for p in (robot, control)] == [("udp", "subnet")] * 2
    assert robot.static_peers == ("10.77.0.2",) and control.static_peers == ("10.77.0.1",)
    assert robot.notes == control.notes == ()
    assert deployment.find_host(["127.0.0.1", "10.77.0.2"]) == "control"


def test_find_host_refuses_a_machine_that_is_none_or_two_of_the_hosts():
    deployment = load_deployment(DEPLOYMENTS / "two_hosts.yaml")
    with pytest.raises(DeploymentError, match="match no host of .*name it with --host"):
        deployment.find_host(["127.0.0.1", "192.168.1.5"])
    with pytest.raises(DeploymentError, match=r"match \['robot', 'control'\]"):
        deployment.find_host(["10.77.0.1", "10.77.0.2"])


def test_ft_box_host_serves_the_box_in_the_namespace_given_at_the_box_hosts_address():
    deployment = load_deployment(DEPLOYMENTS / "ft_box_host.yaml")
    robot = deployment.plan("robot", ft_box_netns="x")
    assert robot.nodes == ("gen3_driver",)
    assert robot.parameters == {"gen3_driver": {"ft_box.address": "10.77.0.3", "ft_box.network_namespace": "x"}}
    assert robot.notes == ()
    assert deployment.plan("control").parameters == {"wrench_publisher": {"sensor_address": "10.77.0.3"}}
    assert deployment.plan("ftbox").nodes == ()  # a box of its own: no node
    assert robot.static_peers == ("10.77.0.2",)  # the box speaks RDT, not DDS: no peer


def test_ft_box_host_without_a_namespace_serves_no_box_and_does_not_wait_for_its_client():
    plan = load_deployment(DEPLOYMENTS / "ft_box_host.yaml").plan("robot")
    assert plan.parameters == {"gen3_driver": {"ft_box.enabled": False, "lockstep_wait_for_ft_client": False}}
    (note,) = plan.notes
    assert "10.77.0.3 is not simulated here" in note and "'ftbox'" in note and "--ft-box-netns" in note


@pytest.mark.parametrize("name, host", [("two_hosts", "robot"), ("ft_box_host", "robot"), ("one_host", "pc")])
def test_a_real_box_address_overrides_the_files_and_the_driver_serves_none(name, host):
    deployment = load_deployment(DEPLOYMENTS / f"{name}.yaml")
    plan = deployment.plan(host, ft_address="192.168.1.9", ft_box_netns="x")
    assert plan.parameters["gen3_driver"] == {"ft_box.enabled": False, "lockstep_wait_for_ft_client": False}
    assert plan.notes == ("the F/T box at 192.168.1.9 is not simulated here (a real box)",)
    reader = deployment.plan(deployment.host_of("wrench_publisher"), ft_address="192.168.1.9")
    assert reader.parameters["wrench_publisher"] == {"sensor_address": "192.168.1.9"}


def test_static_peers_discovery_unicasts_to_the_other_hosts_with_nodes_on_the_localhost_range():
    deployment = load_deployment(DEPLOYMENTS / "ft_box_host.yaml")
    plan = deployment.plan("control", discovery="static_peers", transport="auto")
    assert (plan.transport, plan.discovery) == ("auto", "static_peers")
    assert plan.static_peers == ("10.77.0.1",)
    env = plan.environment({"ROS_DOMAIN_ID": "17", "FASTDDS_BUILTIN_TRANSPORTS": "SHM"})
    assert env["ROS_STATIC_PEERS"] == "10.77.0.1"
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert env["ROS_DOMAIN_ID"] == "17" and "FASTDDS_BUILTIN_TRANSPORTS" not in env


def test_a_host_not_in_the_deployment_is_refused():
    with pytest.raises(DeploymentError, match=r"no host 'arm'; hosts: \['robot', 'control'\]"):
        load_deployment(DEPLOYMENTS / "two_hosts.yaml").plan("arm")


# -- the refusals --------------------------------------------------------------------------------


def test_a_node_on_two_hosts_is_refused(tmp_path):
    path = two_hosts(tmp_path, robot_nodes="gen3_driver, qp_controller")
    assert "node qp_controller is on both 'robot' and 'control'" in refusal(path)


def test_a_node_on_no_host_is_refused(tmp_path):
    path = two_hosts(tmp_path, control_nodes="wrench_publisher, torque_estimator")
    assert refusal(path).endswith("no host runs qp_controller")


def test_an_unknown_node_is_refused(tmp_path):
    path = two_hosts(tmp_path, robot_nodes="gen3_driver, camera")
    assert "host 'robot' names node 'camera'; nodes: wrench_publisher, torque_estimator" in refusal(path)


@pytest.mark.parametrize("address", ["10.77.0.300", "robot.local", "''"])
def test_an_address_that_is_not_ipv4_is_refused(tmp_path, address):
    assert "host 'control' needs an IPv4 address, got" in refusal(two_hosts(tmp_path, control=address))


def test_a_host_without_an_address_is_refused(tmp_path):
    path = tmp_path / "no_address.yaml"
    path.write_text("deployment:\n  ft_box: pc\n  transport: shm\n  discovery: localhost\n"
                    "  hosts:\n    pc: {nodes: [wrench_publisher, torque_estimator, qp_controller, gen3_driver]}\n")
    assert "host 'pc' needs an IPv4 address, got ''" in refusal(path)


def test_two_hosts_on_one_address_are_refused(tmp_path):
    assert "two hosts share an address (['10.77.0.1', '10.77.0.1'])" in refusal(
        two_hosts(tmp_path, control="10.77.0.1"))


@pytest.mark.parametrize("transport, discovery", [("shm", "subnet"), ("udp", "localhost"), ("auto", "localhost")])
def test_two_hosts_cannot_meet_over_shared_memory_or_localhost_discovery(tmp_path, transport, discovery):
    reason = refusal(two_hosts(tmp_path, transport=transport, discovery=discovery))
    assert f"2 hosts cannot meet over transport {transport!r} with discovery {discovery!r}" in reason


def test_shared_memory_with_subnet_discovery_is_refused_on_one_host_too():
    hosts = {"pc": {"address": "127.0.0.1", "nodes": NODES}}
    with pytest.raises(DeploymentError, match="transport shm reaches only this host: discovery must be localhost"):
        Deployment(hosts, transport="shm", discovery="subnet", ft_box="pc")


def test_an_unknown_transport_or_discovery_is_refused(tmp_path):
    assert "transport must be one of ('shm', 'udp', 'auto'), got 'tcp'" in refusal(two_hosts(tmp_path, transport="tcp"))
    assert "discovery must be one of" in refusal(two_hosts(tmp_path, discovery="mdns"))


def test_an_ft_box_that_is_not_a_host_is_refused(tmp_path):
    assert "ft_box names 'ftbox', not one of the hosts ['robot', 'control']" in refusal(
        two_hosts(tmp_path, ft_box="ftbox"))


def test_an_unknown_key_is_refused(tmp_path):
    path = two_hosts(tmp_path)
    path.write_text(path.read_text() + "  qos: best_effort\n")
    assert "unknown keys ['qos']" in refusal(path)


def test_an_unknown_key_of_a_host_is_refused(tmp_path):
    path = two_hosts(tmp_path, control="10.77.0.2, cores: 4")
    assert "host 'control' takes 'address' and 'nodes'" in refusal(path)


@pytest.mark.parametrize("text, reason", [
    ("deployment:\n  hosts: {robot: [\n", "cannot read deployment"),  # not YAML
    ("- robot\n- control\n", "expected a 'deployment:' mapping with 'hosts:'"),
    ("deployment:\n  transport: udp\n", "expected a 'deployment:' mapping with 'hosts:'"),
])
def test_a_file_that_is_not_a_deployment_is_refused(tmp_path, text, reason):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    assert reason in refusal(path)


def test_a_missing_file_is_refused(tmp_path):
    assert f"cannot read deployment {tmp_path / 'none.yaml'}" in refusal(tmp_path / "none.yaml")


def test_static_peers_without_peers_is_refused():
    with pytest.raises(DeploymentError, match="static_peers needs the other hosts' addresses"):
        transport_environment({}, "udp", "static_peers", ())


# -- transport_environment -----------------------------------------------------------------------


STALE = {"ROS_DOMAIN_ID": "42", "FASTDDS_BUILTIN_TRANSPORTS": "LARGE_DATA", "ROS_STATIC_PEERS": "10.0.0.9",
         "ROS_LOCALHOST_ONLY": "1", "ROS_AUTOMATIC_DISCOVERY_RANGE": "OFF"}


@pytest.mark.parametrize("transport, discovery, builtin, scope", [
    ("shm", "localhost", "SHM", "LOCALHOST"),
    ("udp", "subnet", "UDPv4", "SUBNET"),
    ("udp", "localhost", "UDPv4", "LOCALHOST"),
    ("auto", "subnet", None, "SUBNET"),
])
def test_transport_environment_sets_the_transports_and_range_and_drops_stale_settings(
        transport, discovery, builtin, scope):
    env = transport_environment(STALE, transport, discovery)
    assert env.get("FASTDDS_BUILTIN_TRANSPORTS") == builtin
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == scope
    assert "ROS_STATIC_PEERS" not in env and "ROS_LOCALHOST_ONLY" not in env
    assert env["ROS_DOMAIN_ID"] == "42"
    assert STALE["FASTDDS_BUILTIN_TRANSPORTS"] == "LARGE_DATA"  # the caller's mapping is left alone


def test_transport_environment_static_peers_replace_stale_ones():
    env = transport_environment(STALE, "udp", "static_peers", ["10.77.0.1", "10.77.0.3"])
    assert env["ROS_STATIC_PEERS"] == "10.77.0.1;10.77.0.3"
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and env["FASTDDS_BUILTIN_TRANSPORTS"] == "UDPv4"


# -- bringup's choice of this host's part --------------------------------------------------------


def plan_of(*argv: str):
    return bringup.host_plan(bringup.build_parser().parse_args(list(argv)))


def test_bringup_without_a_deployment_runs_the_whole_graph_on_shared_memory():
    plan = plan_of()
    assert plan.nodes == plan.graph == tuple(bringup.GRAPH) == NODES
    assert (plan.transport, plan.discovery, plan.parameters, plan.notes) == ("shm", "localhost", {}, ())
    env = plan.environment({"ROS_LOCALHOST_ONLY": "1"})
    assert env["FASTDDS_BUILTIN_TRANSPORTS"] == "SHM" and env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST"
    assert "ROS_LOCALHOST_ONLY" not in env


def test_bringup_without_a_deployment_takes_a_real_box_and_a_transport():
    plan = plan_of("--ft-address", "192.168.1.9", "--transport", "udp")
    assert (plan.transport, plan.discovery) == ("udp", "localhost")
    assert plan.parameters == {"wrench_publisher": {"sensor_address": "192.168.1.9"},
                               "gen3_driver": {"ft_box.enabled": False, "lockstep_wait_for_ft_client": False}}


def test_bringup_nodes_alone_make_the_graph_and_in_a_deployment_only_this_hosts_part():
    alone = plan_of("--nodes", "gen3_driver", "torque_estimator")
    assert alone.nodes == alone.graph == ("torque_estimator", "gen3_driver")  # in GRAPH's order
    placed = plan_of("--deployment", str(DEPLOYMENTS / "two_hosts.yaml"), "--host", "control",
                     "--nodes", "torque_estimator", "qp_controller")
    assert placed.nodes == ("torque_estimator", "qp_controller")
    assert placed.graph == NODES  # the lockstep gates count the whole graph, on every host


def test_bringup_takes_the_host_and_overrides_of_a_deployment():
    plan = plan_of("--deployment", str(DEPLOYMENTS / "ft_box_host.yaml"), "--host", "robot",
                   "--ft-box-netns", "ksc-ab12cd-ftbox", "--transport", "auto")
    assert plan.nodes == ("gen3_driver",) and (plan.transport, plan.discovery) == ("auto", "subnet")
    assert plan.parameters["gen3_driver"]["ft_box.network_namespace"] == "ksc-ab12cd-ftbox"
    peers = plan_of("--deployment", str(DEPLOYMENTS / "two_hosts.yaml"), "--host", "robot",
                    "--discovery", "static_peers", "--static-peers", "192.168.1.2,192.168.1.3")
    assert peers.static_peers == ("192.168.1.2", "192.168.1.3")
    assert peers.environment({})["ROS_STATIC_PEERS"] == "192.168.1.2;192.168.1.3"


def test_bringup_refuses_a_host_that_runs_no_node():
    with pytest.raises(DeploymentError, match="host 'ftbox' runs none of the nodes"):
        plan_of("--deployment", str(DEPLOYMENTS / "ft_box_host.yaml"), "--host", "ftbox")


def test_bringup_refuses_shared_memory_for_a_host_of_a_subnet_deployment():
    with pytest.raises(DeploymentError, match="transport shm reaches only this host"):
        plan_of("--deployment", str(DEPLOYMENTS / "two_hosts.yaml"), "--host", "robot", "--transport", "shm")


def test_bringup_main_exits_with_the_reason_of_a_bad_deployment(tmp_path):
    path = two_hosts(tmp_path, ft_box="ftbox")
    with pytest.raises(SystemExit) as raised:
        bringup.main(["--deployment", str(path), "--host", "robot", "--mode", "lockstep"])
    message = str(raised.value.code)
    assert message.startswith("bringup: deployment ")
    assert re.search(r"ft_box names 'ftbox', not one of the hosts \['robot', 'control'\]$", message), message


def test_bringup_refuses_nodes_another_host_of_the_deployment_runs():
    with pytest.raises(DeploymentError, match=r"--nodes gen3_driver: host 'control' of .* runs wrench_publisher, "
                                              r"torque_estimator, qp_controller; --nodes can only leave some"):
        plan_of("--deployment", str(DEPLOYMENTS / "two_hosts.yaml"), "--host", "control", "--nodes", "gen3_driver")


def test_bringup_refuses_static_peers_without_that_discovery():
    with pytest.raises(DeploymentError, match=r"--static-peers needs --discovery static_peers \(discovery is subnet\)"):
        plan_of("--deployment", str(DEPLOYMENTS / "two_hosts.yaml"), "--host", "robot", "--static-peers", "10.0.0.2")
