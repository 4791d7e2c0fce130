"""A simulated ATI Net F/T (or Ethernet Axia) box that speaks RDT over UDP.

Plain Python, no threads: the simulation step loop calls :meth:`SimulatedNetFt.poll` to serve
pending requests and :meth:`SimulatedNetFt.publish` once per step with the true wrench, so one
record leaves per step (RDT rate = step rate). Behaviour follows ``ati_rdt_protocol.md`` §8.1.

No datagram makes :meth:`SimulatedNetFt.poll` raise: what does not decode as a request is
counted per cause (:data:`~kinova_safe_compliance.rdt.codec.REQUEST_FAULTS`) and ignored, as the
reference recommends for a box.
"""

from __future__ import annotations

import socket
from dataclasses import dataclass
from enum import Enum

from kinova_safe_compliance.rdt.codec import (
    MAX_BUFFER_SIZE, RDT_PORT, REQUEST_FAULTS, RdtCommand, RdtRecord, check_int, decode_request,
    encode_records)
from kinova_safe_compliance.rdt.errors import RdtError
from kinova_safe_compliance.rdt.netns import udp_socket_in
from kinova_safe_compliance.rdt.status import encode_status
from kinova_safe_compliance.rdt.transducer import Transducer
from kinova_safe_compliance.rdt.units import INT32_MAX, INT32_MIN

_C = RdtCommand
_START = {_C.START_SINGLE_BLOCK_AXIA, _C.START_REALTIME, _C.START_BUFFERED, _C.START_MULTI_UNIT}
_SUPPORTED = {  # the Net F/T manual lists 6 commands, the Axia manual 4 (0x0001 or 0x0002)
    "net_ft": {_C.STOP, _C.START_REALTIME, _C.START_BUFFERED, _C.START_MULTI_UNIT,
               _C.RESET_THRESHOLD_LATCH, _C.SET_SOFTWARE_BIAS},
    "axia": {_C.STOP, _C.START_SINGLE_BLOCK_AXIA, _C.START_REALTIME, _C.START_BUFFERED,
             _C.SET_SOFTWARE_BIAS},
}
_MALFORMED = {  # RdtError.cause of decode_request -> ServerCounters field
    "short": "short_requests", "oversized": "oversized_requests",
    "header": "bad_header_requests", "length": "bad_length_requests",
    "command": "unknown_command_requests", "destination": "bad_destination_requests",
}
assert set(_MALFORMED) == set(REQUEST_FAULTS)


class StreamMode(Enum):
    """What the box is doing."""

    IDLE = "idle"
    REALTIME = "realtime"  # one record per datagram
    BUFFERED = "buffered"  # buffer_size records per datagram


@dataclass
class ServerCounters:
    """What the box has seen and done since construction."""

    requests_served: int = 0  # well formed, supported, acted on
    records_sent: int = 0
    datagrams_sent: int = 0
    malformed_requests: int = 0  # failed to decode: the sum of the six causes below
    short_requests: int = 0  # fewer than 8 bytes
    oversized_requests: int = 0  # more than 14 bytes
    bad_header_requests: int = 0  # not 0x1234
    bad_length_requests: int = 0  # 8-14 bytes, not the size of its command (8, or 14 extended)
    unknown_command_requests: int = 0  # no such command code
    bad_destination_requests: int = 0  # extended request to port 0
    ignored_requests: int = 0  # well formed, but not supported by this device
    takeovers: int = 0  # a start from another address while streaming took the stream
    takeovers_refused: int = 0  # the same, ignored because allow_takeover is False
    socket_errors: int = 0  # failed sends (UDP drops them) and receive errors
    clients_seen: int = 0  # distinct addresses that started a stream


class SimulatedNetFt:
    """An RDT server on a non-blocking UDP socket: one client at a time, newest requester wins.

    Each start resets ``rdt_sequence`` (first record 1) and the sample budget; ``ft_sequence``
    never resets. A non-zero ``sample_count`` ends the stream after that many records, sending a
    last, partial buffered datagram if needed; a stop (from anyone) drops a partial one. Bias
    (0x0042) takes the current raw counts as the zero and the stream goes on. Replies leave from
    the bound socket to the address that sent the start.

    A start from another address while a stream runs takes the stream, as on a real box ("the
    Ethernet Axia responds to the new client"): the old client just sees silence. With
    ``allow_takeover=False`` the box keeps its client and ignores (counts) such starts, to test
    a graph without that contention; stop and bias are obeyed from anyone either way.

    Attributes:
        transducer: The sensing element (ranges, noise, offset, counts per unit, device).
        monitor_latched: Status bit 16. No monitor condition is modelled; set it to exercise a
            client. Command 0x0041 clears it.
        allow_takeover: Whether a start from another address takes a running stream.
        counters: A :class:`ServerCounters`.
    """

    def __init__(self, address: str = "127.0.0.1", port: int = RDT_PORT, *,
                 transducer: Transducer | None = None, buffer_size: int = 1,
                 ft_sequence_step: int = 7, ft_sequence_start: int = 0,
                 allow_takeover: bool = True, network_namespace: str = "") -> None:
        """Bind the socket and reset the box.

        Args:
            address: IPv4 address to bind.
            port: UDP port to bind, 0 = any free port (see :attr:`address`).
            transducer: ``None`` = a noiseless Net F/T with Mini58-like ranges and 1e6 counts/unit.
            buffer_size: Records per datagram in buffered mode (comrdtbsiz), 1..40.
            ft_sequence_step: Internal samples per :meth:`publish` (7 = 7000 Hz at a 1 ms step).
            ft_sequence_start: The internal counter before the first :meth:`publish` (u32). A
                simulator that wants the record of its step k to carry ``k * ft_sequence_step``
                starts at ``-ft_sequence_step mod 2**32``.
            allow_takeover: Whether a start from another address takes a running stream (True,
                what a real Net F/T does) or is ignored and counted in ``takeovers_refused``.
            network_namespace: The Linux network namespace the socket is made in ('' = this
                process's): a box that answers on a host of its own (:mod:`.netns`).

        Raises:
            RdtError: A parameter is out of range.
            OSError: The socket cannot be bound.
        """
        check_int("port", port, 0, 65535)
        self.transducer = Transducer() if transducer is None else transducer
        self._buffer_size = check_int("buffer_size", buffer_size, 1, MAX_BUFFER_SIZE)
        self._ft_step = check_int("ft_sequence_step", ft_sequence_step, 1, 2**32 - 1)
        if not isinstance(allow_takeover, bool):
            raise RdtError(f"allow_takeover = {allow_takeover!r} is invalid; expected a bool")
        self.allow_takeover = allow_takeover
        self.monitor_latched = False
        self.counters = ServerCounters()
        self._clients: set[tuple[str, int]] = set()
        self._client: tuple[str, int] | None = None
        self._mode, self._remaining, self._rdt_seq = StreamMode.IDLE, 0, 0
        self._ft_seq = check_int("ft_sequence_start", ft_sequence_start, 0, 2**32 - 1)
        self._bias_counts = (0,) * 6  # software bias [counts], Python ints
        self._last_raw = [0] * 6
        self._pending: list[RdtRecord] = []
        self._last_sample: tuple | None = None  # (ft_sequence, status, counts) of the newest record
        self._sock = udp_socket_in(network_namespace)
        try:
            self._sock.bind((address, port))
        except OSError:
            self._sock.close()
            raise
        self._sock.setblocking(False)

    @property
    def address(self) -> tuple[str, int]:
        """The bound ``(host, port)``; the real port when constructed with port 0."""
        return self._sock.getsockname()

    def fileno(self) -> int:
        """The socket's descriptor, so a step loop can ``select`` on pending requests."""
        return self._sock.fileno()

    @property
    def mode(self) -> StreamMode:
        """IDLE, REALTIME or BUFFERED."""
        return self._mode

    @property
    def client(self) -> tuple[str, int] | None:
        """Where records go: the newest starter's address, or an extended request's target."""
        return self._client

    @property
    def ft_sequence(self) -> int:
        """Internal sample counter: ``ft_sequence_step`` per publish, never reset."""
        return self._ft_seq

    def poll(self, max_datagrams: int = 1000) -> int:
        """Serve pending requests, at most ``max_datagrams``; return how many were read."""
        handled = 0
        while handled < max_datagrams:
            try:
                data, sender = self._sock.recvfrom(65536)
            except BlockingIOError:
                break
            except OSError:  # an ICMP error surfacing; the socket stays usable
                self.counters.socket_errors += 1
                handled += 1
                continue
            handled += 1
            try:
                request = decode_request(data)
            except RdtError as error:
                self.counters.malformed_requests += 1
                field = _MALFORMED[error.cause]
                setattr(self.counters, field, getattr(self.counters, field) + 1)
                continue
            self._handle(request.command, request.sample_count, request.destination, sender)
        return handled

    def _handle(self, command, count, destination, sender) -> None:
        device = self.transducer.device.value
        if command not in _SUPPORTED[device] or (destination and device == "axia"):
            self.counters.ignored_requests += 1  # the extended format is Net F/T only
            return
        target = destination or sender
        if command in _START and self._mode is not StreamMode.IDLE and target != self._client:
            if not self.allow_takeover:
                self.counters.takeovers_refused += 1
                return
            self.counters.takeovers += 1
        self.counters.requests_served += 1
        if command in _START:
            self._client = target  # the newest requester wins
            self._clients.add(self._client)
            self.counters.clients_seen = len(self._clients)
            buffered = command is _C.START_BUFFERED
            self._mode = StreamMode.BUFFERED if buffered else StreamMode.REALTIME
            self._remaining, self._rdt_seq, self._pending = count, 0, []
        elif command is _C.STOP:
            self._mode, self._pending = StreamMode.IDLE, []  # a stop drops a partial buffer
        elif command is _C.RESET_THRESHOLD_LATCH:
            self.monitor_latched = False
        else:  # SET_SOFTWARE_BIAS: zero the output at the current load, keep streaming
            self._bias_counts = tuple(self._last_raw)

    def publish(self, wrench) -> int:
        """Sample the transducer under the true ``wrench`` [N, N·m]; return records sent now.

        Raises:
            RdtError: ``wrench`` is not 6 finite numbers.
        """
        raw, saturated = self.transducer.sample_counts(wrench)  # Python ints: 1 kHz path
        self._ft_seq = (self._ft_seq + self._ft_step) % 2**32  # runs whether streaming or not
        self._last_raw = raw
        if self._mode is StreamMode.IDLE:
            return 0
        # raw − bias, clamped to int32 (exact on ints, as clamp_int32 is on these values)
        out = [c - b for c, b in zip(raw, self._bias_counts)]
        counts = tuple([INT32_MIN if c < INT32_MIN else INT32_MAX if c > INT32_MAX else c
                        for c in out])
        status = encode_status(self.transducer.device,
                               saturated=saturated or counts != tuple(out),
                               monitor_latched=self.monitor_latched)
        self._last_sample = (self._ft_seq, status, counts)
        return self._queue(*self._last_sample)

    def republish(self) -> int:
        """Send the newest record's sample again (same ft_sequence, status and counts) as the next
        record of the stream; return records sent now (0 while idle or before any record).

        Not a Net F/T feature: a simulator's lockstep start handshake repeats its first step until
        the graph answers, and a subscriber that missed the first wrench gets this copy, the same
        bytes but the ``rdt_sequence``, so the wrench it pairs with that step does not depend on
        when it joined.
        """
        if self._mode is StreamMode.IDLE or self._last_sample is None:
            return 0
        return self._queue(*self._last_sample)

    def _queue(self, ft_sequence: int, status: int, counts: tuple) -> int:
        self._rdt_seq = (self._rdt_seq + 1) % 2**32
        self._pending.append(RdtRecord(self._rdt_seq, ft_sequence, status, counts))
        finished = self._remaining == 1  # sample_count reached; 0 means until stopped
        self._remaining = max(self._remaining - 1, 0)
        if finished:
            self._mode = StreamMode.IDLE
        if finished or self._mode is StreamMode.REALTIME or \
                len(self._pending) >= self._buffer_size:
            return self._flush()
        return 0

    def _flush(self) -> int:
        records, self._pending = self._pending, []
        try:
            self._sock.sendto(encode_records(records), self._client)
        except OSError:  # full buffer or unreachable target: UDP drops it, so do we
            self.counters.socket_errors += 1
            return 0
        self.counters.datagrams_sent += 1
        self.counters.records_sent += len(records)
        return len(records)

    def close(self) -> None:
        """Close the socket; safe to call twice."""
        self._sock.close()

    def __enter__(self) -> SimulatedNetFt:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()
