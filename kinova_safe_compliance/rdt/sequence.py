"""Bookkeeping of ``rdt_sequence`` on the client side: losses, duplicates, reordering, restarts.

A gap of n in ``rdt_sequence`` means n − 1 lost records; a record that does not move forward is a
duplicate or arrived out of order and is dropped (``ati_rdt_protocol.md`` §3.2, §8.2). Arithmetic
is modulo 2^32, because the counter rolls over.
"""

from __future__ import annotations

from kinova_safe_compliance.rdt.codec import check_int

_MODULUS = 2**32
_HALF = 2**31


class SequenceTracker:
    """Decides which records are new and counts the ones that are not.

    After :meth:`expect_restart` (the client sent a start), the stream restarts at 1 while records
    of the old stream may still be in flight: until the counter is seen to jump back (or the first
    record is 1), a backward jump is taken as the restart instead of a reordering. Outside that
    state, a jump back by more than ``reorder_window`` is also taken as a restart, so a stream the
    box restarted on its own cannot be ignored for 2^31 records. Given ``ft_sequence``, a record
    that does not advance ``rdt_sequence`` but carries a later sample is a new stream too. A
    first record after the start that continues the old stream (its link was down while the box
    streamed on) counts the records it skipped over as lost, as any forward gap does.

    Attributes:
        lost: Records skipped over by forward gaps [records].
        out_of_order: Duplicates and late records, dropped [records].
        restarts: Backward jumps taken as a new stream (whose records before this one, from 1,
            count as lost).
    """

    def __init__(self, reorder_window: int = 256) -> None:
        """Create a tracker with no baseline.

        Args:
            reorder_window: Largest backward jump still read as reordering [records], ≥ 1.

        Raises:
            RdtError: ``reorder_window`` is not an integer ≥ 1.
        """
        self.reorder_window = check_int("reorder_window", reorder_window, 1, 2**31 - 1)
        self.lost = 0
        self.out_of_order = 0
        self.restarts = 0
        self._last: int | None = None
        self._last_ft: int | None = None  # ft_sequence of the newest accepted record, if given
        self._before_restart: int | None = None  # the newest record before expect_restart()
        self._restart_pending = True

    @property
    def last(self) -> int | None:
        """The newest accepted ``rdt_sequence``, ``None`` before the first one."""
        return self._last

    def expect_restart(self) -> None:
        """Forget the baseline: a start was sent, so the next stream begins at 1."""
        if self._last is not None:
            self._before_restart = self._last
        self._last = None
        self._restart_pending = True

    def accept(self, rdt_sequence: int, ft_sequence: int | None = None) -> bool:
        """Return whether a record with this ``rdt_sequence`` is new; update the counters.

        ``ft_sequence`` (the box's internal sample counter, never reset by a start) tells a new
        stream from a late record when ``rdt_sequence`` does not move forward: a record that
        does not advance ``rdt_sequence`` but carries a later sample than the newest accepted
        one starts a new stream. That is the case of a start re-sent just after the box began
        the stream of the previous one: the client saw that stream's record 1 first, and then
        the new stream's record 1 looked like a duplicate (a lockstep run lost a step so).
        """
        if self._last is None:
            before, self._before_restart = self._before_restart, None
            if before is not None and rdt_sequence != 1 and 0 < (rdt_sequence - before) % _MODULUS < _HALF:
                self.lost += (rdt_sequence - before) % _MODULUS - 1  # the old stream went on meanwhile
            self._last, self._last_ft = rdt_sequence, ft_sequence
            self._restart_pending = rdt_sequence != 1
            return True
        delta = (rdt_sequence - self._last) % _MODULUS
        if 0 < delta < _HALF:
            self.lost += delta - 1
            self._last, self._last_ft = rdt_sequence, ft_sequence
            return True
        later_sample = (ft_sequence is not None and self._last_ft is not None
                        and 0 < (ft_sequence - self._last_ft) % _MODULUS < _HALF)
        if later_sample or (delta != 0 and (self._restart_pending or _MODULUS - delta > self.reorder_window)):
            self.restarts += 1
            self.lost += max(rdt_sequence - 1, 0)  # a new stream begins at 1
            self._last, self._last_ft = rdt_sequence, ft_sequence
            self._restart_pending = False
            return True
        self.out_of_order += 1
        return False
