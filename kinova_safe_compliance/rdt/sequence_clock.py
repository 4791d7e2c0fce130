"""Stamps from an RDT record's ft_sequence, for a box whose sample counter is its only clock."""

from __future__ import annotations

__all__ = ["SequenceClock"]

_U32 = 2**32


class SequenceClock:
    """ft_sequence → stamp [ns] = ft_sequence × ``period_s``, unwrapping the u32 rollover (every
    7.1 days at 7 kHz).

    The simulated box advances ft_sequence by 7 per 1 ms step, so with the Net F/T's 1/7000 s the
    stamp is the simulation time of the step (rounded to the ns: 7k × (1/7000 s) lands on k ms
    exactly, like the simulation clock).

    Args:
        period_s: time per ft_sequence count [s].
    """

    def __init__(self, period_s: float):
        self._period_ns = period_s * 1e9
        self._wraps, self._last = 0, None

    def stamp_ns(self, ft_sequence: int) -> int:
        if self._last is not None and self._last - ft_sequence > _U32 // 2:
            self._wraps += 1
        self._last = ft_sequence
        return round((ft_sequence + self._wraps * _U32) * self._period_ns)

    def __repr__(self) -> str:
        return f"SequenceClock(period_s={self._period_ns * 1e-9!r}, wraps={self._wraps})"
