"""Child processes of an experiment: the ROS environment they share, free ports, clean stops.

Every process of a run gets one ``ROS_DOMAIN_ID`` and localhost-only discovery, so a run never
sees another run's nodes (or a test's) on the same machine. Processes start in their own session
and are stopped by their pid: SIGINT first (the nodes and tools shut down cleanly and the
recorder closes its bag), SIGKILL only after a grace period, and then also every descendant that
was alive before the kill (bringup starts each node in a session of its own, so killing bringup
alone would orphan them).
"""

from __future__ import annotations

import dataclasses
import os
import random
import signal
import socket
import subprocess
import time
from pathlib import Path

from kinova_safe_compliance.ros_domain import PARTICIPANT_PORTS_START, domain_in_use

__all__ = ["FREE_PORT_RANGE", "ManagedProcess", "RosEnvironment", "default_domain_id", "descendants", "free_udp_port"]

_DOMAIN_IDS = 100  # 1..100: inside the range ROS 2 documents as safe on Linux (0..101)


def default_domain_id(environ=None, pid: int | None = None, in_use=domain_in_use) -> int:
    """The ROS domain id of a run: the caller's ``ROS_DOMAIN_ID`` when the environment gives
    one; otherwise a free one (no participant on this host uses it), searched in 1..100 from a
    start derived from the process id (default: this one), so that runs started side by side
    begin their search apart.

    Raises:
        ValueError: the environment's ROS_DOMAIN_ID is not an integer, or every domain is in use.
    """
    given = (os.environ if environ is None else environ).get("ROS_DOMAIN_ID", "").strip()
    if given:
        try:
            return int(given)
        except ValueError:
            raise ValueError(f"ROS_DOMAIN_ID must be an integer, got {given!r}") from None
    start = (os.getpid() if pid is None else pid) % _DOMAIN_IDS
    for k in range(_DOMAIN_IDS):
        candidate = 1 + (start + k) % _DOMAIN_IDS
        if not in_use(candidate):
            return candidate
    raise ValueError(f"every ROS domain in 1..{_DOMAIN_IDS} is in use on this host: set ROS_DOMAIN_ID")


@dataclasses.dataclass(frozen=True)
class RosEnvironment:
    """The environment every ROS process of one run gets.

    Attributes:
        domain_id: ``ROS_DOMAIN_ID`` shared by the run's processes (0..232).
    """

    domain_id: int

    def __post_init__(self):
        if isinstance(self.domain_id, bool) or not isinstance(self.domain_id, int) or not 0 <= self.domain_id <= 232:
            raise ValueError(f"ROS domain id must be an integer in 0..232, got {self.domain_id!r}")

    def variables(self, base: dict | None = None) -> dict:
        env = dict(os.environ if base is None else base)
        env["ROS_DOMAIN_ID"] = str(self.domain_id)
        env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
        env.pop("ROS_LOCALHOST_ONLY", None)  # deprecated in Jazzy; the range above replaces it
        env["PYTHONUNBUFFERED"] = "1"  # logs reach the files as they happen
        return env


#: Where :func:`free_udp_port` looks: below Fast DDS's ports (7400 + 250 d + offset, every domain,
#: and 7000 + n: each participant binds one UDP port from 7000 up, whatever its domain, which
#: once took the port a simulated box was about to bind) and below the kernel's ephemeral range
#: (32768-60999 here), from which any process's unbound or connected socket may take a port.
FREE_PORT_RANGE = range(2000, PARTICIPANT_PORTS_START)


def free_udp_port(host: str = "127.0.0.1", rng: random.Random | None = None) -> int:
    """A UDP port nobody has bound on ``host`` right now, from :data:`FREE_PORT_RANGE`.

    Not the kernel's pick for port 0: that is an ephemeral port, and once it is released the
    kernel may hand it to the next socket that connects (a CI run's F/T client got the port the
    simulated box was then to bind).

    Raises:
        OSError: if 200 tries found none.
    """
    rng = rng or random.SystemRandom()
    for _ in range(200):
        port = rng.randrange(FREE_PORT_RANGE.start, FREE_PORT_RANGE.stop)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            try:
                sock.bind((host, port))
            except OSError:
                continue
            return port
    raise OSError(f"no free UDP port on {host} in {FREE_PORT_RANGE.start}-{FREE_PORT_RANGE.stop - 1}")


def descendants(pid: int) -> list[int]:
    """Pids of every living descendant of ``pid`` (from /proc; empty where /proc is missing)."""
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").glob("[0-9]*"):
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue  # the process ended while we looked
        # Field 4 is the parent pid; the command name (field 2) may hold spaces, so split after ')'.
        fields = stat.rsplit(")", 1)[-1].split()
        children.setdefault(int(fields[1]), []).append(int(entry.name))
    found, stack = [], [pid]
    while stack:
        for child in children.get(stack.pop(), []):
            found.append(child)
            stack.append(child)
    return found


class ManagedProcess:
    """One child process with its output in a log file; see the module docstring for stopping.

    Args:
        args: the command line.
        log_path: file receiving stdout and stderr.
        env: the environment (e.g. ``RosEnvironment.variables()``).
    """

    def __init__(self, args: list[str], log_path: Path, env: dict):
        self.args, self.log_path = list(args), Path(log_path)
        self._log = open(self.log_path, "w", encoding="utf-8")
        self.proc = subprocess.Popen(self.args, stdout=self._log, stderr=subprocess.STDOUT, env=env,
                                     start_new_session=True, text=True)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def poll(self) -> int | None:
        return self.proc.poll()

    def wait(self, timeout_s: float) -> int | None:
        """The exit code, or None if still running after ``timeout_s``."""
        try:
            return self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return None

    def log_text(self) -> str:
        self._log.flush()
        try:
            return self.log_path.read_text(encoding="utf-8", errors="replace")
        except OSError:
            return ""

    def log_tail(self, lines: int = 25) -> str:
        return "\n".join(self.log_text().splitlines()[-lines:])

    def wait_for_output(self, text: str, timeout_s: float) -> bool:
        """True once ``text`` appears in the log; False on timeout or if the process exits first."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if text in self.log_text():
                return True
            if self.poll() is not None:
                return text in self.log_text()
            time.sleep(0.05)
        return False

    def stop(self, grace_s: float = 15.0) -> int:
        """SIGINT, wait up to ``grace_s``, then SIGKILL it and its descendants; the exit code."""
        if self.poll() is None:
            self._signal(self.pid, signal.SIGINT)
            if self.wait(grace_s) is None:
                family = descendants(self.pid)
                for pid in [self.pid, *family]:
                    self._signal(pid, signal.SIGKILL)
                self.proc.wait()
        self._log.close()
        return self.proc.returncode

    @staticmethod
    def _signal(pid: int, sig: int) -> None:
        try:
            os.kill(pid, sig)
        except ProcessLookupError:
            pass

    def __repr__(self) -> str:
        return f"ManagedProcess(pid={self.pid}, {' '.join(self.args[:4])} ..., rc={self.poll()})"
