"""Counts of rejected inputs per input and cause, for a node's diagnostics (no ROS import).

Every node rejects bad input instead of failing on it (a message that does not decode, a joint
state with the wrong names, a non-finite wrench, a stamp out of order). What was rejected, and
why, is counted here per ``(input, cause)`` so that the diagnostics say which kind of bad input
arrives and how much of it, without a log line per message.
"""

from __future__ import annotations

import collections
import math

__all__ = ["RejectionCounts"]


class RejectionCounts:
    """Rejections counted per input (a topic, a socket) and cause (``error.cause``).

    Args:
        log_period_s: the shortest time between two log lines of one input [s].
    """

    def __init__(self, log_period_s: float = 1.0) -> None:
        self._counts: collections.Counter = collections.Counter()
        self._period = log_period_s
        self._logged: dict[str, float] = {}

    def reject(self, source: str, error, now: float) -> str | None:
        """Counts ``error`` (anything with a ``cause``) against ``source``; returns the line to
        log, or None while ``source`` was logged less than a period ago. Throttled here rather
        than by rclpy, whose ``throttle_duration_sec`` inspects the caller's frame on every call
        (a flood of bad messages would cost the node's loop that much each)."""
        count = self.count(source, getattr(error, "cause", "invalid"))
        if now - self._logged.get(source, -math.inf) < self._period:
            return None
        self._logged[source] = now
        return f"{source}: rejected ({count} so far): {error}"

    def count(self, source: str, cause: str) -> int:
        """Counts one rejection; returns how many of ``source`` were rejected so far."""
        self._counts[(source, cause)] += 1
        return self.total(source)

    def total(self, source: str | None = None) -> int:
        """Rejections of ``source``, or of every input."""
        return sum(n for (s, _), n in self._counts.items() if source is None or s == source)

    def get(self, source: str, cause: str) -> int:
        return self._counts[(source, cause)]

    def key_values(self) -> dict[str, str]:
        """``{"rejected <source> <cause>": "<count>"}`` in a stable order, for diagnostics."""
        return {f"rejected {s} {c}": str(n) for (s, c), n in sorted(self._counts.items())}

    def __repr__(self) -> str:
        return f"RejectionCounts({dict(self._counts)})"
