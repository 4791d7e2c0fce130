"""RDT fuzz campaigns for the chaos report (issue #15 item 6): ≥ 10 000 malformed datagrams at
the simulated Net F/T box and at the client over loopback, with the campaigns of
``test/rdt/test_rdt_fuzz.py`` (``kinova_safe_compliance.rdt.fuzz``).

Figures (``chaos_report``): malformed datagrams survived, how many of them the target counted
under the cause the protocol oracle names, and whether it still works afterwards.
"""

from __future__ import annotations

import pytest

from kinova_safe_compliance.rdt.fuzz import fuzz_box, fuzz_client

pytestmark = pytest.mark.chaos

MALFORMED = 10_000
BUDGET_S = 10.0


def _add(chaos_report, fault: str, result, works: str, value: str = "yes") -> None:
    """The campaign's rows: survived, accounted per cause, still working, time."""
    counted = sum(result.counted.get(cause, 0) for cause in result.expected
                  if cause != "takeovers_refused")
    chaos_report.add(fault, "malformed datagrams survived", f"{result.invalid}", f">= {MALFORMED}",
                     result.invalid >= MALFORMED)
    chaos_report.add(fault, "counted under the oracle's cause", f"{counted} of {result.invalid}",
                     "all, cause by cause", result.accounted)
    checks = all(result.checks.values())
    chaos_report.add(fault, works, value if checks else "; ".join(result.failures()), value, checks)
    chaos_report.add(fault, "campaign time", f"{result.seconds:.2f} s", f"< {BUDGET_S:.0f} s",
                     result.seconds < BUDGET_S)


@pytest.mark.parametrize("allow_takeover", [True, False])
def test_rdt_fuzz_box(chaos_report, allow_takeover):
    result = fuzz_box(MALFORMED, seed=15, allow_takeover=allow_takeover)
    fault = "RDT fuzz: box" + ("" if allow_takeover else " (allow_takeover false)")
    _add(chaos_report, fault, result, "then a valid start streams the true wrench")
    assert result.ok and result.invalid >= MALFORMED, result.failures()


def test_rdt_fuzz_client(chaos_report):
    result = fuzz_client(MALFORMED, seed=15)
    decoded = result.figures["valid records decoded exactly"]  # "k of k": one after each chunk
    _add(chaos_report, "RDT fuzz: client", result, "the next valid record decoded exactly", decoded)
    assert result.ok and result.invalid >= MALFORMED, result.failures()
