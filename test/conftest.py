"""Shared fixtures: an isolated ROS graph per test session, and processes that always end.

Isolation: a ROS_DOMAIN_ID derived from this process id plus localhost-only discovery, so two
test runs on one machine (a developer's and CI's) never see each other's nodes.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

DOMAIN_ID = 1 + os.getpid() % 100


def ros_environment() -> dict:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(DOMAIN_ID)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated in Jazzy; the range above replaces it
    env["PYTHONUNBUFFERED"] = "1"
    return env


os.environ.update({k: v for k, v in ros_environment().items() if k.startswith("ROS_")})
os.environ.pop("ROS_LOCALHOST_ONLY", None)


@pytest.fixture
def spawn():
    """Start processes in their own process group; every one is ended when the test ends."""
    procs: list[subprocess.Popen] = []

    def start(args, **kwargs):
        kwargs.setdefault("env", ros_environment())
        kwargs.setdefault("stdout", subprocess.PIPE)
        kwargs.setdefault("stderr", subprocess.STDOUT)
        kwargs.setdefault("text", True)
        proc = subprocess.Popen(args, start_new_session=True, **kwargs)
        procs.append(proc)
        return proc

    yield start
    for proc in procs:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
    for proc in procs:
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)


@pytest.fixture
def rclpy_context():
    """An rclpy context of its own (in-process nodes), shut down after the test."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    yield context
    if context.ok():
        rclpy.shutdown(context=context)


PYTHON = sys.executable


def processes_of_domain(domain_id: int) -> list[str]:
    """Living processes started with this ROS_DOMAIN_ID (every node, bringup, the recorder)."""
    marker, found = f"ROS_DOMAIN_ID={domain_id}".encode(), []
    for entry in Path("/proc").glob("[0-9]*"):
        try:
            environ = (entry / "environ").read_bytes().split(b"\0")
            cmdline = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue  # gone, or not ours to read
        if marker in environ and "kinova_safe_compliance" in cmdline:
            found.append(f"{entry.name}: {cmdline}")
    return found
