"""ATI RDT-over-UDP wire format: requests (client to sensor) and records (sensor to client).

Every multi-byte field is big-endian (network order) and packed, per ATI's Net F/T and Ethernet
Axia manuals (``../shared/reference/ati_rdt_protocol.md`` §2-§3). Decoding is strict: a datagram
of the wrong length, with the wrong header or an unknown command raises :class:`RdtError`, whose
``cause`` (one of :data:`REQUEST_FAULTS` or :data:`DATAGRAM_FAULTS`) names what was wrong, so the
box and the client count what they drop per cause.
"""

from __future__ import annotations

import operator
import socket
import struct
from dataclasses import dataclass
from enum import IntEnum

from kinova_safe_compliance.rdt.errors import RdtError

RDT_PORT = 49152
RDT_HEADER = 0x1234
EXTENDED_FLAG = 0x8000  # high bit of the command: Net F/T extended request (§2.3)
MAX_BUFFER_SIZE = 40  # records per buffered datagram (comrdtbsiz 1..40)
UINT32_MAX = 2**32 - 1

_REQUEST = struct.Struct("!HHI")
_EXTENDED_REQUEST = struct.Struct("!HHI4sH")
_RECORD = struct.Struct("!III6i")
REQUEST_SIZE = _REQUEST.size  # 8
EXTENDED_REQUEST_SIZE = _EXTENDED_REQUEST.size  # 14
RECORD_SIZE = _RECORD.size  # 36

# Why decode_request refuses a datagram (RdtError.cause), in the order it checks.
REQUEST_FAULTS = (
    "short",        # fewer than 8 bytes: no request fits
    "oversized",    # more than 14 bytes: longer than any request
    "header",       # first two bytes not 0x1234
    "length",       # 8..14 bytes, but not the size its command calls for (8, or 14 if extended)
    "command",      # right header and size, unknown command code
    "destination",  # extended request to port 0
)
# Why decode_datagram refuses a datagram (RdtError.cause).
DATAGRAM_FAULTS = (
    "empty",           # 0 bytes
    "short",           # 1..35 bytes: less than one record
    "partial_record",  # more than 36 bytes, not a multiple of 36: a record cut short
    "oversized",       # more than MAX_BUFFER_SIZE records: more than any box packs in one datagram
)


class RdtCommand(IntEnum):
    """RDT command codes (Net F/T manual Table 10.1, Axia manual Table 12.1)."""

    STOP = 0x0000
    START_SINGLE_BLOCK_AXIA = 0x0001  # the Axia manual's code for single-block; UNVERIFIED
    START_REALTIME = 0x0002
    START_BUFFERED = 0x0003
    START_MULTI_UNIT = 0x0004
    RESET_THRESHOLD_LATCH = 0x0041
    SET_SOFTWARE_BIAS = 0x0042


def _command(code: int) -> RdtCommand:
    try:
        return RdtCommand(code)
    except ValueError:
        valid = ", ".join(f"0x{c.value:04x} ({c.name})" for c in RdtCommand)
        raise RdtError(f"unknown RDT command 0x{code:04x}; expected one of {valid}",
                       cause="command") from None


def check_int(name: str, value: int, low: int, high: int) -> int:
    """Return ``value`` if it is an int (not a bool) in ``low..high``, else raise RdtError."""
    try:
        number = None if isinstance(value, bool) else operator.index(value)
    except TypeError:
        number = None
    if number is None or not low <= number <= high:
        raise RdtError(f"{name} = {value!r} is invalid; expected an integer in {low}..{high}")
    return number


def _check_u32(name: str, value: int) -> int:
    return check_int(name, value, 0, UINT32_MAX)


def _check_port(port: int) -> int:
    return check_int("destination port", port, 1, 65535)


@dataclass(frozen=True)
class RdtRequest:
    """One RDT request.

    Attributes:
        command: What the sensor should do.
        sample_count: Records to output, 0 = until stopped [records].
        destination: ``(ipv4, port)`` of an extended request (Net F/T only), else ``None``:
            the sensor then replies to the sender.
    """

    command: RdtCommand
    sample_count: int = 0
    destination: tuple[str, int] | None = None

    def encode(self) -> bytes:
        """Pack into 8 bytes, or 14 if ``destination`` is set."""
        if self.destination is None:
            return encode_request(self.command, self.sample_count)
        return encode_extended_request(self.command, self.sample_count, *self.destination)


def encode_request(command: int, sample_count: int = 0) -> bytes:
    """Pack the standard 8-byte request ``!HHI``: header 0x1234, command, sample_count.

    Raises:
        RdtError: ``command`` is not an :class:`RdtCommand` or ``sample_count`` is not a uint32.
    """
    return _REQUEST.pack(RDT_HEADER, _command(command), _check_u32("sample_count", sample_count))


def encode_extended_request(command: int, sample_count: int, ip: str, port: int) -> bytes:
    """Pack the 14-byte Net F/T extended request ``!HHI4sH`` (command with its high bit set).

    Raises:
        RdtError: Bad command, sample_count, IPv4 address or port.
    """
    code = _command(command) | EXTENDED_FLAG
    try:
        packed_ip = socket.inet_pton(socket.AF_INET, ip)
    except (OSError, TypeError):
        raise RdtError(f"destination address {ip!r} is not a dotted IPv4 address") from None
    count = _check_u32("sample_count", sample_count)
    return _EXTENDED_REQUEST.pack(RDT_HEADER, code, count, packed_ip, _check_port(port))


def decode_request(data: bytes) -> RdtRequest:
    """Parse an 8-byte request, or a 14-byte extended one (command high bit set).

    Any ``sample_count`` is valid (0 = until stopped, up to 2^32 − 1 records).

    Raises:
        RdtError: Wrong length, header other than 0x1234, unknown command, or an extended
            request to port 0; its ``cause`` is one of :data:`REQUEST_FAULTS`.
    """
    if len(data) < REQUEST_SIZE:
        raise RdtError(f"RDT request of {len(data)} bytes; expected {REQUEST_SIZE} "
                       f"(or {EXTENDED_REQUEST_SIZE} for an extended request)", cause="short")
    if len(data) > EXTENDED_REQUEST_SIZE:
        raise RdtError(f"RDT request of {len(data)} bytes; no request is longer than "
                       f"{EXTENDED_REQUEST_SIZE}", cause="oversized")
    header, code, count = _REQUEST.unpack_from(data)
    if header != RDT_HEADER:
        raise RdtError(f"RDT request header 0x{header:04x}; expected 0x{RDT_HEADER:04x}",
                       cause="header")
    extended = bool(code & EXTENDED_FLAG)
    expected = EXTENDED_REQUEST_SIZE if extended else REQUEST_SIZE
    if len(data) != expected:
        kind = "extended" if extended else "standard"
        raise RdtError(f"{kind} RDT request (command 0x{code:04x}) of {len(data)} bytes; "
                       f"expected {expected}", cause="length")
    command = _command(code & ~EXTENDED_FLAG)
    if not extended:
        return RdtRequest(command, count)
    _, _, _, packed_ip, port = _EXTENDED_REQUEST.unpack(data)
    try:
        port = _check_port(port)
    except RdtError as error:
        raise RdtError(str(error), cause="destination") from None
    return RdtRequest(command, count, (socket.inet_ntoa(packed_ip), port))


@dataclass(frozen=True)
class RdtRecord:
    """One 36-byte RDT record ``!III6i``.

    Attributes:
        rdt_sequence: Position in the current stream, 1 for the first record after a start.
        ft_sequence: Internal sample number since power-up, never reset by a request.
        status: System status word (see :mod:`kinova_safe_compliance.rdt.status`).
        counts: ``(Fx, Fy, Fz, Tx, Ty, Tz)`` [counts], int32 each.
    """

    rdt_sequence: int
    ft_sequence: int
    status: int
    counts: tuple[int, int, int, int, int, int]


def encode_record(record: RdtRecord) -> bytes:
    """Pack one record into 36 bytes.

    Raises:
        RdtError: A field does not fit its uint32/int32, or ``counts`` has not 6 entries.
    """
    if len(record.counts) != 6:
        raise RdtError(f"RDT record needs 6 counts; received {len(record.counts)}")
    try:
        return _RECORD.pack(record.rdt_sequence, record.ft_sequence, record.status,
                            *(int(c) for c in record.counts))
    except struct.error as exc:
        raise RdtError(f"RDT record field out of range ({exc}): {record}") from None


def encode_records(records: list[RdtRecord]) -> bytes:
    """Pack k records back to back into one 36·k-byte datagram (buffered mode)."""
    return b"".join(encode_record(r) for r in records)


def decode_record(data: bytes) -> RdtRecord:
    """Parse exactly one 36-byte record.

    Raises:
        RdtError: ``data`` is not 36 bytes long.
    """
    if len(data) != RECORD_SIZE:
        raise RdtError(f"RDT record of {len(data)} bytes; expected {RECORD_SIZE}")
    rdt_seq, ft_seq, status, *counts = _RECORD.unpack(data)
    return RdtRecord(rdt_seq, ft_seq, status, tuple(counts))


def decode_datagram(data: bytes) -> list[RdtRecord]:
    """Split a datagram of k×36 bytes (1 ≤ k ≤ 40) into its k records, oldest first.

    A box packs at most ``comrdtbsiz`` ≤ :data:`MAX_BUFFER_SIZE` records per datagram, so a
    longer one is not from a box, and its records are not fed to the sequence tracking.

    Raises:
        RdtError: The length is 0, not a multiple of 36, or more than 40 records; its ``cause``
            is one of :data:`DATAGRAM_FAULTS`.
    """
    size = len(data)
    if size == 0 or size % RECORD_SIZE:
        cause = "empty" if size == 0 else "short" if size < RECORD_SIZE else "partial_record"
        raise RdtError(f"RDT datagram of {size} bytes; expected a positive multiple of "
                       f"{RECORD_SIZE} (k records)", cause=cause)
    if size > MAX_BUFFER_SIZE * RECORD_SIZE:
        raise RdtError(f"RDT datagram of {size // RECORD_SIZE} records; a box sends at most "
                       f"{MAX_BUFFER_SIZE} per datagram", cause="oversized")
    return [decode_record(data[i:i + RECORD_SIZE]) for i in range(0, size, RECORD_SIZE)]
