"""A UDP socket in another Linux network namespace (``/run/netns/<name>``, as ``ip netns`` makes them).

The simulated Net F/T is the driver's, fed by its simulation, yet a real box is a host of its own
on the network. A socket keeps the namespace it was made in, so the driver's box can answer on a
namespace of its own (the test bed's box host): its RDT traffic then crosses that host's link,
which can be cut, as a box's cable is unplugged, while the driver's own link stays up. The socket
is made in a short-lived thread that enters the namespace (``setns`` changes only the calling
thread's), so the driver's process stays where it is.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import socket
import threading
from pathlib import Path

__all__ = ["NETNS_DIR", "udp_socket_in"]

NETNS_DIR = Path("/run/netns")
_CLONE_NEWNET = 0x40000000


def udp_socket_in(namespace: str) -> socket.socket:
    """A new unbound UDP socket in network namespace ``namespace`` ('' = this thread's own).

    Raises:
        OSError: no such namespace, or entering it is not permitted (it needs CAP_SYS_ADMIN).
    """
    if not namespace:
        return socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    if "/" in namespace or namespace in (".", ".."):
        raise OSError(f"network namespace {namespace!r} is not a name under {NETNS_DIR}")
    path = NETNS_DIR / namespace
    result: dict = {}

    def make() -> None:
        libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
        try:
            fd = os.open(path, os.O_RDONLY)
        except OSError as error:
            result["error"] = OSError(error.errno, f"network namespace {namespace!r}: {error.strerror}")
            return
        try:
            if libc.setns(fd, _CLONE_NEWNET) != 0:
                errno = ctypes.get_errno()
                result["error"] = OSError(errno, f"cannot enter network namespace {namespace!r}: "
                                                 f"{os.strerror(errno)}")
                return
            result["socket"] = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        finally:
            os.close(fd)

    thread = threading.Thread(target=make, name=f"netns-{namespace}")
    thread.start()
    thread.join()
    if "error" in result:
        raise result["error"]
    return result["socket"]
