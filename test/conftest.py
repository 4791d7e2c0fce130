"""Shared fixtures: an isolated ROS graph per test session, processes that always end, test tiers.

Also a short report for failed comparisons of long byte strings (the bit-for-bit checks compare
``array.tobytes()``): pytest's own diff of two 60 kB byte strings ran past the 300 s timeout.

Isolation: the caller's ROS_DOMAIN_ID when one is set (every process the tests start uses it),
else a domain that no participant on this host uses, plus localhost-only discovery, so two test
runs on one machine (a developer's and CI's) never see each other's nodes. A test that needs a
domain of its own takes :func:`private_domain_id`.

Tiers (markers, see pytest.ini): every test outside the chaos suite is ``unit``, ``integration``
or ``stress``. ``stress`` is written on the test; the others are assigned here: ``integration``
when the test uses a fixture of :data:`INTEGRATION_FIXTURES` (processes, DDS, sockets, the
recorded graph), ``unit`` otherwise, unless the test says ``@pytest.mark.integration`` itself (it
starts a process some other way). A unit test that starts a process fails and says so.

Processes: every process this session starts carries ``KSC_TEST_SESSION=<pytest's pid>`` in its
environment. After each test, any such process the test left running (of any ROS domain, and
any descendant of pytest) is killed and the test fails; after each module, the same for all of
them (a full run once left two SCHED_FIFO graphs running for minutes).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from kinova_safe_compliance.experiments.processes import RosEnvironment, default_domain_id, descendants
from kinova_safe_compliance.ros_domain import domain_in_use

DOMAIN_ID = default_domain_id()
_DOMAIN_GIVEN = bool(os.environ.get("ROS_DOMAIN_ID", "").strip())

#: Marks every process of this session (inherited through ``os.environ``, ``ros_environment()``
#: and ``RosEnvironment.variables()``), whatever its domain, session or parent.
SESSION_VARIABLE = "KSC_TEST_SESSION"
SESSION = str(os.getpid())

TIERS = ("unit", "integration", "stress", "chaos")
#: Fixtures that make a test an integration test: processes, DDS, loopback sockets, the recorded graph.
#: A new fixture of that kind belongs here (or its tests say ``@pytest.mark.integration``).
INTEGRATION_FIXTURES = frozenset({
    "spawn", "rclpy_context", "loop_context", "lockstep_bag",  # processes and DDS
    "until", "make_server", "make_client", "make_socket", "make_box", "fake_box",  # RDT over loopback UDP
})


def pytest_report_header(config):
    source = "the caller's" if _DOMAIN_GIVEN else "free, chosen"
    return f"ROS_DOMAIN_ID: {DOMAIN_ID} ({source}); {SESSION_VARIABLE}={SESSION}"


@pytest.hookimpl(tryfirst=True)  # before ``-m`` selects by the markers added here
def pytest_collection_modifyitems(config, items):
    """One tier per test: chaos and stress as written, integration by fixture or as written, else unit."""
    clashes = []
    for item in items:
        written = [name for name in TIERS if item.get_closest_marker(name) is not None]
        if len(written) > 1:
            clashes.append(f"{item.nodeid}: {', '.join(written)}")
        elif not written:
            tier = "integration" if INTEGRATION_FIXTURES.intersection(item.fixturenames) else "unit"
            item.add_marker(tier)
    if clashes:
        raise pytest.UsageError("a test has one tier (unit, integration, stress or chaos):\n" + "\n".join(clashes))


def pytest_assertrepr_compare(op, left, right):
    """``a == b`` of long bytes: where they first differ (in float64 elements), not a diff."""
    if op != "==" or not isinstance(left, bytes) or not isinstance(right, bytes) or len(left) + len(right) < 512:
        return None
    first = next((i for i, (a, b) in enumerate(zip(left, right)) if a != b), min(len(left), len(right)))
    return [f"{len(left)} bytes == {len(right)} bytes: first difference at byte {first} "
            f"(float64 element {first // 8}, of {len(left) // 8} and {len(right) // 8})"]


def ros_environment() -> dict:
    """The environment of a process a test starts: the session's domain, localhost discovery, its marker."""
    env = RosEnvironment(DOMAIN_ID).variables()
    env[SESSION_VARIABLE] = SESSION
    return env


def session_ros_environment() -> RosEnvironment:
    """The session's domain for the experiments' runners (``TrialRunner``); their processes inherit the marker."""
    return RosEnvironment(DOMAIN_ID)


_PRIVATE_DOMAINS: set[int] = set()


def private_domain_id() -> int:
    """A ROS domain no participant on this host uses, neither the session's nor one handed out before:
    for a test whose processes must not meet the session's (a run of ``experiments`` of its own)."""
    taken = {DOMAIN_ID, *_PRIVATE_DOMAINS}
    domain = default_domain_id({}, pid=os.getpid() + 50, in_use=lambda d: d in taken or domain_in_use(d))
    _PRIVATE_DOMAINS.add(domain)
    return domain


os.environ.update({k: v for k, v in ros_environment().items() if k.startswith("ROS_")})
os.environ.pop("ROS_LOCALHOST_ONLY", None)
os.environ[SESSION_VARIABLE] = SESSION  # so that whatever this session starts carries it


@pytest.fixture
def spawn():
    """Start processes in their own process group; every one is ended when the test ends."""
    procs: list[subprocess.Popen] = []

    def start(args, **kwargs):
        kwargs.setdefault("env", ros_environment())
        if kwargs["env"] is not None:  # a test's own environment gets the session's marker too
            kwargs["env"] = {**kwargs["env"], SESSION_VARIABLE: SESSION}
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


def session_processes() -> dict[int, str]:
    """Living processes of this session (pid -> command line): those whose environment carries
    its marker, and every descendant of this process; not this process nor its ancestors, not
    zombies. One pass over /proc (about 1 ms)."""
    marker = f"{SESSION_VARIABLE}={SESSION}".encode()
    parent, marked = {}, set()
    for entry in Path("/proc").glob("[0-9]*"):
        try:
            fields = (entry / "stat").read_bytes().rsplit(b")", 1)[-1].split()
        except OSError:
            continue  # gone
        if fields[0] in (b"Z", b"X"):
            continue  # it has ended; its parent has not reaped it yet
        pid = int(entry.name)
        parent[pid] = int(fields[1])
        try:
            if marker in (entry / "environ").read_bytes().split(b"\0"):
                marked.add(pid)
        except OSError:
            pass  # not ours to read: not ours
    me, children = os.getpid(), {}
    for pid, ppid in parent.items():
        children.setdefault(ppid, []).append(pid)
    found, stack = set(marked), [me]
    while stack:
        for child in children.get(stack.pop(), []):
            found.add(child)
            stack.append(child)
    pid = me
    while pid in parent and pid not in (0, 1):  # a nested session's parents carry the marker too
        found.discard(pid)
        pid = parent[pid]
    left = {}
    for pid in sorted(found):
        try:
            left[pid] = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            pass
    return left


def _end_leftovers(left: dict[int, str], grace_s: float = 2.0) -> dict[int, str]:
    """Of ``left``, those still running after ``grace_s`` (an ending process gets that long); killed."""
    deadline = time.monotonic() + grace_s
    while left and time.monotonic() < deadline:
        time.sleep(0.05)
        now = session_processes()
        left = {pid: cmd for pid, cmd in left.items() if now.get(pid) == cmd}
    for pid in left:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return left


def _describe(left: dict[int, str]) -> str:
    return "\n".join(f"{pid}: {cmd}" for pid, cmd in left.items())


class _ProcessAudit:
    """Processes started while a unit test runs (``subprocess.Popen`` audit events)."""

    # look-ups pure code may make: ctypes.util.find_library's, matplotlib's font cache
    ALLOWED = frozenset({"ldconfig", "gcc", "cc", "ld", "objdump", "uname", "fc-list", "fc-match"})

    def __init__(self):
        self.watching, self.started = False, []
        sys.addaudithook(self)

    EVENTS = frozenset({"subprocess.Popen", "os.system", "os.fork", "os.forkpty"})  # not posix_spawn: Popen may use it

    def __call__(self, event, args):
        if not self.watching or event not in self.EVENTS:
            return
        if event == "subprocess.Popen":  # (executable, args, cwd, env)
            argv = list(args[1]) if isinstance(args[1], (list, tuple)) else [args[1]]
            argv = [str(a) for a in argv if a is not None] or [str(args[0])]
            if os.path.basename(argv[0].split()[0] if argv[0].strip() else argv[0]) in self.ALLOWED:
                return
            self.started.append(" ".join(argv)[:200])
        else:
            self.started.append(f"{event} {args!r}"[:200])


_AUDIT = _ProcessAudit()


@pytest.fixture(autouse=True)
def no_process_outlives_its_test(request):
    """Fails the test that leaves a process of this session running (of any ROS domain; killed),
    and the unit test that starts one at all (it belongs in integration)."""
    before = session_processes()  # a wider fixture's: the module's check covers those
    unit = request.node.get_closest_marker("unit") is not None
    _AUDIT.watching, _AUDIT.started = unit, []
    yield
    _AUDIT.watching = False
    started = list(_AUDIT.started)
    left = {pid: cmd for pid, cmd in session_processes().items() if before.get(pid) != cmd}
    left = _end_leftovers(left) if left else left
    problems = []
    if left:
        problems.append("processes still running after the test (killed):\n" + _describe(left))
    if started:
        problems.append("a unit test starts no process (use spawn, or mark it @pytest.mark.integration):\n"
                        + "\n".join(started))
    if problems:
        pytest.fail("\n".join(problems), pytrace=False)


@pytest.fixture(scope="module", autouse=True)
def no_process_outlives_its_module():
    """Fails the module (at its last test's teardown) that left processes of this session
    running, of any ROS domain (a module-scoped fixture's among them), and kills them."""
    yield
    left = session_processes()
    left = _end_leftovers(left) if left else left
    if left:
        pytest.fail("processes still running after the module's tests (killed):\n" + _describe(left), pytrace=False)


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
