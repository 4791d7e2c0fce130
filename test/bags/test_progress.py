"""When the recorder reports its progress: every 10 ms of stamps while busy, and once caught up."""

import pytest

from kinova_safe_compliance.bags.progress import PROGRESS_EVERY_NS, ProgressReport

MS = 1_000_000  # [ns]


def test_the_first_stamp_is_reported_at_once_then_every_10_ms_of_stamps_while_busy():
    report = ProgressReport()
    assert PROGRESS_EVERY_NS == 10 * MS
    assert report.due(caught_up=True) is None and not report.pending  # nothing written yet
    report.written(0)
    assert report.due(caught_up=False) == 0
    reported = []
    for k in range(1, 31):
        report.written(k * MS)
        reported.append(report.due(caught_up=False))
    assert [r for r in reported if r is not None] == [10 * MS, 20 * MS, 30 * MS]


def test_a_recorder_that_has_caught_up_reports_what_it_has_not_yet():
    report = ProgressReport()
    report.written(0)
    report.due(caught_up=False)
    report.written(3 * MS)
    assert report.pending and report.due(caught_up=False) is None  # busy, 3 ms since the last report
    assert report.due(caught_up=True) == 3 * MS  # caught up: the driver may be holding for it
    assert not report.pending and report.due(caught_up=True) is None  # reported once


def test_a_recorder_left_running_into_a_new_run_reports_the_new_runs_stamps():
    report = ProgressReport()
    report.written(5000 * MS)
    assert report.due(caught_up=True) == 5000 * MS
    report.written(0)  # the next run's state 0: a driver holding at 50 ms must hear of it
    assert report.due(caught_up=True) == 0


def test_reports_must_be_apart():
    with pytest.raises(ValueError, match="at least 1 ns"):
        ProgressReport(0)
