"""RejectionCounts: rejected inputs per input and cause, and at most one log line a period."""

from kinova_safe_compliance.errors import KinovaSafeComplianceError
from kinova_safe_compliance.rejections import RejectionCounts


def test_counts_per_input_and_cause_and_logs_once_a_period():
    counts = RejectionCounts(log_period_s=1.0)
    lines = [counts.reject("/a", KinovaSafeComplianceError("bad bytes", cause="undecodable"), t)
             for t in (0.0, 0.2, 0.9, 1.0, 1.5)]
    assert [line is not None for line in lines] == [True, False, False, True, False]
    assert lines[3] == "/a: rejected (4 so far): bad bytes"
    assert counts.reject("/b", KinovaSafeComplianceError("nan"), 1.5) == "/b: rejected (1 so far): nan"
    counts.count("/a", "names")
    assert (counts.get("/a", "undecodable"), counts.get("/a", "names"), counts.total("/a"), counts.total()) == (
        5, 1, 6, 7)
    assert counts.key_values() == {"rejected /a names": "1", "rejected /a undecodable": "5",
                                   "rejected /b invalid": "1"}


def test_an_error_without_a_cause_counts_as_invalid():
    counts = RejectionCounts()
    counts.reject("/a", ValueError("x"), 0.0)
    assert counts.get("/a", "invalid") == 1
