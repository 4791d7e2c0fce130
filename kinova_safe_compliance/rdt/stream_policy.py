"""When an RDT client starts, re-sends and judges its stream, and what it says about it.

The ``wrench_publisher`` node's decisions about the link to an F/T box, made here from times
and counts alone (no ROS, no socket, no clock of its own: every method takes ``now`` [s,
monotonic]) so that each transition is tested with numbers. The node sends the requests, reads
the socket and logs the lines returned here.

* Start gate. With ``min_subscribers > 0`` the first start request waits until that many
  subscribers are matched on the wrench topic: a best-effort sample published before a subscriber
  matched is lost to it, and in lockstep the estimator and a recorder must both get the first
  wrench. Silence is counted from the start request; the gate stays open once opened.
* Silence. No record for ``timeout`` (wall time, because a silent box carries no stamp) is
  silence, unless datagrams are waiting (a busy reader, not a silent box); the start request is
  then re-sent every ``timeout``, so the client reconnects by itself when the start was lost or
  the box rebooted.
* Link events, one log line each, once per event: "no box at ADDR" when the client counted a new
  ICMP destination-unreachable error and no record came since; "no record from ADDR" on silence
  before any record; "lost the stream from ADDR" on silence after records (counted in
  ``streams_lost``); "records from ADDR" when records arrive after any of these (and at the
  first record).
* After a loss. A real box streams only to the newest requester, so when another client takes
  the stream this one just sees silence and takes it back with its re-sent start. The first
  record after that tells what happened (:func:`after_loss`): rdt_sequence going on means the
  records were lost on the way; a new stream with ft_sequence (never reset by a start) further on
  means the box went on running (another client's start, or a stop); ft_sequence going back
  means it rebooted.
"""

from __future__ import annotations

import dataclasses
import enum

from kinova_safe_compliance.rdt.status import StatusLevel

__all__ = ["Link", "LinkEvent", "StreamPolicy", "StreamRates", "after_loss", "silence_reason"]

_U32 = 2**32


class Link(str, enum.Enum):
    """The link to the box, as the node's diagnostics report it (``link``)."""

    HOLDING = "holding"      # the start gate waits for subscribers
    STARTING = "starting"    # start sent, no record yet
    STREAMING = "streaming"
    SILENT = "silent"        # silence before any record
    LOST = "lost"            # silence after records
    NO_BOX = "no_box"        # ICMP destination unreachable, no record since


@dataclasses.dataclass(frozen=True)
class LinkEvent:
    """A change of the link and the one line to log about it (``warning``: a log level)."""

    link: Link
    line: str
    warning: bool


class StreamPolicy:
    """The start gate, silence and link events of one RDT client; see the module docstring.

    Args:
        sensor: ``address:port`` of the box, for the log lines.
        min_subscribers: subscribers to wait for before the first start (0: start at once).
        now: the creation time [s]; silence is counted from it until the first start.
        topic: the wrench topic whose subscribers the gate counts, for the log lines.
    """

    def __init__(self, sensor: str, min_subscribers: int, now: float, topic: str = "the wrench topic"):
        self.sensor, self.min_subscribers, self.topic = sensor, min_subscribers, topic
        self.holding = min_subscribers > 0
        self.link = Link.HOLDING if self.holding else Link.STARTING
        self.silent = False
        self.streams_lost = 0
        self.last_record_time = self.last_start_time = now
        self._unreachable_seen = 0  # the client's ICMP error count at the last judgement
        self._newest: tuple[int, int] | None = None  # (rdt_sequence, ft_sequence) of the newest record
        self._loss: tuple[int, int, float] | None = None  # the newest record's, and when, at the loss

    # --- the start gate ---------------------------------------------------------------------

    def holding_line(self) -> str:
        """The line to log at creation while the gate holds the stream."""
        return f"holding the stream until {self.min_subscribers} subscribers are matched on {self.topic}"

    def open_gate(self, matched: int, now: float) -> str | None:
        """While holding: with ``matched`` subscribers enough, open (the caller sends the first
        start, silence counts from ``now``) and return the line to log; else None."""
        if not self.holding or matched < self.min_subscribers:
            return None
        self.holding, self.link = False, Link.STARTING
        self.last_start_time = self.last_record_time = now
        return f"{matched} subscribers matched on {self.topic}: starting the stream"

    def start_sent(self, now: float) -> None:
        """A start request went out (or was tried) at ``now``."""
        self.last_start_time = now

    # --- records ------------------------------------------------------------------------------

    def received(self, first, newest, now: float) -> LinkEvent | None:
        """Records arrived at ``now`` (``first`` and ``newest`` of them: anything with
        ``rdt_sequence`` and ``ft_sequence``); the event when they end a silence or begin the stream."""
        event = None
        if self.link is not Link.STREAMING:
            line = f"records from {self.sensor}"
            if self._loss is not None:
                rdt, ft, since = self._loss
                line += f" again after {now - since:.3f} s: {after_loss(first, rdt, ft)}"
            self.link, self._loss = Link.STREAMING, None
            event = LinkEvent(Link.STREAMING, line, warning=False)
        self.last_record_time, self._newest = now, (newest.rdt_sequence, newest.ft_sequence)
        return event

    # --- silence --------------------------------------------------------------------------------

    def quiet(self, now: float, timeout: float) -> bool:
        """Whether no record came for longer than ``timeout`` [s] (silence, if no datagram waits)."""
        return now - self.last_record_time > timeout

    def judge(self, now: float, timeout: float, quiet: bool, unreachable: int) -> tuple[LinkEvent | None, bool]:
        """The silence check at ``now``: (the link event, if any; whether to re-send the start).

        Args:
            timeout: silence_timeout_s [s].
            quiet: :meth:`quiet` held and no datagram was waiting when the caller looked.
            unreachable: the client's count of ICMP destination-unreachable errors so far.
        """
        silent = quiet and self.quiet(now, timeout)  # a record may have come in since the caller looked
        event = self._judge_link(silent, timeout, unreachable, now)
        self.silent = silent
        return event, silent and now - self.last_start_time >= timeout

    def _judge_link(self, silent: bool, timeout: float, unreachable: int, now: float) -> LinkEvent | None:
        resend = f"re-sending the start request every {timeout} s"
        if silent and self.link is Link.STREAMING:
            self.link, self.streams_lost = Link.LOST, self.streams_lost + 1
            self._loss = (*self._newest, self.last_record_time)
            return LinkEvent(Link.LOST, f"lost the stream from {self.sensor} (another client took it, or the "
                                        f"box stopped): {resend} (loss {self.streams_lost})", warning=True)
        refused, self._unreachable_seen = unreachable > self._unreachable_seen, unreachable
        if refused and self.link not in (Link.STREAMING, Link.NO_BOX):
            self.link = Link.NO_BOX
            return LinkEvent(Link.NO_BOX, f"no box at {self.sensor} (ICMP destination unreachable): {resend}",
                             warning=True)
        if silent and self.link is Link.STARTING:
            self.link = Link.SILENT
            return LinkEvent(Link.SILENT, f"no record from {self.sensor} for {timeout} s: {resend}", warning=True)
        return None

    # --- diagnostics ------------------------------------------------------------------------------

    def values(self, now: float) -> dict[str, str]:
        """The link's diagnostics values at ``now``, as strings."""
        return dict(streams_lost=str(self.streams_lost), silent=str(self.silent).lower(),
                    silent_for_s=f"{now - self.last_record_time:.3f}", sensor=self.sensor, link=self.link.value,
                    holding_for_subscribers=str(self.holding).lower())

    def assess(self, sample, values: dict, matched: int, tool_stale: bool) -> tuple[StatusLevel, str]:
        """The diagnostics' level and message: the link first, then the newest record's status,
        then the tool compensation.

        Args:
            sample: the newest record (``status``: a decoded status word), or None.
            values: the diagnostics' values (strings): ``start_requests``, ``start_failures``,
                ``unreachable``, ``silent_for_s``.
            matched: subscribers matched on the wrench topic (read while holding).
            tool_stale: tool compensation is on and no fresh gravity is known.
        """
        if self.holding:
            return StatusLevel.OK, (f"holding the stream: {matched} of {self.min_subscribers} subscribers "
                                    f"matched on {self.topic}")
        resent = f"start re-sent ({values['start_requests']} sent, {values['start_failures']} failed)"
        silent_for = values["silent_for_s"]
        if self.link is Link.NO_BOX:
            return StatusLevel.ERROR, (f"no box at {self.sensor}: {values['unreachable']} ICMP destination "
                                       f"unreachable errors; {resent}")
        if self.silent and self.link is Link.LOST:
            return StatusLevel.ERROR, (f"box silent for {silent_for} s, the stream lost (another client took it, "
                                       f"or the box stopped; {self.streams_lost} losses): {resent}")
        if self.silent:
            return StatusLevel.ERROR, f"box silent for {silent_for} s: {resent}"
        status = sample.status if sample is not None else None
        if status is not None and status.level is not StatusLevel.OK:
            withheld = "; records not published" if status.level is StatusLevel.ERROR else ""
            return status.level, f"status 0x{status.word:08x} ({', '.join(status.names)}){withheld}"
        if tool_stale:
            return StatusLevel.ERROR, "tool compensation on, no fresh gravity: records not published"
        return StatusLevel.OK, "waiting for the first record" if sample is None else "streaming"

    def __repr__(self) -> str:
        return f"StreamPolicy({self.sensor}, link={self.link.value}, streams_lost={self.streams_lost})"


class StreamRates:
    """Rates and losses between two diagnostics.

    Args:
        now: the start of the first window [s].
    """

    def __init__(self, now: float):
        self._window = (now, 0, 0, 0)

    def update(self, now: float, published: int, records: int, lost: int) -> tuple[float, float, int, float]:
        """From the totals at ``now``: (publish rate [Hz], record rate [Hz], records lost in the
        window, its length [s]); the next window starts at ``now``."""
        start, published_0, records_0, lost_0 = self._window
        elapsed = max(now - start, 1e-9)
        self._window = (now, published, records, lost)
        return (published - published_0) / elapsed, (records - records_0) / elapsed, lost - lost_0, elapsed


def silence_reason(silence_timeout_s: float, poll_period_s: float) -> str | None:
    """Why the silence timeout is too short for the poll period, or None: records are read once
    per poll period, so a timeout of two periods or less would call every pause between drains
    a silent box."""
    if silence_timeout_s <= 2.0 * poll_period_s:
        return (f"silence_timeout_s ({silence_timeout_s} s) must exceed 2 * poll_period_s ({poll_period_s} s), "
                "or every pause between drains would count as a silent box")
    return None


def after_loss(first, rdt: int, ft: int) -> str:
    """What the first record after a loss says about it (module docstring).

    Args:
        first: that record (``rdt_sequence``, ``ft_sequence``).
        rdt: rdt_sequence of the newest record before the loss.
        ft: its ft_sequence.
    """
    ft_step = (first.ft_sequence - ft) % _U32
    if ft_step >= _U32 // 2:
        return f"ft_sequence went back from {ft} to {first.ft_sequence}, so the box restarted"
    if ft_step == 0:
        return "ft_sequence unchanged: the box has not sampled since (a paused simulator)"
    if first.rdt_sequence != 1 and 0 < (first.rdt_sequence - rdt) % _U32 < _U32 // 2:
        return (f"the same stream went on (rdt_sequence {rdt} to {first.rdt_sequence}): "
                "its records were lost on the way")
    return (f"a new stream (rdt_sequence {first.rdt_sequence}) from the re-sent start; "
            f"ft_sequence +{ft_step}, so the box went on running: another client's start "
            "or a stop had ended the stream")
