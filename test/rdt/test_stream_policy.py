"""The RDT stream policy: start gate, silence, re-sent starts, link events and their log lines,
the classification after a loss, and the diagnostics' verdict; times in seconds, no DDS."""

from typing import NamedTuple

import pytest

from kinova_safe_compliance.rdt import Link, StatusLevel, StreamPolicy, StreamRates, after_loss
from kinova_safe_compliance.rdt.stream_policy import silence_reason

SENSOR = "10.0.0.2:49152"
TIMEOUT = 0.1  # [s] silence_timeout_s
RESEND = f"re-sending the start request every {TIMEOUT} s"


class Status(NamedTuple):  # what the policy reads of a DecodedStatus
    word: int
    level: StatusLevel
    names: tuple = ()


class Record(NamedTuple):  # what the policy reads of an RdtSample
    rdt_sequence: int
    ft_sequence: int
    status: Status = Status(0, StatusLevel.OK)


def streaming(now=0.0, record=Record(10, 70)) -> StreamPolicy:
    policy = StreamPolicy(SENSOR, 0, now, "/ft_sensor/wrench")
    policy.start_sent(now)
    policy.received(record, record, now)
    return policy


VALUES = {"start_requests": "3", "start_failures": "1", "unreachable": "2", "silent_for_s": "0.250"}


# --- the start gate ----------------------------------------------------------------------------

def test_without_min_subscribers_the_gate_is_open_from_the_start():
    policy = StreamPolicy(SENSOR, 0, 5.0)
    assert not policy.holding and policy.link is Link.STARTING
    assert policy.open_gate(0, 5.0) is None


def test_the_gate_opens_once_enough_subscribers_match_and_silence_counts_from_then():
    policy = StreamPolicy(SENSOR, 2, 0.0, "/ft_sensor/wrench")
    assert policy.holding and policy.link is Link.HOLDING
    assert policy.holding_line() == "holding the stream until 2 subscribers are matched on /ft_sensor/wrench"
    assert policy.open_gate(1, 3.0) is None and policy.holding
    assert policy.open_gate(2, 4.0) == "2 subscribers matched on /ft_sensor/wrench: starting the stream"
    assert not policy.holding and policy.link is Link.STARTING
    assert (policy.last_start_time, policy.last_record_time) == (4.0, 4.0)
    assert not policy.quiet(4.1, TIMEOUT) and policy.quiet(4.1001, TIMEOUT)
    assert policy.open_gate(0, 5.0) is None and not policy.holding  # it stays open


# --- silence and re-sent starts ----------------------------------------------------------------

def test_no_record_for_the_timeout_is_silence_once_and_the_start_is_re_sent_every_timeout():
    policy = StreamPolicy(SENSOR, 0, 0.0)
    policy.start_sent(0.0)
    assert policy.judge(0.1, TIMEOUT, policy.quiet(0.1, TIMEOUT), 0) == (None, False)  # exactly 0.1 s
    event, resend = policy.judge(0.12, TIMEOUT, True, 0)
    assert event.link is Link.SILENT and event.warning and resend and policy.silent
    assert event.line == f"no record from {SENSOR} for {TIMEOUT} s: {RESEND}"
    policy.start_sent(0.12)
    assert policy.judge(0.2, TIMEOUT, True, 0) == (None, False)  # 0.08 s since the re-send
    assert policy.judge(0.22, TIMEOUT, True, 0) == (None, True)  # said once, re-sent again


def test_waiting_datagrams_are_no_silence():
    policy = StreamPolicy(SENSOR, 0, 0.0)
    assert policy.judge(1.0, TIMEOUT, False, 0) == (None, False) and not policy.silent


def test_a_record_taken_since_the_caller_looked_ends_the_silence_before_it_is_judged():
    policy = streaming(now=0.0)
    quiet = policy.quiet(0.5, TIMEOUT)
    policy.received(Record(11, 77), Record(11, 77), 0.45)  # the reader, between the two looks
    assert policy.judge(0.5, TIMEOUT, quiet, 0) == (None, False) and policy.link is Link.STREAMING


def test_the_first_record_is_logged_once():
    policy = StreamPolicy(SENSOR, 0, 0.0)
    event = policy.received(Record(1, 7), Record(3, 21), 0.01)
    assert (event.link, event.line, event.warning) == (Link.STREAMING, f"records from {SENSOR}", False)
    assert policy.received(Record(4, 28), Record(4, 28), 0.02) is None
    assert policy.last_record_time == 0.02


# --- no box ------------------------------------------------------------------------------------

def test_an_icmp_error_before_any_record_says_no_box_once():
    policy = StreamPolicy(SENSOR, 0, 0.0)
    event, _ = policy.judge(0.02, TIMEOUT, False, 1)
    assert event.link is Link.NO_BOX and event.line == f"no box at {SENSOR} (ICMP destination unreachable): {RESEND}"
    assert policy.judge(0.2, TIMEOUT, True, 2) == (None, True)  # a new error, silent: no second line
    assert policy.received(Record(1, 7), Record(1, 7), 0.3).line == f"records from {SENSOR}"


def test_icmp_errors_counted_before_are_no_news():
    policy = StreamPolicy(SENSOR, 0, 0.0)
    policy.judge(0.02, TIMEOUT, False, 1)
    policy.received(Record(1, 7), Record(1, 7), 0.03)
    assert policy.judge(0.04, TIMEOUT, False, 1) == (None, False) and policy.link is Link.STREAMING


def test_while_streaming_an_icmp_error_changes_nothing():
    policy = streaming()
    assert policy.judge(0.05, TIMEOUT, False, 3) == (None, False) and policy.link is Link.STREAMING


# --- lost and again ----------------------------------------------------------------------------

def test_silence_after_records_is_a_loss_counted_and_said_once():
    policy = streaming(now=1.0, record=Record(10, 70))
    event, resend = policy.judge(1.2, TIMEOUT, True, 0)
    assert event.link is Link.LOST and resend and policy.streams_lost == 1
    assert event.line == (f"lost the stream from {SENSOR} (another client took it, or the box stopped): "
                          f"{RESEND} (loss 1)")
    policy.start_sent(1.2)
    assert policy.judge(1.31, TIMEOUT, True, 0) == (None, True)  # no second line
    again = policy.received(Record(11, 77), Record(12, 84), 1.5)
    assert again.line == (f"records from {SENSOR} again after 0.500 s: the same stream went on "
                          "(rdt_sequence 10 to 11): its records were lost on the way")
    assert policy.judge(1.7, TIMEOUT, True, 0)[0].line.endswith("(loss 2)")  # newest: (12, 84)
    assert "rdt_sequence 12 to 13" in policy.received(Record(13, 91), Record(13, 91), 1.8).line


def test_a_box_gone_after_a_loss_says_no_box_and_the_reboot_is_told():
    policy = streaming(now=1.0, record=Record(10, 70))
    policy.judge(1.2, TIMEOUT, True, 0)  # lost
    event, resend = policy.judge(1.4, TIMEOUT, True, 1)  # the re-sent start came back unreachable
    assert event.link is Link.NO_BOX and event.line.startswith(f"no box at {SENSOR}") and resend
    assert policy.judge(1.6, TIMEOUT, True, 2) == (None, True) and policy.streams_lost == 1
    again = policy.received(Record(1, 0), Record(1, 0), 2.0)
    assert again.line == (f"records from {SENSOR} again after 1.000 s: ft_sequence went back from 70 to 0, "
                          "so the box restarted")


@pytest.mark.parametrize(("first", "told"), [
    (Record(1, 7), "ft_sequence went back from 700 to 7, so the box restarted"),
    (Record(1, 700), "ft_sequence unchanged: the box has not sampled since (a paused simulator)"),
    (Record(101, 707), "the same stream went on (rdt_sequence 100 to 101): its records were lost on the way"),
    (Record(1, 770), "a new stream (rdt_sequence 1) from the re-sent start; ft_sequence +70, so the box "
                     "went on running: another client's start or a stop had ended the stream"),
    (Record(5, 770), "a new stream (rdt_sequence 5) from the re-sent start; ft_sequence +70, so the box "
                     "went on running: another client's start or a stop had ended the stream"),  # 5 < 100
])
def test_the_first_record_after_a_loss_tells_what_happened(first, told):
    assert after_loss(first, 100, 700) == told


def test_sequences_are_compared_across_the_u32_rollover():
    assert after_loss(Record(2, 5), 2**32 - 1, 2**32 - 3).startswith("the same stream went on")
    assert after_loss(Record(1, 2**32 - 10), 50, 5).startswith("ft_sequence went back")


# --- diagnostics -------------------------------------------------------------------------------

def test_the_verdict_names_the_link_first():
    holding = StreamPolicy(SENSOR, 2, 0.0, "/ft_sensor/wrench")
    assert holding.assess(None, VALUES, 1, True) == (
        StatusLevel.OK, "holding the stream: 1 of 2 subscribers matched on /ft_sensor/wrench")
    no_box = StreamPolicy(SENSOR, 0, 0.0)
    no_box.judge(0.01, TIMEOUT, False, 2)
    assert no_box.assess(None, VALUES, 0, False) == (
        StatusLevel.ERROR, f"no box at {SENSOR}: 2 ICMP destination unreachable errors; "
                           "start re-sent (3 sent, 1 failed)")
    lost = streaming()
    lost.judge(0.5, TIMEOUT, True, 0)
    assert lost.assess(Record(10, 70), VALUES, 0, False) == (
        StatusLevel.ERROR, "box silent for 0.250 s, the stream lost (another client took it, or the box "
                           "stopped; 1 losses): start re-sent (3 sent, 1 failed)")
    silent = StreamPolicy(SENSOR, 0, 0.0)
    silent.judge(0.5, TIMEOUT, True, 0)
    assert silent.assess(None, VALUES, 0, False) == (
        StatusLevel.ERROR, "box silent for 0.250 s: start re-sent (3 sent, 1 failed)")


def test_the_verdict_then_names_the_status_the_tool_and_the_stream():
    policy = streaming()
    saturated = Record(10, 70, Status(0x80020000, StatusLevel.ERROR, ("saturated",)))
    warn = Record(10, 70, Status(0x2, StatusLevel.WARN, ("latched",)))
    assert policy.assess(saturated, VALUES, 0, False) == (
        StatusLevel.ERROR, "status 0x80020000 (saturated); records not published")
    assert policy.assess(warn, VALUES, 0, True) == (StatusLevel.WARN, "status 0x00000002 (latched)")
    assert policy.assess(Record(10, 70), VALUES, 0, True) == (
        StatusLevel.ERROR, "tool compensation on, no fresh gravity: records not published")
    assert policy.assess(Record(10, 70), VALUES, 0, False) == (StatusLevel.OK, "streaming")
    assert StreamPolicy(SENSOR, 0, 0.0).assess(None, VALUES, 0, False) == (
        StatusLevel.OK, "waiting for the first record")


def test_the_link_values_are_strings():
    policy = streaming(now=1.0)
    assert policy.values(1.25) == {"streams_lost": "0", "silent": "false", "silent_for_s": "0.250",
                                   "sensor": SENSOR, "link": "streaming", "holding_for_subscribers": "false"}


def test_rates_and_losses_per_window():
    rates = StreamRates(10.0)
    assert rates.update(11.0, 990, 1000, 2) == (990.0, 1000.0, 2, 1.0)
    assert rates.update(11.5, 1490, 1500, 2) == (1000.0, 1000.0, 0, 0.5)


@pytest.mark.parametrize(("silence", "poll", "refused"), [(0.1, 0.0, False), (0.1, 0.05, True), (0.1, 0.049, False)])
def test_the_silence_timeout_must_exceed_two_poll_periods(silence, poll, refused):
    reason = silence_reason(silence, poll)
    assert (reason is not None) == refused
    if refused:
        assert reason.startswith("silence_timeout_s (0.1 s) must exceed 2 * poll_period_s (0.05 s)")


def test_repr_names_the_link():
    assert repr(streaming()) == f"StreamPolicy({SENSOR}, link=streaming, streams_lost=0)"
