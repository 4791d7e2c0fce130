"""The Fast DDS profile ``bag_record`` runs with (``config/fastdds_bag_record.xml``).

A best-effort subscriber that stops taking for a while, as a bag recorder descheduled on a loaded
2-core machine does, loses messages in two places of Fast DDS's shared-memory transport:

* its listening port, a queue of 512 messages by default: 56 steps of the nine 1 kHz topics a bag
  of the graph records; past them the newest messages are dropped. The profile makes it 8192
  (910 steps);
* each writer's segment, 512 KiB by default, which holds every message some reader has not read
  yet; when it is full the oldest are reused. The estimator's holds ~130 steps of its four topics.
  Left at the default: only an XML profile sets it, and on the nodes (localhost discovery) a
  profile's shared-memory transport came next to a second, default one, and four processes held
  0.969 / 0.979 of the deadlines against 0.986 / 0.992 (``scripts/bench``, A/B runs).

Measured (a lockstep run of the graph recorded by ``bag_record``, the recorder SIGSTOPped once in
the middle): with the defaults a stall of 100 steps lost 41 consecutive steps of every topic, 0.4 s
lost 32 and 0.8 s 365; with the profile, 100 steps lost nothing and 150 steps
the oldest 20-21 of the estimator's topics (its segment); with 4 MiB segments on the nodes as
well, 0.8 s lost nothing. Such stalls happen by themselves: a recorder stopped taking for 275 ms
at the start of a run (once in about 25 runs beside two busy processes, cause not found) and lost
24 steps of every topic. A lockstep driver with ``lockstep_recorder_lag_s`` (the experiments'
trials: 0.05 s) keeps the graph within that lag of the recorder, inside these limits.

A profile the user chose (``FASTRTPS_DEFAULT_PROFILES_FILE``, or ``FASTDDS_DEFAULT_PROFILES_FILE``
of Fast DDS 3) is always kept.

The port's size is set only by whoever creates its file (``/dev/shm/fastrtps_port<N>``, N from
the domain and the participant index). A killed process leaves the files it had open, and the next
participant with that N opens the old file again, at its old size, unless a listener on it looks
dead. 12 of 30 stall tests beside two busy processes lost steps, 6 of them the newest 32-43 steps
of the stall: the recorder's port had 512 messages (test domain ids repeat across runs). So
``bag_record`` first removes the port files of its domain that nothing uses
(:func:`remove_unused_ports`).

Every process that has a port open checks each second that the port's waiting listeners still
move, and takes one that has not for ``healthy_check_timeout_ms`` (1 s by default) for dead,
dropping all that is queued for it: a recorder stopped for 4 s lost all 400 messages of a
100 Hz topic in 4 runs of 4 (stopped for 2.5 s, in 2 of 4; a test). The profile gives the
recorder's port 5 s.

A stop of the whole recorder process (SIGSTOP, Ctrl-Z) can also land while its listener holds its
port's lock. Every writer that sends to it then waits on that lock: Fast DDS gives up after 1 s
and remakes the port, and what was queued is lost. In 4 of 32 stall tests the 100 steps took
3.3-7.5 s of wall time and the whole stall was lost, and in a fifth the graph hung for good. So
``bag_record`` ignores Ctrl-Z, and the stall test undoes a stop during which the graph stands.
With all three, 17 of 18 stall tests lost nothing; the 18th lost the whole stall after a stop of
the usual length, for no reason found (the test runs such a trial once more).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import re
from pathlib import Path

from kinova_safe_compliance.resources import config_path
from kinova_safe_compliance.ros_domain import PORT_PREFIX, domain_port_range, mapped_ports

__all__ = ["BAG_RECORD_PROFILE", "PROFILE_VARIABLES", "SHM_DIR", "remove_unused_ports", "with_profile"]

BAG_RECORD_PROFILE = "fastdds_bag_record.xml"
#: Where Fast DDS looks for an XML profile file (2.x, what Jazzy ships, reads the first; 3.x the second).
PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def with_profile(env: dict, profile: str) -> dict:
    """``env`` with ``config/<profile>`` as Fast DDS's default profile, unless it names one already.

    Raises:
        ResourceError: if the profile is not installed.
    """
    env = dict(env)
    if not any(env.get(name) for name in PROFILE_VARIABLES):
        path = str(config_path(profile))
        for name in PROFILE_VARIABLES:
            env[name] = path
    return env


SHM_DIR = Path("/dev/shm")
_PORT_FILE = re.compile(rf"{PORT_PREFIX}(\d+)$")


@contextlib.contextmanager
def _listener_lock(port: Path):
    """Take the port's exclusive listener lock (``<port>_el``, flock) if no listener holds it.

    Yields whether the port is free of listeners (also when it has no lock file); while the block
    runs, no participant can start listening on it.
    """
    try:
        fd = os.open(port.with_name(port.name + "_el"), os.O_RDONLY)
    except FileNotFoundError:
        yield True
        return
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield False
        else:
            yield True
    finally:
        os.close(fd)  # releases the lock


def remove_unused_ports(domain_id: int, shm_dir: Path = SHM_DIR, proc_dir: Path = Path("/proc")) -> list[Path]:
    """Remove this user's port files of ``domain_id`` that no process has mapped and no listener
    holds, so that a participant made next creates its port with its own profile.

    Returns:
        the files removed.
    """
    ports, mapped = domain_port_range(domain_id), mapped_ports(proc_dir)
    removed = []
    for path in sorted(shm_dir.glob(f"{PORT_PREFIX}*")):
        match = _PORT_FILE.match(path.name)
        if not match or int(match.group(1)) not in ports or path.name in mapped:
            continue
        with _listener_lock(path) as free:
            try:
                if free and path.stat().st_uid == os.getuid():
                    path.unlink()
                    removed.append(path)
            except FileNotFoundError:  # removed meanwhile
                continue
    return removed
