"""The RDT client the ``wrench_publisher`` node uses: start, stop, bias, and drain the stream.

ROS-free and non-blocking: each :meth:`RdtClient.drain` reads **every** pending datagram (reading
one per control cycle while the box streams faster is what causes multi-second latency in older
drivers) and returns the newest valid record as an SI wrench. Re-sending :meth:`RdtClient.start`
when nothing arrives for ~100 ms (the start itself may be lost) is the caller's job: the client
keeps no clock.

Nothing read from the socket makes it raise: a datagram that is not 1-40 whole records is counted
per cause and dropped, and an ICMP error (a start sent where nothing listens comes back as
"port unreachable", which makes the connected socket readable and the next ``recv`` or ``send``
fail with ``ECONNREFUSED``) is counted as ``unreachable``, so a caller can tell "no box at this
address" from "a box that is silent".
"""

from __future__ import annotations

import errno
import socket
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from kinova_safe_compliance.rdt.codec import (
    DATAGRAM_FAULTS, RDT_PORT, RdtCommand, RdtRecord, check_int, decode_datagram, encode_request)
from kinova_safe_compliance.rdt.errors import RdtError
from kinova_safe_compliance.rdt.sequence import SequenceTracker
from kinova_safe_compliance.rdt.status import DecodedStatus, Device, as_device, decode_status
from kinova_safe_compliance.rdt.units import DEFAULT_COUNTS_PER_UNIT, counts_to_wrench


# The errors an ICMP destination-unreachable report surfaces as on a connected UDP socket.
_UNREACHABLE = frozenset({errno.ECONNREFUSED, errno.EHOSTUNREACH, errno.ENETUNREACH,
                          errno.EHOSTDOWN})
_MALFORMED = {cause: f"{cause}_datagrams" for cause in DATAGRAM_FAULTS}  # cause -> counter


class RdtSample(NamedTuple):
    """One record in engineering units.

    Attributes:
        wrench: ``[Fx, Fy, Fz, Tx, Ty, Tz]`` [N, N·m], finite, shape (6,).
        rdt_sequence: Position in the stream, 1 = first record after a start.
        ft_sequence: The box's internal sample number.
        status: The decoded status word.
    """

    wrench: np.ndarray
    rdt_sequence: int
    ft_sequence: int
    status: DecodedStatus


@dataclass(frozen=True)
class ClientCounters:
    """A snapshot of what the client has received since construction."""

    datagrams: int  # read from the socket, valid or not
    records: int  # accepted and returned (or superseded within a drain)
    lost: int  # gaps in rdt_sequence
    out_of_order: int  # duplicates and late records, dropped
    stream_restarts: int  # rdt_sequence jumped back to a new stream
    malformed_datagrams: int  # not 1-40 whole records, dropped: the sum of the four below
    empty_datagrams: int  # 0 bytes
    short_datagrams: int  # 1-35 bytes, less than a record
    partial_record_datagrams: int  # > 36 bytes, not a multiple of 36
    oversized_datagrams: int  # more than 40 records (MAX_BUFFER_SIZE)
    non_finite: int  # records whose SI values were not finite, dropped
    ft_sequence_anomalies: int  # ft_sequence stalled or went back (kept, but suspicious)
    stale_discarded: int  # datagrams of an old stream thrown away by start()
    unreachable: int  # ICMP destination unreachable (ECONNREFUSED: nothing listens at host:port)
    socket_errors: int  # other receive errors


class RdtClient:
    """A connected, non-blocking UDP client of one Net F/T or Axia box."""

    def __init__(self, host: str, port: int = RDT_PORT,
                 counts_per_force: float = DEFAULT_COUNTS_PER_UNIT,
                 counts_per_torque: float = DEFAULT_COUNTS_PER_UNIT, *,
                 device: Device = Device.NET_FT, reorder_window: int = 256,
                 max_datagrams_per_drain: int = 10000,
                 receive_buffer_bytes: int = 1 << 20) -> None:
        """Open the socket and connect it, so that only datagrams from ``host:port`` arrive.

        Args:
            host: The box's address.
            port: Its RDT port.
            counts_per_force: cfgcpf read from the box [counts/N].
            counts_per_torque: cfgcpt read from the box [counts/(N·m)].
            device: Status bit map to decode with.
            reorder_window: See :class:`SequenceTracker` [records].
            max_datagrams_per_drain: Bound on one :meth:`drain`, so a flood cannot stall it.
            receive_buffer_bytes: SO_RCVBUF asked for [bytes]; large rides out a slow cycle
                (the kernel caps it at ``net.core.rmem_max``).

        Raises:
            RdtError: A bad parameter, or ``host`` cannot be resolved.
        """
        self.counts_per_force, self.counts_per_torque = counts_per_force, counts_per_torque
        counts_to_wrench(np.zeros(6), counts_per_force, counts_per_torque)  # validates them
        self.device = as_device(device)
        self._max = check_int("max_datagrams_per_drain", max_datagrams_per_drain, 1, 10**9)
        self._tracker = SequenceTracker(reorder_window)
        self._peer = (host, check_int("port", port, 1, 65535))
        rcvbuf = check_int("receive_buffer_bytes", receive_buffer_bytes, 1, 2**31 - 1)
        self._counts = dict.fromkeys(["datagrams", "records", "malformed_datagrams",
                                      *_MALFORMED.values(), "non_finite",
                                      "ft_sequence_anomalies", "stale_discarded",
                                      "unreachable", "socket_errors"], 0)
        self._last_ft: int | None = None
        self._streaming, self._start_request = False, (0, False)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, rcvbuf)
            self._sock.setblocking(False)
            self._sock.connect(self._peer)
        except OSError as exc:
            self._sock.close()
            raise RdtError(f"cannot connect an RDT socket to {host}:{port}: {exc}") from None

    @property
    def address(self) -> tuple[str, int]:
        """The local ``(host, port)`` the box replies to."""
        return self._sock.getsockname()

    @property
    def receive_buffer_bytes(self) -> int:
        """The SO_RCVBUF the kernel granted [bytes] (Linux doubles the request, up to a cap)."""
        return self._sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)

    def fileno(self) -> int:
        """The socket's descriptor, so a caller can ``select`` on the client."""
        return self._sock.fileno()

    @property
    def unreachable(self) -> int:
        """ICMP destination-unreachable errors so far: :attr:`counters`' figure, cheaply."""
        return self._counts["unreachable"]

    @property
    def counters(self) -> ClientCounters:
        """A snapshot of the counters."""
        t = self._tracker
        return ClientCounters(lost=t.lost, out_of_order=t.out_of_order,
                              stream_restarts=t.restarts, **self._counts)

    def start(self, sample_count: int = 0, *, buffered: bool = False, discard_pending: bool = True) -> None:
        """Drop what is pending, then request real-time streaming (0x0002).

        Args:
            sample_count: Records to stream, 0 = until stopped.
            buffered: Request buffered streaming (0x0003, several records per datagram) instead.
            discard_pending: Drop the datagrams waiting in the socket (records of the old
                stream, e.g. from before a bias). False for a start re-sent because the stream
                went silent: what is waiting then came in since the silence was judged, and is
                new (the sequence tracker takes the restart at 1 that follows).

        Raises:
            RdtError: The request cannot be sent.
        """
        for _ in range(self._max if discard_pending else 0):  # records of the old stream are not wanted
            if self._receive() is None:
                break
            self._counts["stale_discarded"] += 1
        self._tracker.expect_restart()
        command = RdtCommand.START_BUFFERED if buffered else RdtCommand.START_REALTIME
        self._send(command, sample_count)
        self._streaming, self._start_request = True, (sample_count, buffered)

    def stop(self) -> None:
        """Request the end of streaming (0x0000). Raises RdtError if it cannot be sent."""
        self._send(RdtCommand.STOP)
        self._streaming = False

    def bias(self, restart: bool = True) -> None:
        """Send software bias (0x0042): the box zeroes its output at the current load.

        RDT has no acknowledgement, and boxes differ on whether a bias interrupts the stream, so
        with ``restart`` a streaming client re-sends its last start request, which works with
        either behaviour (``rdt_sequence`` then restarts at 1).

        Raises:
            RdtError: A request cannot be sent.
        """
        self._send(RdtCommand.SET_SOFTWARE_BIAS)
        if restart and self._streaming:
            sample_count, buffered = self._start_request
            self.start(sample_count, buffered=buffered)

    def drain(self) -> RdtSample | None:
        """Read every pending datagram; return the newest valid record, ``None`` if none."""
        samples = self.drain_all()
        return samples[-1] if samples else None

    def drain_all(self) -> list[RdtSample]:
        """Read every pending datagram; return its valid records in stream order (maybe none).

        For a consumer that wants every record (a 1 kHz stream republished one for one) even
        when the records arrived in a burst, e.g. behind a late wake-up of its reader.
        """
        samples = []
        for _ in range(self._max):
            data = self._receive()
            if data is None:
                break
            self._counts["datagrams"] += 1
            try:
                records = decode_datagram(data)
            except RdtError as error:
                self._counts["malformed_datagrams"] += 1
                self._counts[_MALFORMED[error.cause]] += 1
                continue
            for record in records:
                sample = self._accept(record)
                if sample is not None:
                    samples.append(sample)
        return samples

    def _accept(self, record: RdtRecord) -> RdtSample | None:
        if not self._tracker.accept(record.rdt_sequence, record.ft_sequence):
            return None
        if self._last_ft is not None:
            ft_step = (record.ft_sequence - self._last_ft) % 2**32
            if not 0 < ft_step < 2**31:  # stalled or backward, modulo rollover
                self._counts["ft_sequence_anomalies"] += 1
        self._last_ft = record.ft_sequence
        wrench = counts_to_wrench(record.counts, self.counts_per_force, self.counts_per_torque)
        if not np.all(np.isfinite(wrench)):  # cannot happen with int32 counts; guard anyway
            self._counts["non_finite"] += 1
            return None
        self._counts["records"] += 1
        return RdtSample(wrench, record.rdt_sequence, record.ft_sequence,
                         decode_status(record.status, self.device))

    def datagram_waiting(self) -> bool:
        """Whether a datagram waits to be read, without reading it.

        A pending ICMP error also makes the socket readable (``select`` says so), but it is not a
        datagram: it is read here (which clears it) and counted as ``unreachable``, so a caller
        judging silence by "nothing waiting" is not fooled by a box that is not there.
        """
        for _ in range(2):
            try:
                self._sock.recv(1, socket.MSG_PEEK)  # non-blocking; b"" for an empty datagram
                return True
            except BlockingIOError:
                return False
            except OSError as error:  # the pending error comes first; the queue is looked at next
                self._count_error(error)
        return False

    def _receive(self) -> bytes | None:
        for _ in range(2):
            try:
                return self._sock.recv(65536)
            except BlockingIOError:
                return None
            except OSError as error:  # ICMP unreachable after a send; reading it clears it
                self._count_error(error)
        return None

    def _count_error(self, error: OSError) -> None:
        unreachable = error.errno in _UNREACHABLE
        self._counts["unreachable" if unreachable else "socket_errors"] += 1

    def _send(self, command: RdtCommand, sample_count: int = 0) -> None:
        payload = encode_request(command, sample_count)
        for attempt in range(2):
            try:
                self._sock.send(payload)
                return
            except OSError as exc:  # the first failure may be a stale ICMP error: retry once
                if exc.errno in _UNREACHABLE:  # it was reported here rather than by a recv
                    self._counts["unreachable"] += 1
                if attempt:
                    host, port = self._peer
                    raise RdtError(f"cannot send {command.name} to {host}:{port}: {exc}") from None

    def close(self) -> None:
        """Close the socket (without sending stop); safe to call twice."""
        self._sock.close()

    def __enter__(self) -> RdtClient:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()
