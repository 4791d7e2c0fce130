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
lost 32 and 0.8 s 365; with the profile, 100 steps lost nothing (a test does this) and 150 steps
the oldest 20-21 of the estimator's topics (its segment); with 4 MiB segments on the nodes as
well, 0.8 s lost nothing. Such stalls happen by themselves: a recorder stopped taking for 275 ms
at the start of a run (once in about 25 runs beside two busy processes, cause not found) and lost
24 steps of every topic.

A profile the user chose (``FASTRTPS_DEFAULT_PROFILES_FILE``, or ``FASTDDS_DEFAULT_PROFILES_FILE``
of Fast DDS 3) is always kept.
"""

from __future__ import annotations

from kinova_safe_compliance.resources import config_path

__all__ = ["BAG_RECORD_PROFILE", "PROFILE_VARIABLES", "with_profile"]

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
