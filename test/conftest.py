"""Shared fixtures: an isolated ROS graph per test session, and processes that always end.

Also a short report for failed comparisons of long byte strings (the bit-for-bit checks compare
``array.tobytes()``): pytest's own diff of two 60 kB byte strings ran past the 300 s timeout.

Isolation: the caller's ROS_DOMAIN_ID when one is set (every process the tests start uses it),
else a domain that no participant on this host uses, plus localhost-only discovery, so two test
runs on one machine (a developer's and CI's) never see each other's nodes.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from kinova_safe_compliance.experiments.processes import default_domain_id, descendants

DOMAIN_ID = default_domain_id()
_DOMAIN_GIVEN = bool(os.environ.get("ROS_DOMAIN_ID", "").strip())


def pytest_report_header(config):
    source = "the caller's" if _DOMAIN_GIVEN else "free, chosen"
    return f"ROS_DOMAIN_ID: {DOMAIN_ID} ({source})"


def pytest_assertrepr_compare(op, left, right):
    """``a == b`` of long bytes: where they first differ (in float64 elements), not a diff."""
    if op != "==" or not isinstance(left, bytes) or not isinstance(right, bytes) or len(left) + len(right) < 512:
        return None
    first = next((i for i, (a, b) in enumerate(zip(left, right)) if a != b), min(len(left), len(right)))
    return [f"{len(left)} bytes == {len(right)} bytes: first difference at byte {first} "
            f"(float64 element {first // 8}, of {len(left) // 8} and {len(right) // 8})"]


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
    # bringup starts each node in a session of its own: a bringup killed before it stopped them
    # would orphan them (two realtime graphs once outlived a suite that way), so its
    # descendants are listed first and whichever of them outlives it is killed.
    children = {pid for proc in procs if proc.poll() is None for pid in descendants(proc.pid)}
    for proc in procs:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGINT)
    for proc in procs:
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)
    for pid in children:
        try:
            if b"kinova_safe_compliance" in Path(f"/proc/{pid}/cmdline").read_bytes():  # not a reused pid
                os.kill(pid, signal.SIGKILL)
        except OSError:  # ProcessLookupError among them
            pass  # it ended with its parent, as it should


@pytest.fixture(scope="module", autouse=True)
def no_process_outlives_its_module():
    """Fails the module (at its last test's teardown) whose tests left node processes of this
    session's ROS domain running, and kills them."""
    yield
    left = processes_of_domain(DOMAIN_ID)
    if left:
        for line in left:
            try:
                os.kill(int(line.split(":", 1)[0]), signal.SIGKILL)
            except ProcessLookupError:
                pass
        pytest.fail("processes still running after the module's tests (killed):\n" + "\n".join(left))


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


def wait_for_line(proc, text: str, timeout: float) -> list[str]:
    """The lines of ``proc``'s stdout up to the first that holds ``text``; fails if none came in
    ``timeout`` s (read in a thread: a process that prints nothing more must not hang the test)."""
    lines: list[str] = []
    ended = threading.Event()

    def read() -> None:
        for line in proc.stdout:
            lines.append(line)
            if text in line:
                break
        ended.set()

    threading.Thread(target=read, daemon=True).start()
    if not ended.wait(timeout) or not lines or text not in lines[-1]:
        raise AssertionError(f"no {text!r} within {timeout} s:\n{''.join(lines)}")
    return lines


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
