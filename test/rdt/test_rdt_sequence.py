"""Tests of rdt_sequence bookkeeping: losses, duplicates, reordering, rollover, restarts."""

import pytest

from kinova_safe_compliance.rdt import RdtError, SequenceTracker


def feed(tracker, sequence):
    return [tracker.accept(s) for s in sequence]


def counters(tracker):
    return tracker.lost, tracker.out_of_order, tracker.restarts


def test_in_order_stream_loses_nothing():
    tracker = SequenceTracker()
    assert feed(tracker, range(1, 101)) == [True] * 100
    assert counters(tracker) == (0, 0, 0)
    assert tracker.last == 100


def test_gaps_count_lost_records():
    tracker = SequenceTracker()
    assert feed(tracker, [1, 2, 5, 6, 10]) == [True] * 5
    assert counters(tracker) == (2 + 3, 0, 0)


def test_duplicates_and_late_records_are_dropped():
    tracker = SequenceTracker()
    assert feed(tracker, [1, 2, 4, 3, 4, 5]) == [True, True, True, False, False, True]
    assert counters(tracker) == (1, 2, 0)


def test_rollover_is_not_a_loss():
    tracker = SequenceTracker()
    feed(tracker, [1, 2**31, 2**32 - 2])  # two jumps forward, to the top of uint32
    assert tracker.lost == 2**32 - 5
    assert feed(tracker, [2**32 - 1, 0, 1, 2, 4]) == [True] * 5
    assert tracker.lost == 2**32 - 5 + 1  # only the gap 2 -> 4
    assert (tracker.out_of_order, tracker.restarts) == (0, 0)


def test_stale_records_then_restart_after_expect_restart():
    tracker = SequenceTracker()
    feed(tracker, range(1, 51))
    tracker.expect_restart()
    # two records of the old stream were still in flight, then the new stream from 1
    assert feed(tracker, [51, 52, 1, 2, 3]) == [True] * 5
    assert counters(tracker) == (0, 0, 1)
    assert tracker.last == 3


def test_restart_where_record_one_was_lost_counts_it():
    tracker = SequenceTracker()
    feed(tracker, range(1, 11))
    tracker.expect_restart()
    assert feed(tracker, [11, 3, 4]) == [True, True, True]
    assert counters(tracker) == (2, 0, 1)


def test_large_backward_jump_is_a_restart_small_one_is_reordering():
    tracker = SequenceTracker(reorder_window=10)
    feed(tracker, range(1, 101))
    assert tracker.accept(95) is False  # back by 5: late
    assert tracker.accept(1) is True  # back by 99: the box started a new stream
    assert counters(tracker) == (0, 1, 1)
    assert feed(tracker, [2, 3]) == [True, True]


def test_a_start_re_sent_as_the_previous_stream_began_is_not_taken_for_a_duplicate():
    tracker = SequenceTracker()
    feed(tracker, range(1, 11))
    tracker.expect_restart()  # start A: the box restarts at 1 with its sample 700...
    tracker.expect_restart()  # ...while start B is sent before record 1 of A's stream is read
    assert tracker.accept(1, 700) is True  # record 1 of A's stream
    assert tracker.accept(1, 707) is True  # record 1 of B's stream: a later sample, not a duplicate
    assert tracker.accept(2, 714) is True
    assert tracker.accept(2, 714) is False  # a real duplicate: same record, same sample
    assert tracker.accept(1, 707) is False  # and a late one
    assert counters(tracker) == (0, 2, 1)


@pytest.mark.parametrize("window", [0, -3, 2.5, True])
def test_bad_window_is_rejected(window):
    with pytest.raises(RdtError, match=r"^reorder_window = .* is invalid; expected an integer"):
        SequenceTracker(window)


def test_a_stream_that_went_on_while_its_link_was_down_counts_the_records_it_missed():
    tracker = SequenceTracker()
    feed(tracker, range(1, 9030))
    tracker.expect_restart()  # silence: the start re-sent, then re-sent again
    tracker.expect_restart()
    assert tracker.accept(10031) is True  # the box streamed on; the link dropped 1001 records
    assert counters(tracker) == (1001, 0, 0)
    assert feed(tracker, [1, 2]) == [True, True]  # then the re-sent start's stream from 1
    assert counters(tracker) == (1001, 0, 1)


def test_a_new_stream_after_a_start_counts_nothing_of_the_old_one():
    tracker = SequenceTracker()
    feed(tracker, range(1, 500))
    tracker.expect_restart()
    assert feed(tracker, [1, 2, 3]) == [True] * 3
    assert counters(tracker) == (0, 0, 0)
