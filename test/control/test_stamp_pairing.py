"""StampPairing, the lockstep pairing rule of both pipelines, on a virtual clock (no DDS, no sleeps)."""

from __future__ import annotations

import math
from typing import NamedTuple

from kinova_safe_compliance.stamp_pairing import StampPairing

MS = 1_000_000


class S(NamedTuple):
    stamp_ns: int
    arrival: float
    pair_ns: int | None = None


def pop(p: StampPairing, now=0.0, timeout=0.5, stale=0.02):
    return p.pop_ready(now, timeout, stale)


def test_a_sample_waits_for_its_input_then_leaves_with_it():
    p = StampPairing()
    p.hold(S(0, 0.0))
    assert pop(p) is None and len(p) == 1
    p.add_input(0, "a")
    sample, matched = pop(p)
    assert sample.stamp_ns == 0 and matched == (0, "a") and len(p) == 0
    assert pop(p) is None  # nothing held


def test_an_input_may_come_first():
    p = StampPairing()
    p.add_input(0, "a")
    p.add_input(1 * MS, "b")
    p.hold(S(0, 0.0))
    p.hold(S(1 * MS, 0.0))
    assert pop(p)[1] == (0, "a") and pop(p)[1] == (1 * MS, "b")


def test_the_wait_ends_after_the_timeout_on_the_callers_clock():
    p = StampPairing()
    p.add_input(0, "a")
    p.hold(S(1 * MS, arrival=10.0))
    assert pop(p, now=10.49) is None
    assert pop(p, now=10.5) == (S(1 * MS, 10.0), None)
    p.hold(S(2 * MS, arrival=11.0))
    assert pop(p, now=math.inf) is not None  # the end of a bag


def test_no_wait_in_realtime_or_for_nothing():
    p = StampPairing(key=lambda s: s.pair_ns)
    p.hold(S(0, 0.0, pair_ns=None))  # awaits nothing
    assert pop(p) == (S(0, 0.0, None), None)
    p.hold(S(1 * MS, 0.0, pair_ns=0))
    assert pop(p, timeout=0.0) == (S(1 * MS, 0.0, 0), None)  # sync_timeout_s = 0


def test_a_later_input_shows_that_the_matching_one_was_skipped():
    p = StampPairing()
    p.hold(S(1 * MS, 0.0))
    p.add_input(2 * MS, "c")
    assert pop(p) == (S(1 * MS, 0.0), None)


def test_a_stale_stream_is_not_waited_for_judged_on_stamps():
    p = StampPairing()
    p.hold(S(0, 0.0))  # before any input: staleness counts from the first sample
    assert not p.is_stale(20 * MS, 0.02) and p.is_stale(21 * MS, 0.02)
    p.add_input(0, "a")
    pop(p)
    p.hold(S(30 * MS, 0.0))
    assert pop(p, stale=0.02) == (S(30 * MS, 0.0), None)  # 30 ms after the newest input: stale
    p.hold(S(31 * MS, 0.0))
    assert pop(p, stale=0.05) is None  # within 50 ms: it waits


def test_beyond_max_pending_the_oldest_stops_waiting():
    p = StampPairing(max_pending=3)
    for k in range(4):
        p.hold(S(k * MS, 0.0))
    assert pop(p) == (S(0, 0.0), None) and pop(p) is None and len(p) == 3


def test_tolerance_and_exact_matching():
    loose, exact = StampPairing(tolerance_ns=1_000), StampPairing()
    for p in (loose, exact):
        p.add_input(1 * MS + 400, "b")
    assert loose.match(1 * MS) == (1 * MS + 400, "b") and exact.match(1 * MS) is None
    assert exact.match(1 * MS + 400) == (1 * MS + 400, "b")


def test_the_buffer_keeps_the_newest_inputs():
    p = StampPairing(buffer=2)
    for k in range(3):
        p.add_input(k * MS, k)
    assert p.match(0) is None and p.match(2 * MS) == (2 * MS, 2) and p.newest == (2 * MS, 2)


def test_forget_outside_drops_inputs_across_a_gap_and_restarts_staleness():
    p = StampPairing()
    p.hold(S(0, 0.0))
    p.add_input(0, "a")
    p.add_input(1 * MS, "b")
    p.forget_outside(5_000 * MS, 100 * MS)
    assert p.match(0) is None and p.newest is None and p.first_ns == 5_000 * MS
    assert "held=1" in repr(p)
