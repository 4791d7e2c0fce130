"""Real-time scheduling for a node's process: SCHED_FIFO on every thread, or a logged note why not.

On a 2-core machine four 1 kHz processes, a recorder and whatever else runs are scheduled
together; a fixed priority lets the driver and the controller preempt the rest, which took the
synthetic graph of ``realtime_notes.md`` from 99.15 % to 99.5 % of its deadlines. The priority is
set on every thread the process has (the DDS receive threads deliver the messages, so they need it
as much as the main thread), and threads started later inherit it from their creator.

It needs CAP_SYS_NICE (root, or an ``rtprio`` limit in /etc/security/limits.conf); without it the
node runs at normal priority and says so once.
"""

from __future__ import annotations

import os

__all__ = ["apply_realtime_priority"]


def _threads() -> list[int]:
    try:
        return [int(tid) for tid in os.listdir("/proc/self/task")]
    except OSError:  # not Linux: the calling thread only
        return [0]


def apply_realtime_priority(priority: int, log=None) -> bool:
    """Put every thread of this process on SCHED_FIFO at ``priority`` (1-98; 0: leave as is).

    Args:
        priority: the SCHED_FIFO priority; 0 does nothing.
        log: ``log(text)`` for the one line that says what happened (e.g. a node logger's info).

    Returns:
        True when every thread got the priority.
    """
    if priority <= 0:
        return False
    if not hasattr(os, "sched_setscheduler"):
        _say(log, f"real-time priority {priority} not available on this OS: normal scheduling")
        return False
    param = os.sched_param(min(priority, os.sched_get_priority_max(os.SCHED_FIFO)))
    threads, failures = _threads(), []
    for tid in threads:
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
        except ProcessLookupError:  # a thread that ended meanwhile
            continue
        except OSError as error:  # EPERM without CAP_SYS_NICE
            failures.append(error)
            break
    if failures:
        _say(log, f"real-time priority {priority} refused ({failures[0].strerror}): normal scheduling; "
                  "grant CAP_SYS_NICE or an rtprio limit to use it")
        return False
    _say(log, f"SCHED_FIFO priority {param.sched_priority} on {len(threads)} threads")
    return True


def _say(log, text: str) -> None:
    if log is not None:
        log(text)
