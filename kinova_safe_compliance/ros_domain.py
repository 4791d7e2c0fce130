"""A ROS domain on this host: its RTPS ports, and whether some participant uses it (no ROS import).

Fast DDS gives domain d the ports 7400 + 250 d + offset (its multicast and unicast ports; the
shared-memory transport names its port files after the same numbers). A domain is in use when a
UDP socket is bound to one of its ports or a process has mapped one of its port files: what
:func:`~kinova_safe_compliance.experiments.processes.default_domain_id` checks before it picks
a domain for a run, and what ``bag_record`` reads before it removes unused port files.
"""

from __future__ import annotations

import re
from pathlib import Path

__all__ = ["PARTICIPANT_PORTS_START", "PORT_PREFIX", "domain_in_use", "domain_port_range", "mapped_ports"]

PORT_PREFIX = "fastrtps_port"  # Fast DDS 2.x: the segment of port N is /dev/shm/fastrtps_port<N>
#: Each Fast DDS participant also binds one UDP port from here up (7000, 7001, ...), whatever its
#: domain (seen with ss on a graph of four nodes and a probe: 7000-7004).
PARTICIPANT_PORTS_START = 7000


def domain_port_range(domain_id: int) -> range:
    """The RTPS ports of ``domain_id`` (7400 + 250 d + offset: its multicast and unicast ports)."""
    base = 7400 + 250 * domain_id
    return range(base, base + 250)


def mapped_ports(proc_dir: Path) -> set[str]:
    """Names of the port files some process has mapped (the processes whose maps can be read)."""
    names: set[str] = set()
    for maps in proc_dir.glob("[0-9]*/maps"):
        try:
            text = maps.read_text()
        except OSError:  # gone, or not ours to read
            continue
        # A "(deleted)" mapping is of an earlier file of that name, not of the one there now.
        names.update(re.findall(rf"/({PORT_PREFIX}\d+)$", text, re.MULTILINE))
    return names


def _bound_udp_ports(proc_dir: Path) -> set[int]:
    """Local UDP ports some socket of this network namespace is bound to (IPv4 and IPv6)."""
    ports: set[int] = set()
    for table in ("net/udp", "net/udp6"):
        try:
            lines = (proc_dir / table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) > 1:
                ports.add(int(fields[1].rsplit(":", 1)[1], 16))
    return ports


def domain_in_use(domain_id: int, proc_dir: Path = Path("/proc")) -> bool:
    """Whether some participant on this host uses ``domain_id``: a UDP socket bound to one of its
    ports, or a shared-memory port file of it that a process has mapped (a participant on
    shared memory only binds no UDP port)."""
    ports = domain_port_range(domain_id)
    if any(port in ports for port in _bound_udp_ports(proc_dir)):
        return True
    return any(int(name[len(PORT_PREFIX):]) in ports for name in mapped_ports(proc_dir))
