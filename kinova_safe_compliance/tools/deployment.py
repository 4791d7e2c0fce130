"""A deployment: which of the graph's nodes run on which host, and how the hosts find each other
(no ROS import; ``bringup --deployment`` applies it, ``bench --deployment`` and the test bed read it).

A deployment file (``config/deployments/*.yaml``)::

    deployment:
      transport: udp            # udp: UDPv4 only | shm: shared memory only (one host) | auto: both
      discovery: subnet         # localhost | subnet (multicast) | static_peers (unicast to the others)
      ft_box: robot             # the host the F/T box answers on (its address is the box's)
      hosts:
        robot:   {address: 10.77.0.1, nodes: [gen3_driver]}
        control: {address: 10.77.0.2, nodes: [wrench_publisher, torque_estimator, qp_controller]}

Every node runs on exactly one host. A host with no node is a box of its own (a real Net F/T).
:meth:`Deployment.plan` turns the file into what one host's bringup does: its nodes, the
environment of their processes (transport and discovery), and the parameters that carry the
addresses (the wrench publisher reads the box's address; the simulated box binds it, on the
driver's host, or, with ``ft_box_netns``, in the namespace that emulates a box of its own).
"""

from __future__ import annotations

import dataclasses
import ipaddress
from collections.abc import Mapping, Sequence
from pathlib import Path

import yaml

from kinova_safe_compliance.errors import KinovaSafeComplianceError
from kinova_safe_compliance.timing_modes import NODES

__all__ = ["DISCOVERIES", "TRANSPORTS", "Deployment", "DeploymentError", "HostPlan", "load_deployment",
           "transport_environment"]

TRANSPORTS = ("shm", "udp", "auto")
DISCOVERIES = ("localhost", "subnet", "static_peers")


class DeploymentError(KinovaSafeComplianceError):
    """A deployment file or a choice of host that cannot be run, with the reason."""


def transport_environment(env: Mapping[str, str], transport: str, discovery: str,
                          static_peers: Sequence[str] = ()) -> dict[str, str]:
    """``env`` with Fast DDS's transports and ROS 2's discovery range set.

    * ``shm``: ``FASTDDS_BUILTIN_TRANSPORTS=SHM``; a participant without UDP has no multicast, so
      only ``localhost`` discovery finds its peers (under SUBNET the nodes never met).
    * ``udp``: ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4``: no shared memory even between the nodes of
      one host (see docs/deployment.md for why).
    * ``auto``: Fast DDS's default, UDPv4 and shared memory (used between processes of one host).
    * ``static_peers``: ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and ``ROS_STATIC_PEERS``, the
      other hosts' addresses: discovery by unicast, for networks without multicast.
    """
    if transport not in TRANSPORTS:
        raise DeploymentError(f"transport must be one of {TRANSPORTS}, got {transport!r}")
    if discovery not in DISCOVERIES:
        raise DeploymentError(f"discovery must be one of {DISCOVERIES}, got {discovery!r}")
    if transport == "shm" and discovery != "localhost":
        raise DeploymentError(f"transport shm reaches only this host: discovery must be localhost, got {discovery!r}")
    if discovery == "static_peers" and not static_peers:
        raise DeploymentError("discovery static_peers needs the other hosts' addresses")
    env = dict(env)
    for name in ("FASTDDS_BUILTIN_TRANSPORTS", "ROS_STATIC_PEERS", "ROS_LOCALHOST_ONLY"):
        env.pop(name, None)  # ROS_LOCALHOST_ONLY is deprecated in Jazzy; the range replaces it
    if transport != "auto":
        env["FASTDDS_BUILTIN_TRANSPORTS"] = {"shm": "SHM", "udp": "UDPv4"}[transport]
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "SUBNET" if discovery == "subnet" else "LOCALHOST"
    if discovery == "static_peers":
        env["ROS_STATIC_PEERS"] = ";".join(static_peers)
    return env


@dataclasses.dataclass(frozen=True)
class HostPlan:
    """What bringup runs on one host of a deployment."""

    host: str
    nodes: tuple[str, ...]  # what this host runs
    graph: tuple[str, ...]  # what the whole graph runs, on every host (the lockstep gates count them)
    transport: str
    discovery: str
    static_peers: tuple[str, ...]
    parameters: dict[str, dict]  # node → {parameter: value}, on top of the mode's overrides
    notes: tuple[str, ...]  # lines bringup prints (what is not simulated here, and why)

    def environment(self, env: Mapping[str, str]) -> dict[str, str]:
        return transport_environment(env, self.transport, self.discovery, self.static_peers)


@dataclasses.dataclass(frozen=True)
class Deployment:
    """A validated deployment file (see the module docstring)."""

    hosts: dict[str, dict]  # host → {"address": str, "nodes": tuple}
    transport: str = "udp"
    discovery: str = "subnet"
    ft_box: str = ""
    source: str = "<memory>"

    def __post_init__(self):
        where = f"deployment {self.source}"
        if not self.hosts:
            raise DeploymentError(f"{where}: no hosts")
        placed: dict[str, str] = {}
        for host, spec in self.hosts.items():
            try:
                ipaddress.IPv4Address(spec["address"])
            except (KeyError, ValueError):
                raise DeploymentError(f"{where}: host {host!r} needs an IPv4 address, got {spec.get('address')!r}") \
                    from None
            for node in spec["nodes"]:
                if node not in NODES:
                    raise DeploymentError(f"{where}: host {host!r} names node {node!r}; nodes: {', '.join(NODES)}")
                if node in placed:
                    raise DeploymentError(f"{where}: node {node} is on both {placed[node]!r} and {host!r}")
                placed[node] = host
        missing = [node for node in NODES if node not in placed]
        if missing:
            raise DeploymentError(f"{where}: no host runs {', '.join(missing)}")
        if self.ft_box not in self.hosts:
            raise DeploymentError(f"{where}: ft_box names {self.ft_box!r}, not one of the hosts {list(self.hosts)}")
        addresses = [spec["address"] for spec in self.hosts.values()]
        if len(set(addresses)) != len(addresses):
            raise DeploymentError(f"{where}: two hosts share an address ({addresses})")
        if len(self.hosts) > 1 and (self.transport == "shm" or self.discovery == "localhost"):
            raise DeploymentError(f"{where}: {len(self.hosts)} hosts cannot meet over transport {self.transport!r} "
                                  f"with discovery {self.discovery!r}; use udp or auto, and subnet or static_peers")
        transport_environment({}, self.transport, self.discovery, ["0.0.0.0"])  # the same checks as a run's

    def host_of(self, node: str) -> str:
        return next(host for host, spec in self.hosts.items() if node in spec["nodes"])

    def address(self, host: str) -> str:
        return self.hosts[host]["address"]

    def find_host(self, local_addresses: Sequence[str]) -> str:
        """The host whose address is one of this machine's (``bringup`` without ``--host``)."""
        found = [host for host, spec in self.hosts.items() if spec["address"] in local_addresses]
        if len(found) != 1:
            raise DeploymentError(f"deployment {self.source}: this machine's addresses {sorted(local_addresses)} "
                                  f"match {found or 'no host'} of {list(self.hosts)}; name it with --host")
        return found[0]

    def plan(self, host: str, *, transport: str | None = None, discovery: str | None = None,
             ft_address: str | None = None, ft_box_netns: str = "") -> HostPlan:
        """What ``host``'s bringup runs; ``transport``, ``discovery`` and ``ft_address`` override the file's.

        The simulated box is the driver's: it binds the box host's address on the driver's host; on
        another host, only in the namespace ``ft_box_netns`` (the test bed's emulation of a box of
        its own). Without it, or with ``ft_address`` (a real box), the driver serves no box, and
        does not wait in lockstep for a client of one.
        """
        if host not in self.hosts:
            raise DeploymentError(f"deployment {self.source}: no host {host!r}; hosts: {list(self.hosts)}")
        nodes = tuple(node for node in NODES if node in self.hosts[host]["nodes"])
        box_address = ft_address or self.address(self.ft_box)
        parameters: dict[str, dict] = {"wrench_publisher": {"sensor_address": box_address}} \
            if "wrench_publisher" in nodes else {}
        notes = []
        if "gen3_driver" in nodes:
            driver_host = host
            simulated = ft_address is None and (self.ft_box == driver_host or ft_box_netns)
            if simulated:
                box = {"ft_box.address": box_address, "ft_box.network_namespace": ft_box_netns}
            else:
                box = {"ft_box.enabled": False, "lockstep_wait_for_ft_client": False}
                notes.append(f"the F/T box at {box_address} is not simulated here "
                             + ("(a real box)" if ft_address else f"(host {self.ft_box!r} has no namespace given: "
                                                                     "--ft-box-netns)"))
            parameters["gen3_driver"] = box
        peers = tuple(spec["address"] for name, spec in self.hosts.items() if name != host and spec["nodes"])
        return HostPlan(host, nodes, NODES, transport or self.transport, discovery or self.discovery, peers, parameters,
                        tuple(notes))


def load_deployment(path: Path) -> Deployment:
    """The deployment in ``path``.

    Raises:
        DeploymentError: the file is missing, not YAML, or not a deployment that can run.
    """
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as error:
        raise DeploymentError(f"cannot read deployment {path}: {error}") from None
    body = data.get("deployment") if isinstance(data, dict) else None
    if not isinstance(body, dict) or not isinstance(body.get("hosts"), dict):
        raise DeploymentError(f"deployment {path}: expected a 'deployment:' mapping with 'hosts:'")
    unknown = set(body) - {"transport", "discovery", "ft_box", "hosts"}
    if unknown:
        raise DeploymentError(f"deployment {path}: unknown keys {sorted(unknown)}")
    hosts = {}
    for host, spec in body["hosts"].items():
        if not isinstance(spec, dict) or set(spec) - {"address", "nodes"}:
            raise DeploymentError(f"deployment {path}: host {host!r} takes 'address' and 'nodes', got {spec!r}")
        nodes = spec.get("nodes") or []
        if not isinstance(nodes, list):
            raise DeploymentError(f"deployment {path}: host {host!r}: nodes must be a list, got {nodes!r}")
        hosts[str(host)] = {"address": str(spec.get("address", "")), "nodes": tuple(nodes)}
    return Deployment(hosts, transport=body.get("transport", "udp"), discovery=body.get("discovery", "subnet"),
                      ft_box=body.get("ft_box", ""), source=str(path))
