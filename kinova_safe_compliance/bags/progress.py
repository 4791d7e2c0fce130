"""When a recorder reports how far it has written, for the lockstep driver that waits on it.

The recorder reports the stamp of the newest joint state it has written (``/bag_record/progress``)
once the stamps have advanced ``every_ns`` since its last report, and whenever it has caught up
(a wait that found nothing new). The second rule keeps a driver that holds its step from waiting
for ever: the driver holds only while the recorder is behind, so the recorder soon has nothing
new to take, and reports.
"""

from __future__ import annotations

__all__ = ["PROGRESS_EVERY_NS", "ProgressReport"]

PROGRESS_EVERY_NS = 10_000_000  # a report per 10 ms of stamps while the recorder is busy


class ProgressReport:
    """The newest stamp written, and when to report it; see the module docstring."""

    def __init__(self, every_ns: int = PROGRESS_EVERY_NS):
        if every_ns <= 0:
            raise ValueError(f"reports must be at least 1 ns of stamps apart, not {every_ns}")
        self.every_ns = every_ns
        self.newest_ns: int | None = None    # the stamp of the joint state written last [ns]
        self.reported_ns: int | None = None  # the last stamp reported [ns]

    @property
    def pending(self) -> bool:
        """Whether a stamp written has not been reported yet."""
        return self.newest_ns is not None and self.newest_ns != self.reported_ns

    def written(self, stamp_ns: int) -> None:
        """A joint state stamped ``stamp_ns`` was written: the newest, even if it is earlier than
        the one before (a new run whose stamps begin again at 0 is paced from its own)."""
        self.newest_ns = stamp_ns

    def due(self, caught_up: bool) -> int | None:
        """The stamp to report now, or None; ``caught_up``: the last wait found nothing new."""
        if not self.pending:
            return None
        if caught_up or self.reported_ns is None or self.newest_ns - self.reported_ns >= self.every_ns:
            self.reported_ns = self.newest_ns
            return self.newest_ns
        return None
