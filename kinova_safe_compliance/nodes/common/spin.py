"""The 1 kHz loop: a node's hot subscriptions on one persistent wait set, the rest on the executor.

rclpy's ``SingleThreadedExecutor`` rebuilds its wait set over every entity of every node on each
wait (≈ 0.2 ms here), so a node answering 1000 messages a second spends most of its time there:
with the whole graph on it, 7 % of the driver's ticks found a fresh command, and the driver alone
used 96 % of a core (71 % on this loop). :class:`FastLoop` instead
waits on the few subscriptions that carry the 1 kHz traffic with one wait set kept for the whole
run (rclpy's low-level ``WaitSet``), takes and handles their messages itself, calls the nodes'
own deadlines (the driver's step), and lets the executor handle everything else (parameter
services, timers, /clock, /sim requests) with a non-blocking ``spin_once`` every
``housekeeping_period_s``. One thread does it all, so the nodes need no locks.

A node takes part through five optional attributes:

* ``hot_subscriptions``: subscriptions created with :data:`LOOP_OWNED` as callback group (the
  executor then leaves them alone: that group never lets it execute) — see :func:`hot_group`;
* ``hot_publishers``: :class:`HotPublisher` s of the 1 kHz topics it publishes from the loop;
* ``loop_deadline()``: monotonic time [s] of its next deadline, or ``None``;
* ``on_loop_deadline()``: called once that time has come;
* ``poll_on_loop()``: called once when the loop is made; returns a function the loop then calls on
  each turn, after the deadlines and their deliveries (the wrench publisher drains its socket
  there instead of in a thread of its own).

In-process delivery. When nodes share one loop (``bringup --composed``), a hot publisher whose
topic has hot subscriptions in the same loop hands them its CDR bytes directly, like rclcpp's
intra-process communication: one queue per subscription, in order, which the loop empties before
it waits again, always serving the first subscription (in node order) that has something, so the
controller's command reaches the driver before the estimator takes the state that caused it
(``bringup --composed`` puts the controller first). DDS then carries the message only when someone outside the loop subscribes too
(``get_subscription_count`` counts more than the loop's own); the copy DDS also brings to the
loop's own subscriptions is recognised by its bytes and dropped. Through DDS each such message
cost the process a publish, a take and a wake-up per subscription, ~0.3 ms of the composed
graph's 1 ms step (``scripts/bench --composed``).

``rclpy.impl.implementation_singleton`` is internal API, stable for the pinned rclpy only; it is
used here and nowhere else, and ``spin_mode: executor`` (the standard executor for everything, the
nodes' deadlines on timers: :func:`run_standard`) is the fallback, tested like this loop.
"""

from __future__ import annotations

import collections
import contextlib
import time
from typing import Sequence

from rclpy.callback_groups import CallbackGroup
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.serialization import serialize_message

__all__ = ["FastLoop", "HotPublisher", "SPIN_MODES", "hot_group", "run_standard"]

SPIN_MODES = ("waitset", "executor")
# [s] services and timers wait at most this long. Each turn costs ~0.25 ms (the executor's wait
# set again): every 5 ms that was ~5 % of a core per node, and moving to 20 ms raised the graph's
# deadline hits from 0.79 to 0.95 (scripts/bench, 10 s), 170 % of the two cores instead of 185 %.
_HOUSEKEEPING_S = 0.02
_TAKE_LIMIT = 16         # messages taken from one subscription per wake-up (depth-1 QoS: 1)
_MAX_WAIT_S = 0.05       # [s] the loop looks at the context (shutdown) at least this often
_RECENT = 8              # payloads per subscription remembered to drop their DDS copies


class _LoopOwned(CallbackGroup):
    """A callback group the executor may never execute: its entities belong to the loop."""

    def can_execute(self, entity) -> bool:
        return False

    def beginning_execution(self, entity) -> bool:
        return False

    def ending_execution(self, entity) -> None:
        pass


def hot_group(spin_mode: str) -> CallbackGroup | None:
    """The callback group for a node's hot subscriptions in ``spin_mode``: the loop's own group
    for ``waitset``, ``None`` (the node's default group) for ``executor``."""
    if spin_mode not in SPIN_MODES:
        raise ValueError(f"spin_mode must be one of {SPIN_MODES}, got {spin_mode!r}")
    return _LoopOwned() if spin_mode == "waitset" else None


class HotPublisher:
    """A publisher of a 1 kHz topic that the :class:`FastLoop` it runs on may deliver in-process
    (module docstring); everything but ``publish`` is the wrapped rclpy publisher's."""

    __slots__ = ("publisher", "_local")

    def __init__(self, publisher):
        self.publisher = publisher
        self._local: tuple = ()  # ((inbox, recent payloads), ...): the loop's subscriptions' queues

    def connect(self, local) -> None:
        """Deliver to the subscriptions whose (inbox, recent payloads) deques are ``local``;
        ``()``: DDS only again."""
        self._local = tuple(local)

    def publish(self, msg) -> None:
        """Publish ``msg`` (CDR bytes or a message): to the loop's own subscriptions directly, to
        DDS when anyone else listens (or when the loop has none on this topic)."""
        local = self._local
        if not local:
            self.publisher.publish(msg)
            return
        data = msg if isinstance(msg, bytes) else serialize_message(msg)
        if self.publisher.get_subscription_count() > len(local):  # a recorder, a test, ...
            self.publisher.publish(data)
            for _, recent in local:
                recent.append(data)
        for inbox, _ in local:
            inbox.append(data)

    def __getattr__(self, name):
        return getattr(self.publisher, name)


class FastLoop:
    """Run ``nodes`` (all on ``executor``) until their context shuts down; see the module docstring.

    Args:
        nodes: the nodes; their ``hot_subscriptions`` are handled in this order on each wake-up
            (put inputs that others wait for, like τ̂e before joint states, first).
        executor: the executor the nodes were added to, for everything else.
        housekeeping_period_s: how often the executor gets a non-blocking turn [s].
    """

    def __init__(self, nodes: Sequence, executor, housekeeping_period_s: float = _HOUSEKEEPING_S):
        self._nodes = list(nodes)
        self._executor = executor
        self._period = housekeeping_period_s
        self._context = self._nodes[0].context
        self._subs = [sub for node in self._nodes for sub in getattr(node, "hot_subscriptions", ())]
        for sub in self._subs:
            if not isinstance(sub.callback_group, _LoopOwned):
                raise ValueError(f"hot subscription {sub.topic_name} must use hot_group('waitset'): "
                                 "the executor would take its messages too")
        self._timed = [node for node in self._nodes if callable(getattr(node, "loop_deadline", None))]
        # Before the publishers are connected: a node's own thread must not feed the inboxes.
        self._polls = [node.poll_on_loop() for node in self._nodes if callable(getattr(node, "poll_on_loop", None))]
        self._publishers = [pub for node in self._nodes for pub in getattr(node, "hot_publishers", ())]
        topics = {pub.topic_name for pub in self._publishers}
        local = [sub for sub in self._subs if sub.topic_name in topics and sub.raw]
        self._inboxes = [(sub, collections.deque()) for sub in local]  # in node order
        # payloads delivered in-process that DDS also carries (someone outside listens)
        self._recent = {sub: collections.deque(maxlen=_RECENT) for sub in local}
        for pub in self._publishers:
            pub.connect([(inbox, self._recent[sub]) for sub, inbox in self._inboxes
                         if sub.topic_name == pub.topic_name])

    def spin(self) -> None:
        """Loop until the context is shut down (Ctrl-C, ``try_shutdown`` by a node)."""
        with contextlib.ExitStack() as stack:
            # Held for the whole run: a handle in use cannot be destroyed under the loop.
            handles = [sub.handle for sub in self._subs]
            for handle in handles:
                stack.enter_context(handle)
            stack.enter_context(self._context.handle)
            wait_set = _rclpy.WaitSet(len(handles), 0, 0, 0, 0, 0, self._context.handle)
            pointers = [(h.pointer, sub, h) for h, sub in zip(handles, self._subs)]
            next_housekeeping = time.monotonic()
            try:
                self._run(wait_set, pointers, next_housekeeping)
            except Exception:
                if self._context.ok():
                    raise
                # Shutting down (Ctrl-C) in the middle of a take or a wait: rcl calls on a context
                # being torn down may fail halfway; that is the end of the loop, not an error.
            finally:
                for pub in self._publishers:  # what the nodes publish from now on goes by DDS
                    pub.connect(())

    def _run(self, wait_set, pointers, next_housekeeping: float) -> None:
        while self._context.ok():
            now = time.monotonic()
            wake = min([next_housekeeping, now + _MAX_WAIT_S]
                       + [t for t in (node.loop_deadline() for node in self._timed) if t is not None])
            if pointers:
                wait_set.clear_entities()
                for _, _, handle in pointers:
                    wait_set.add_subscription(handle)
                wait_set.wait(max(int((wake - now) * 1e9), 0))
                ready = wait_set.get_ready_entities("subscription")
                if ready:
                    self._take(pointers, ready)
            elif wake > now:
                time.sleep(wake - now)
            inboxes = self._inboxes
            if inboxes:
                self._deliver(inboxes)
            now = time.monotonic()
            for node in self._timed:
                due = node.loop_deadline()
                if due is not None and due <= now:
                    node.on_loop_deadline()
                    if inboxes:  # before the executor's turn: the step's messages are the hot path
                        self._deliver(inboxes)
            for poll in self._polls:
                poll()
            if inboxes:
                self._deliver(inboxes)
            if now >= next_housekeeping:
                self._executor.spin_once(timeout_sec=0.0)
                next_housekeeping = time.monotonic() + self._period
                if inboxes:
                    self._deliver(inboxes)

    @staticmethod
    def _deliver(inboxes) -> None:
        """Until every inbox is empty, one message of the first that has one (node order)."""
        while True:
            for sub, inbox in inboxes:
                if inbox:
                    sub.callback(inbox.popleft())
                    break
            else:
                return

    def _take(self, pointers, ready) -> None:
        recent = self._recent
        for pointer, sub, handle in pointers:
            if pointer not in ready:
                continue
            for _ in range(_TAKE_LIMIT):
                taken = handle.take_message(sub.msg_type, sub.raw)
                if taken is None:
                    break
                data = taken[0]
                if recent:
                    seen = recent.get(sub)
                    if seen and data in seen:  # the DDS copy of an in-process delivery
                        seen.remove(data)
                        continue
                sub.callback(data)


def run_standard(nodes: Sequence, executor) -> None:
    """The fallback: rclpy's executor for everything (a node's deadlines are then its timers)."""
    executor.spin()
