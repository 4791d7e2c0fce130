"""Fuzz campaigns: ≥ 10 000 malformed datagrams at the simulated box and at the client, over
loopback (``kinova_safe_compliance.rdt.fuzz``, shared with the chaos suite).

Each must survive them (a raise fails the test), count every one it drops under the cause the
protocol oracle names, and still work afterwards: the box streams the true wrench to a valid
start, the client returns the next valid record exactly after every chunk of garbage.
"""

import pytest

from kinova_safe_compliance.rdt import DATAGRAM_FAULTS, REQUEST_FAULTS, Device
from kinova_safe_compliance.rdt.fuzz import fuzz_box, fuzz_client

MALFORMED = 10_000
BUDGET_S = 10.0  # [s] both campaigns together take well under a second on loopback


def _report(result) -> str:
    return "; ".join(result.failures()) or "ok"


@pytest.mark.parametrize(("allow_takeover", "device"), [
    (True, Device.NET_FT), (False, Device.NET_FT), (True, Device.AXIA)])
def test_the_box_counts_every_malformed_request_and_still_streams(allow_takeover, device):
    result = fuzz_box(MALFORMED, seed=15, allow_takeover=allow_takeover, device=device)
    assert result.invalid >= MALFORMED and result.sent > result.invalid  # some mutants were valid
    assert result.ok, _report(result)
    assert sum(result.counted.values()) - result.counted["takeovers_refused"] == result.invalid
    assert all(result.expected[cause] > 0 for cause in REQUEST_FAULTS)  # every cause exercised
    assert (result.expected["takeovers_refused"] > 0) is (not allow_takeover)
    assert result.seconds < BUDGET_S


def test_the_client_counts_every_malformed_datagram_and_decodes_the_next_record():
    result = fuzz_client(MALFORMED, seed=15)
    assert result.invalid >= MALFORMED and result.sent > result.invalid  # and whole garbage records
    assert result.ok, _report(result)
    assert sum(result.counted.values()) == result.invalid
    assert all(result.expected[cause] > 0 for cause in DATAGRAM_FAULTS)
    assert result.seconds < BUDGET_S


def test_a_campaign_is_deterministic():
    first, second = fuzz_client(2000, seed=3), fuzz_client(2000, seed=3)
    assert (first.sent, first.expected) == (second.sent, second.expected)
    first, second = fuzz_box(2000, seed=3), fuzz_box(2000, seed=3)
    assert (first.sent, first.expected) == (second.sent, second.expected)


def test_a_box_that_miscounts_fails_the_campaign(monkeypatch):
    from kinova_safe_compliance.rdt import server

    monkeypatch.setitem(server._MALFORMED, "oversized", "bad_length_requests")
    result = fuzz_box(500, seed=4)
    assert not result.accounted and result.checks["a valid start streams the true wrench"]
    assert any(line.startswith("oversized: expected") for line in result.failures())
