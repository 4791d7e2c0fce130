"""When the lockstep driver publishes, republishes, steps without a command, or gives up.

In lockstep the driver steps only when the command answering the current state arrives. Around
that rule sit four timed decisions, made here from the time alone (no ROS, no clock of its
own: every method takes ``now`` [s, monotonic]) so that each transition is tested with numbers:

* Start gate. State 0 is published once the graph is ready (the node's test: joint-state
  subscribers matched and, with the F/T box on, a client streaming) and has stayed ready for
  ``settle_s``, or ``start_gate_s`` after creation whatever the graph. The counts are this side
  of each match, so the settle time covers the other side's: a recorder whose side came a few
  ms later lost states 0-8 without it.
* Republishing. Until the first answering command, the state awaiting it is republished every
  ``republish_s`` (with its F/T record): a best-effort reader whose side of the match came late
  missed the first message, and an estimator that fused state 0 without its wrench made the
  replay of a bag differ from the live run at every step.
* Give-up. State 0 unanswered for ``start_timeout_s`` ends the driver (exit code 2) instead of
  republishing for ever.
* Timeout. Once answered, a state unanswered for ``timeout_s`` (dynamic, passed at each tick) is
  stepped without a command (the node counts it as missed).

:class:`RecorderPace` adds one rule to stepping: an answered state waits while a recorder that
reports its progress is too far behind. The 1 kHz topics are best effort, and the lockstep graph
runs as fast as its nodes can; a recorder starved of CPU for a few hundred steps would lose
samples, and a bag with a gap no longer replays. Held back, it loses none, and the run's steps
are the same ones, only later.
"""

from __future__ import annotations

import enum
import math

__all__ = ["GateAction", "LockstepGate", "RecorderPace"]


class GateAction(enum.Enum):
    """What the driver does after a :meth:`LockstepGate.tick`."""

    NOTHING = "nothing"
    PUBLISH_FIRST = "publish_first"   # the gate opened: apply due scenario actions, publish state 0
    REPUBLISH = "republish"           # the awaited state again, with its F/T record
    STEP_WITHOUT_COMMAND = "step"     # the answer is late: one step with no command (missed)
    GIVE_UP = "give_up"               # state 0 never answered: stop with exit code 2


class LockstepGate:
    """The lockstep start gate and watch of the ``gen3_driver`` node; see the module docstring.

    Args:
        created: when the node was created [s].
        settle_s: how long the graph must stay ready before state 0 [s].
        start_timeout_s: state 0 unanswered this long gives up [s].
        start_gate_s: state 0 is published this long after ``created`` whatever the graph [s].
        republish_s: period of republishing the state awaiting its first answer [s].
    """

    def __init__(self, created: float, settle_s: float, start_timeout_s: float,
                 start_gate_s: float = 10.0, republish_s: float = 0.1):
        self.settle_s, self.start_timeout_s = settle_s, start_timeout_s
        self.start_gate_s, self.republish_s = start_gate_s, republish_s
        self.started = self.answered = self.gave_up = False
        self.started_at = math.inf  # when state 0 was first published [s]
        self._created = created
        self._ready_since: float | None = None  # the graph has been ready since then [s]
        self._waiting_since = created  # the awaited state was (re)published then [s]

    def tick(self, now: float, graph_ready: bool, timeout_s: float) -> GateAction:
        """The decision at ``now``; ``graph_ready`` matters only before the start."""
        if self.gave_up:
            return GateAction.NOTHING
        if not self.started:
            return self._gate(now, graph_ready)
        waited = now - self._waiting_since
        if not self.answered:
            if now - self.started_at > self.start_timeout_s:
                self.gave_up = True
                return GateAction.GIVE_UP
            if waited > self.republish_s:
                self._waiting_since = now
                return GateAction.REPUBLISH
            return GateAction.NOTHING
        if waited > timeout_s:
            return GateAction.STEP_WITHOUT_COMMAND
        return GateAction.NOTHING

    def _gate(self, now: float, graph_ready: bool) -> GateAction:
        if not graph_ready:
            self._ready_since = None
        elif self._ready_since is None:
            self._ready_since = now
        settled = self._ready_since is not None and now - self._ready_since >= self.settle_s
        if not (settled or now - self._created > self.start_gate_s):
            return GateAction.NOTHING
        self.started, self.started_at, self._waiting_since = True, now, now
        return GateAction.PUBLISH_FIRST

    def published(self, now: float) -> None:
        """A state was published at ``now``: its answer is awaited from then."""
        self._waiting_since = now

    def on_answer(self) -> bool:
        """A command answering the awaited state arrived: whether to step with it."""
        if not self.started:
            return False
        self.answered = True
        return True

    def __repr__(self) -> str:
        phase = ("gave up" if self.gave_up else "answered" if self.answered
                 else "started" if self.started else "gated")
        return f"LockstepGate({phase}, settle_s={self.settle_s}, start_timeout_s={self.start_timeout_s})"


class RecorderPace:
    """Whether the state awaiting its step may step, given the recorder's progress.

    Args:
        lag_ns: how far the recorder may be behind the state [ns of simulation time]; 0: never
            hold.
    """

    def __init__(self, lag_ns: int):
        if lag_ns < 0:
            raise ValueError(f"the recorder's lag must be >= 0 ns, not {lag_ns}")
        self.lag_ns = lag_ns
        self.written_ns: int | None = None  # the stamp of the recorder's last report [ns]

    def progress(self, stamp_ns: int) -> None:
        """The recorder reports the joint state it wrote last, stamped ``stamp_ns`` (reports come
        in order, over a reliable topic)."""
        self.written_ns = stamp_ns

    def behind(self, state_ns: int) -> bool:
        """Whether the recorder is more than ``lag_ns`` behind the state stamped ``state_ns``
        (before its first report, it counts as behind every state past ``lag_ns``)."""
        if self.lag_ns == 0:
            return False
        written = -1 if self.written_ns is None else self.written_ns
        return state_ns - written > self.lag_ns

    def __repr__(self) -> str:
        return f"RecorderPace(lag_ns={self.lag_ns}, written_ns={self.written_ns})"
