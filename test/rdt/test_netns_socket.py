"""A UDP socket in another network namespace (rdt/netns.py), and the simulated box that answers
there and not in the namespace of the process that made it (``ft_box.network_namespace``)."""

from __future__ import annotations

import os
import secrets
import socket
import subprocess
import sys
import textwrap
import time

import pytest

from kinova_safe_compliance.rdt import SimulatedNetFt
from kinova_safe_compliance.rdt.codec import RdtCommand, encode_request
from kinova_safe_compliance.rdt.netns import NETNS_DIR, udp_socket_in

from ..conftest import ros_environment


def test_no_namespace_is_an_ordinary_socket_of_this_namespace():
    with udp_socket_in("") as sock:
        assert (sock.family, sock.type) == (socket.AF_INET, socket.SOCK_DGRAM)
        assert sock.getsockname() == ("0.0.0.0", 0)  # unbound
        sock.bind(("127.0.0.1", 0))
        assert sock.getsockname()[1] > 0


def test_a_missing_namespace_raises_naming_it():
    name = f"ksc-none-{secrets.token_hex(4)}"
    assert not (NETNS_DIR / name).exists()
    with pytest.raises(OSError, match=f"network namespace '{name}'") as raised:
        udp_socket_in(name)
    assert raised.value.errno == 2  # ENOENT


@pytest.mark.parametrize("name", ["../proc/1/ns/net", "a/b", ".", ".."])
def test_a_name_that_is_not_under_the_netns_directory_is_refused(name):
    with pytest.raises(OSError, match="is not a name under /run/netns"):
        udp_socket_in(name)


def test_a_simulated_box_in_a_missing_namespace_is_not_made():
    with pytest.raises(OSError, match="network namespace 'ksc-none-box'"):
        SimulatedNetFt("127.0.0.1", 0, network_namespace="ksc-none-box")


@pytest.fixture
def namespace():
    """A fresh network namespace with its loopback up; deleted after the test (and checked gone)."""
    if os.geteuid() != 0:
        pytest.skip("network namespaces need root")
    name = f"ksc-t{secrets.token_hex(4)}"
    made = subprocess.run(["ip", "netns", "add", name], capture_output=True, text=True)
    if made.returncode:
        pytest.skip(f"ip netns add failed: {made.stderr.strip()}")
    try:
        subprocess.run(["ip", "-n", name, "link", "set", "lo", "up"], check=True, capture_output=True)
        yield name
    finally:
        subprocess.run(["ip", "netns", "delete", name], capture_output=True)
        listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
        assert name not in listed.split() and not (NETNS_DIR / name).exists(), f"namespace {name} left behind"


#: In the namespace: a start request to the box, the records it gets back (their count on stdout).
CLIENT = textwrap.dedent("""
    import socket, sys, time
    from kinova_safe_compliance.rdt.codec import RdtCommand, encode_request, RECORD_SIZE
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.settimeout(0.2)
    got, deadline = 0, time.monotonic() + 15
    while got < 10 and time.monotonic() < deadline:
        sock.sendto(encode_request(RdtCommand.START_REALTIME, 0), ("127.0.0.1", int(sys.argv[1])))
        try:
            while got < 10:
                data = sock.recv(2048)
                got += len(data) // RECORD_SIZE
        except socket.timeout:
            pass
    print(got, flush=True)
""")


@pytest.mark.integration
@pytest.mark.timeout(60)
def test_a_box_made_in_a_namespace_answers_there_and_not_in_this_one(namespace):
    box = SimulatedNetFt("127.0.0.1", 0, network_namespace=namespace)
    try:
        port = box.address[1]
        assert box.address == ("127.0.0.1", port) and port > 0
        # From this (the root) namespace, 127.0.0.1:<port> is nobody: a request gets no answer.
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as outside:
            outside.settimeout(0.3)
            outside.sendto(encode_request(RdtCommand.START_REALTIME, 0), ("127.0.0.1", port))
            for _ in range(20):
                box.poll()
                box.publish([1.0, 2.0, 3.0, 0.1, 0.2, 0.3])
            with pytest.raises((socket.timeout, ConnectionRefusedError)):
                outside.recv(2048)
        assert box.counters.requests_served == 0 and box.client is None
        # From a process in the namespace, the box answers on that namespace's loopback.
        client = subprocess.Popen(["ip", "netns", "exec", namespace, sys.executable, "-c", CLIENT, str(port)],
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                  env=ros_environment(), start_new_session=True)
        try:
            deadline = time.monotonic() + 30
            while client.poll() is None and time.monotonic() < deadline:
                box.poll()
                box.publish([1.0, 2.0, 3.0, 0.1, 0.2, 0.3])
                time.sleep(0.001)
            out, err = client.communicate(timeout=5)
        finally:
            if client.poll() is None:
                client.kill()
                client.wait()
        assert client.returncode == 0, err
        assert int(out.strip()) >= 10, (out, err)
        assert box.counters.requests_served >= 1
        assert box.client[0] == "127.0.0.1"  # the client's loopback: the namespace's own
    finally:
        box.close()
