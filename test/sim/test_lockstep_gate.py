"""The lockstep gate's decisions, one transition per test, with times in seconds (no DDS), and
the recorder's pace, with stamps in ns."""

import pytest

from kinova_safe_compliance.sim.lockstep_gate import GateAction, LockstepGate, RecorderPace

NOTHING, FIRST, AGAIN = GateAction.NOTHING, GateAction.PUBLISH_FIRST, GateAction.REPUBLISH
STEP, GIVE_UP = GateAction.STEP_WITHOUT_COMMAND, GateAction.GIVE_UP
TIMEOUT = 0.5  # [s] lockstep_timeout_s


def gate(settle=0.5, start_timeout=60.0) -> LockstepGate:
    return LockstepGate(created=100.0, settle_s=settle, start_timeout_s=start_timeout)


def started(at=100.0) -> LockstepGate:
    g = gate(settle=0.0)
    assert g.tick(at, True, TIMEOUT) is FIRST
    g.published(at)
    return g


def test_state_0_waits_for_the_graph_to_stay_ready_for_the_settle_time():
    g = gate(settle=0.5)
    assert g.tick(100.1, False, TIMEOUT) is NOTHING
    assert g.tick(100.2, True, TIMEOUT) is NOTHING   # ready since 100.2
    assert g.tick(100.69, True, TIMEOUT) is NOTHING  # held 0.49 s
    assert g.tick(100.7, True, TIMEOUT) is FIRST     # held 0.5 s
    assert g.started and g.started_at == 100.7 and not g.answered


def test_a_graph_that_stops_being_ready_starts_the_settle_time_again():
    g = gate(settle=0.5)
    assert g.tick(100.0, True, TIMEOUT) is NOTHING
    assert g.tick(100.4, False, TIMEOUT) is NOTHING  # a subscriber went away
    assert g.tick(100.5, True, TIMEOUT) is NOTHING   # ready again since 100.5
    assert g.tick(100.9, True, TIMEOUT) is NOTHING   # 0.9 s after the first readiness, 0.4 s held
    assert g.tick(101.0, True, TIMEOUT) is FIRST


def test_with_no_settle_time_state_0_goes_out_at_the_first_ready_tick():
    assert gate(settle=0.0).tick(100.001, True, TIMEOUT) is FIRST


def test_state_0_goes_out_after_10_s_even_if_the_graph_never_is_ready():
    g = gate()
    assert g.tick(110.0, False, TIMEOUT) is NOTHING  # exactly 10 s: not yet
    assert g.tick(110.001, False, TIMEOUT) is FIRST
    assert g.started_at == 110.001


def test_state_0_is_republished_every_0_1_s_until_answered():
    g = started(at=100.0)
    assert g.tick(100.1, False, TIMEOUT) is NOTHING  # 0.1 s: not more than the period
    assert g.tick(100.101, False, TIMEOUT) is AGAIN
    assert g.tick(100.2, False, TIMEOUT) is NOTHING  # counted from the republish
    assert g.tick(100.202, False, TIMEOUT) is AGAIN


def test_no_step_without_a_command_before_the_first_answer():
    g = started(at=100.0)
    assert all(g.tick(100.0 + k * 0.05, False, 0.001) in (NOTHING, AGAIN) for k in range(1, 40))


def test_the_first_answer_steps_and_ends_the_republishing():
    g = started(at=100.0)
    assert g.on_answer() and g.answered
    g.published(100.01)  # state 1
    assert g.tick(100.2, False, TIMEOUT) is NOTHING  # no republish once answered


def test_an_answer_before_the_start_does_not_step():
    g = gate()
    assert not g.on_answer() and not g.answered


def test_unanswered_state_0_gives_up_after_the_start_timeout_once():
    g = gate(settle=0.0, start_timeout=2.0)
    assert g.tick(100.0, True, TIMEOUT) is FIRST
    g.published(100.0)
    actions = [g.tick(100.0 + k / 1000, False, TIMEOUT) for k in range(1, 2001)]  # 1 ms ticks to 102.0
    assert GIVE_UP not in actions and actions.count(AGAIN) == 19  # every 101 ms: 2000 // 101
    assert g.tick(102.001, False, TIMEOUT) is GIVE_UP
    assert g.gave_up and g.tick(102.1, False, TIMEOUT) is NOTHING  # said once


def test_after_the_first_answer_a_late_command_is_stepped_without_after_the_timeout():
    g = started(at=100.0)
    g.on_answer()
    g.published(100.001)  # state 1, awaiting its command
    assert g.tick(100.501, False, TIMEOUT) is NOTHING  # waited exactly 0.5 s
    assert g.tick(100.502, False, TIMEOUT) is STEP
    g.published(100.502)  # the node stepped and published state 2
    assert g.tick(100.9, False, TIMEOUT) is NOTHING
    assert g.tick(101.003, False, TIMEOUT) is STEP


def test_the_timeout_is_read_at_each_tick():
    g = started(at=100.0)
    g.on_answer()
    g.published(100.0)
    assert g.tick(100.2, False, TIMEOUT) is NOTHING
    assert g.tick(100.2, False, 0.1) is STEP  # lockstep_timeout_s set to 0.1 s live


def test_no_give_up_once_answered():
    g = gate(settle=0.0, start_timeout=1.0)
    g.tick(100.0, True, TIMEOUT)
    g.on_answer()
    g.published(105.0)
    assert g.tick(105.1, False, TIMEOUT) is NOTHING


@pytest.mark.parametrize(("phase", "make"), [
    ("gated", gate), ("started", started),
])
def test_repr_names_the_phase(phase, make):
    assert phase in repr(make())


MS = 1_000_000  # [ns]


def test_a_pace_of_zero_never_holds():
    pace = RecorderPace(0)
    assert not pace.behind(10_000 * MS)


def test_the_pace_holds_a_state_more_than_the_lag_past_the_recorder():
    pace = RecorderPace(50 * MS)
    assert not pace.behind(0) and not pace.behind(49 * MS)  # no report yet: counted from before state 0
    assert pace.behind(50 * MS)
    pace.progress(20 * MS)
    assert not pace.behind(70 * MS) and pace.behind(71 * MS)
    pace.progress(60 * MS)
    assert not pace.behind(110 * MS) and pace.behind(111 * MS)


def test_a_negative_lag_is_refused():
    with pytest.raises(ValueError, match=">= 0 ns"):
        RecorderPace(-1)
