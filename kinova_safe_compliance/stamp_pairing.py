"""Lockstep pairing by stamp: hold each joint state until the input stamped like it arrives.

The torque estimator pairs a joint state with the wrench of its stamp, the controller with τ̂e of
its stamp (or of the previous joint state's): the same rule, so one class for both, next to
:mod:`~kinova_safe_compliance.rejections` because neither ``estimation`` nor ``control`` may
import the other. Pairing by stamp, never by arrival, is what makes a lockstep run (and its
replay from a bag) reproducible bit for bit.

A held sample stops waiting when its input arrives, after ``timeout_s`` on the clock the caller
passes as ``now``, when an input stamped later has come first (one publisher delivers in order,
so the matching one was skipped), when the input stream is stale on stamps, when it awaits
nothing (``key`` gives None), or when more than ``max_pending`` samples are held. Samples leave
strictly in arrival order. No ROS import, no clock of its own.
"""

from __future__ import annotations

import collections
from typing import Any, Callable

__all__ = ["NS", "StampPairing"]

NS = 1_000_000_000


def _own_stamp(sample) -> int:
    return sample.stamp_ns


class StampPairing:
    """Samples (with ``stamp_ns`` [ns] and ``arrival`` [s]) held for inputs kept by stamp.

    Args:
        tolerance_ns: stamps within this are the same [ns]; 0 matches exactly (a dict look-up).
        buffer: inputs kept for matching, oldest dropped first (an input may come first).
        max_pending: samples held; beyond this the oldest stops waiting.
        key: the input stamp a sample awaits [ns], or None for none (default: its own stamp).

    Attributes:
        newest: (stamp [ns], value) of the last input added, None before any (or after
            :meth:`forget_outside` dropped it).
        first_ns: stamp of the first sample held (since the last :meth:`forget_outside`): the
            reference of staleness before any input has come.
    """

    def __init__(self, *, tolerance_ns: int = 0, buffer: int = 64, max_pending: int = 50,
                 key: Callable[[Any], int | None] | None = None):
        self.tolerance_ns, self.buffer, self.max_pending = tolerance_ns, buffer, max_pending
        self._key = key or _own_stamp
        self._inputs: collections.OrderedDict[int, Any] = collections.OrderedDict()
        self._pending: collections.deque = collections.deque()
        self.newest: tuple[int, Any] | None = None
        self.first_ns: int | None = None

    def __len__(self) -> int:
        """Samples held."""
        return len(self._pending)

    def add_input(self, stamp_ns: int, value) -> None:
        """Keep an input by its stamp; it becomes :attr:`newest`."""
        self.newest = (stamp_ns, value)
        self._inputs[stamp_ns] = value
        if len(self._inputs) > self.buffer:
            self._inputs.popitem(last=False)

    def hold(self, sample) -> None:
        """Hold a sample until :meth:`pop_ready` lets it go."""
        if self.first_ns is None:
            self.first_ns = sample.stamp_ns
        self._pending.append(sample)

    def match(self, stamp_ns: int) -> tuple[int, Any] | None:
        """The kept (stamp, value) stamped like ``stamp_ns`` (within the tolerance), if any."""
        if self.tolerance_ns == 0:
            value = self._inputs.get(stamp_ns)
            return None if value is None else (stamp_ns, value)
        for input_ns in reversed(self._inputs):  # newest first, as they arrived
            if abs(input_ns - stamp_ns) <= self.tolerance_ns:
                return input_ns, self._inputs[input_ns]
            if input_ns < stamp_ns - self.tolerance_ns:
                return None  # older ones can only be older still
        return None

    def is_stale(self, stamp_ns: int, timeout_s: float) -> bool:
        """True if ``stamp_ns`` − the newest input's stamp (before any: the first sample's)
        exceeds ``timeout_s``: judged on stamps, never on arrival, for reproducibility."""
        reference = self.newest[0] if self.newest is not None else self.first_ns
        return stamp_ns - reference > timeout_s * NS

    def pop_ready(self, now: float, timeout_s: float, stale_after_s: float) -> tuple[Any, tuple | None] | None:
        """The oldest held sample and its match, if it may go now; else None (it waits).

        Args:
            now: the caller's clock [s] (``math.inf``: nothing waits any more).
            timeout_s: how long a sample may wait for its input [s]; ≤ 0: it does not wait
                (realtime, or the input unused).
            stale_after_s: input stamps older than this make the stream stale: no wait [s].

        Returns:
            (sample, (stamp, value) or None), or None when nothing is held or the oldest waits.
        """
        if not self._pending:
            return None
        sample = self._pending[0]
        key = self._key(sample)
        matched = None if key is None else self.match(key)
        if matched is None and self._should_wait(sample, key, now, timeout_s, stale_after_s):
            return None
        self._pending.popleft()
        return sample, matched

    def _should_wait(self, sample, key: int | None, now: float, timeout_s: float, stale_after_s: float) -> bool:
        if timeout_s <= 0.0 or key is None or len(self._pending) > self.max_pending:
            return False
        if self.is_stale(sample.stamp_ns, stale_after_s):
            return False  # the stream is down: waiting would only add latency
        if self.newest is not None and self.newest[0] > key + self.tolerance_ns:
            return False  # a later input came first: the matching one was skipped
        return now - sample.arrival < timeout_s

    def forget_outside(self, stamp_ns: int, window_ns: float) -> None:
        """Drop inputs stamped more than ``window_ns`` from ``stamp_ns`` (before a stamp gap, or
        of a previous run) and count staleness from ``stamp_ns`` again: a restart."""
        for old in [t for t in self._inputs if abs(t - stamp_ns) > window_ns]:
            del self._inputs[old]
        if self.newest is not None and abs(self.newest[0] - stamp_ns) > window_ns:
            self.newest = None
        self.first_ns = stamp_ns

    def __repr__(self) -> str:
        return (f"StampPairing(tolerance_ns={self.tolerance_ns}, held={len(self)}, inputs={len(self._inputs)}, "
                f"newest={None if self.newest is None else self.newest[0]})")
