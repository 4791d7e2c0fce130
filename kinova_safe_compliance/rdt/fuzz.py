"""Fuzz campaigns against the simulated box and the RDT client over loopback.

Each campaign sends thousands of malformed datagrams (random bytes of 0-100 bytes, truncated or
extended valid requests and records, bit flips, unknown command codes, huge sample counts,
oversized datagrams), then checks that the target still works and that its per-cause counters
account for every datagram it had to drop. Deterministic (one seed), ROS-free, well under a
second for 10 000 datagrams on loopback. ``test/rdt/test_rdt_fuzz.py`` and the chaos suite
(``test/chaos/test_rdt_fuzz_chaos.py``) run them.

The oracles (:func:`classify_request`, :func:`classify_datagram`) are written from
``ati_rdt_protocol.md`` §2-§3 with :mod:`struct`, not with the codec under test, so a codec that
drops or mislabels a datagram makes the counts differ.

Records carry no header and no checksum (UDP's checksum protects them on a real network), so a
bit flip inside a whole 36-byte record cannot be told from a record: such datagrams are not
"invalid", they are fed to the client like any record, and the campaign checks that the next
valid record is still decoded exactly.
"""

from __future__ import annotations

import random
import socket
import struct
import time
from dataclasses import dataclass, field

import numpy as np

from kinova_safe_compliance.rdt.client import RdtClient
from kinova_safe_compliance.rdt.codec import DATAGRAM_FAULTS, REQUEST_FAULTS
from kinova_safe_compliance.rdt.server import SimulatedNetFt
from kinova_safe_compliance.rdt.status import Device, as_device
from kinova_safe_compliance.rdt.transducer import Transducer

__all__ = ["FuzzResult", "classify_datagram", "classify_request", "fuzz_box", "fuzz_client",
           "TRUE_WRENCH"]

TRUE_WRENCH = (1.5, -2.25, 30.0, 0.125, -0.5, 0.75)  # [N, N·m] within the Mini58-like ranges
_DEADLINE = 5.0  # [s] bound of each wait for loopback delivery
_HEADER = 0x1234
_EXTENDED = 0x8000
_RECORD = 36
_MAX_RECORDS = 40
_CODES = (0x0000, 0x0001, 0x0002, 0x0003, 0x0004, 0x0041, 0x0042)  # every RDT command
_STARTS = {0x0001, 0x0002, 0x0003, 0x0004}
_SUPPORTED = {Device.NET_FT: {0x0000, 0x0002, 0x0003, 0x0004, 0x0041, 0x0042},
              Device.AXIA: {0x0000, 0x0001, 0x0002, 0x0003, 0x0042}}
_BOX_FIELDS = {"short": "short_requests", "oversized": "oversized_requests",
               "header": "bad_header_requests", "length": "bad_length_requests",
               "command": "unknown_command_requests", "destination": "bad_destination_requests"}


@dataclass
class FuzzResult:
    """What one campaign sent and found.

    Attributes:
        target: ``"box"`` or ``"client"``.
        sent: Fuzz datagrams sent (the campaign's own valid traffic not included).
        invalid: Those the oracle calls invalid: malformed, or (box) not supported by the device.
        expected: Per cause, what the oracle expects the target to have counted.
        counted: The same, as the target's counters say.
        checks: Functional checks after (and, for the client, during) the fuzz: name -> passed.
        figures: Figures behind the checks, formatted: name -> value.
        seconds: Wall time of the campaign [s].
    """

    target: str
    sent: int = 0
    invalid: int = 0
    expected: dict = field(default_factory=dict)
    counted: dict = field(default_factory=dict)
    checks: dict = field(default_factory=dict)
    figures: dict = field(default_factory=dict)
    seconds: float = 0.0

    @property
    def accounted(self) -> bool:
        """Every cause counted exactly as often as the oracle expects."""
        return self.expected == self.counted

    @property
    def ok(self) -> bool:
        """Counters match and every functional check passed."""
        return self.accounted and all(self.checks.values())

    def failures(self) -> list[str]:
        """What went wrong, one line each (empty when :attr:`ok`)."""
        lines = [f"{cause}: expected {self.expected.get(cause)}, counted {self.counted.get(cause)}"
                 for cause in sorted(set(self.expected) | set(self.counted))
                 if self.expected.get(cause) != self.counted.get(cause)]
        return lines + [f"check failed: {name}" for name, ok in self.checks.items() if not ok]


# --- oracles -----------------------------------------------------------------------------------

def classify_request(data: bytes, device: Device = Device.NET_FT) -> str:
    """What a box must make of ``data``: a cause of ``REQUEST_FAULTS``, ``"ignored"`` (well formed,
    not supported by ``device``) or ``"request"`` (to be acted on)."""
    size = len(data)
    if size < 8:
        return "short"
    if size > 14:
        return "oversized"
    header, code, _ = struct.unpack_from("!HHI", data)
    if header != _HEADER:
        return "header"
    extended = bool(code & _EXTENDED)
    if size != (14 if extended else 8):
        return "length"
    if code & ~_EXTENDED not in _CODES:
        return "command"
    if extended and struct.unpack_from("!H", data, 12)[0] == 0:
        return "destination"
    if code & ~_EXTENDED not in _SUPPORTED[as_device(device)] or (extended and device is Device.AXIA):
        return "ignored"
    return "request"


def classify_datagram(data: bytes) -> str:
    """What a client must make of ``data``: a cause of ``DATAGRAM_FAULTS``, or ``"records"``."""
    size = len(data)
    if size == 0:
        return "empty"
    if size < _RECORD:
        return "short"
    if size % _RECORD:
        return "partial_record"
    if size > _MAX_RECORDS * _RECORD:
        return "oversized"
    return "records"


# --- generators --------------------------------------------------------------------------------

def _flip(data: bytes, rng: random.Random, bits: int) -> bytes:
    buf = bytearray(data)
    for _ in range(bits):
        i = rng.randrange(len(buf) * 8)
        buf[i // 8] ^= 1 << (i % 8)
    return bytes(buf)


def _sample_count(rng: random.Random) -> int:
    return rng.choice((0, rng.randrange(1, 1000), 2**32 - 1, 2**31, rng.getrandbits(32)))


def _valid_request(rng: random.Random) -> bytes:
    code, count = rng.choice(_CODES), _sample_count(rng)
    if rng.random() < 0.25:  # extended, to loopback: the box never sends during the fuzz anyway
        return struct.pack("!HHI4sH", _HEADER, code | _EXTENDED, count, bytes((127, 0, 0, 1)),
                           rng.randrange(1, 65536))
    return struct.pack("!HHI", _HEADER, code, count)


def _request_datagram(rng: random.Random) -> bytes:
    kind = rng.randrange(7)
    valid = _valid_request(rng)
    if kind == 0:  # random bytes, 0-100
        return rng.randbytes(rng.randrange(101))
    if kind == 1:  # truncated
        return valid[:rng.randrange(len(valid))]
    if kind == 2:  # extended by a tail, up to far beyond any request
        return valid + rng.randbytes(rng.choice((rng.randrange(1, 8), rng.randrange(1, 100),
                                                 rng.randrange(100, 1500))))
    if kind == 3:  # bit flips (some stay valid: another command, another count)
        return _flip(valid, rng, rng.randrange(1, 4))
    if kind == 4:  # right header, any command code (nearly all unknown)
        code = rng.getrandbits(16)
        if code & _EXTENDED:
            return struct.pack("!HHI4sH", _HEADER, code, _sample_count(rng), rng.randbytes(4),
                               rng.getrandbits(16))
        return struct.pack("!HHI", _HEADER, code, _sample_count(rng))
    if kind == 5:  # wrong header on an otherwise valid request
        return struct.pack("!H", rng.getrandbits(16) | 1) + valid[2:]  # odd: never 0x1234
    # extended flag on a standard request, or an extended one to port 0
    return (valid[:2] + struct.pack("!H", struct.unpack_from("!H", valid, 2)[0] | _EXTENDED)
            + valid[4:8]) if len(valid) == 8 else valid[:12] + b"\x00\x00"


def _record(rdt: int, ft: int, counts) -> bytes:
    return struct.pack("!III6i", rdt % 2**32, ft % 2**32, 0, *counts)


def _record_datagram(rng: random.Random, previous: bytes) -> bytes:
    """A fuzz datagram for the client; ``previous`` is the newest valid record already sent (a
    mutated copy of it never hides the next one: the sequence tracking sees a duplicate, a late
    record or a restart, and the next record still moves forward in rdt or ft_sequence)."""
    kind = rng.randrange(7)
    if kind == 0:  # random bytes, 0-100 (36 and 72 are whole records of garbage)
        return rng.randbytes(rng.randrange(101))
    if kind == 1:  # truncated valid record
        return previous[:rng.randrange(len(previous))]
    if kind == 2:  # a record and a partial one
        return previous + rng.randbytes(rng.randrange(1, _RECORD))
    if kind == 3:  # more records than any box packs (rarely the largest UDP datagram of them)
        records = 1800 if rng.random() < 0.002 else rng.randrange(_MAX_RECORDS + 1, 80)
        return rng.randbytes(_RECORD * records)
    if kind == 4:  # one bit flipped in a whole record: undetectable, must not hide the next one
        return _flip(previous, rng, 1)
    if kind == 5:  # bit flips and a cut
        flipped = _flip(previous, rng, rng.randrange(1, 4))
        return flipped[:rng.randrange(1, _RECORD)] if rng.random() < 0.5 else \
            flipped + flipped[:rng.randrange(1, _RECORD)]
    return b""


# --- campaigns ---------------------------------------------------------------------------------

def _wait(predicate, what: str) -> None:
    end = time.monotonic() + _DEADLINE
    while not predicate():
        if time.monotonic() > end:
            raise TimeoutError(f"fuzz campaign: {what} not within {_DEADLINE} s")
        time.sleep(0.0002)


def _udp_socket() -> socket.socket:
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    return sock


def fuzz_box(malformed: int = 10_000, seed: int = 15, *, allow_takeover: bool = True,
             device: Device = Device.NET_FT, chunk: int = 50) -> FuzzResult:
    """Send datagrams to a fresh :class:`SimulatedNetFt` until ``malformed`` of them were invalid;
    then a real client starts a stream and must get the true wrench as record 1.

    The mutations also make valid requests (another command, a huge sample count, an extended
    start elsewhere): the box acts on them, and the oracle follows the stream's owner so that
    starts the box must refuse with ``allow_takeover=False`` are expected too. Nothing is
    published during the fuzz, so no record leaves for the addresses the fuzz made up.

    Raises:
        TimeoutError: The box did not read what was sent (it would have raised otherwise).
    """
    device = as_device(device)
    rng = random.Random(seed)
    result = FuzzResult("box", expected={**dict.fromkeys(REQUEST_FAULTS, 0), "ignored": 0,
                                         "takeovers_refused": 0})
    start = time.monotonic()
    box = SimulatedNetFt("127.0.0.1", 0, transducer=Transducer(device=device),
                         allow_takeover=allow_takeover)
    fuzzer = _udp_socket()
    owner, streaming = None, False  # the oracle's view of who has the stream
    try:
        me, read = fuzzer.getsockname(), [0]

        def served_all() -> bool:
            read[0] += box.poll()
            return read[0] >= result.sent
        while result.invalid < malformed:
            for _ in range(chunk):
                data = _request_datagram(rng)
                kind = classify_request(data, device)
                if kind == "request":
                    owner, streaming = _follow_owner(data, me, owner, streaming, allow_takeover, result)
                else:
                    result.expected[kind] += 1
                    result.invalid += 1
                fuzzer.sendto(data, box.address)
                result.sent += 1
            _wait(served_all, f"the box reading {result.sent} datagrams")
        c = box.counters
        result.counted = {cause: getattr(c, name) for cause, name in _BOX_FIELDS.items()}
        result.counted.update(ignored=c.ignored_requests, takeovers_refused=c.takeovers_refused)
        result.checks["malformed_requests is the sum of its causes"] = \
            c.malformed_requests == sum(result.counted[k] for k in REQUEST_FAULTS)
        result.checks["no receive error"] = c.socket_errors == 0
        result.figures["valid requests acted on"] = f"{c.requests_served}"
        result.checks["a valid start streams the true wrench"] = _box_still_streams(box)
    finally:
        fuzzer.close()
        box.close()
    result.seconds = time.monotonic() - start
    return result


def _follow_owner(data: bytes, me, owner, streaming: bool, allow_takeover: bool, result: FuzzResult):
    """The oracle's view of who has the stream after a valid request: (owner, streaming); a start
    the box must refuse (another address while a stream runs, no takeover) is expected counted."""
    code = struct.unpack_from("!H", data, 2)[0] & ~_EXTENDED
    target = (socket.inet_ntoa(data[8:12]), struct.unpack_from("!H", data, 12)[0]) if len(data) == 14 else me
    if code in _STARTS:
        if streaming and target != owner and not allow_takeover:
            result.expected["takeovers_refused"] += 1
            return owner, streaming
        return target, True
    if code == 0x0000:
        return owner, False
    return owner, streaming


def _box_still_streams(box: SimulatedNetFt) -> bool:
    with RdtClient(*box.address) as client:
        served = box.counters.requests_served
        client.stop()  # a stream the fuzz started elsewhere would refuse a takeover
        client.start()
        _wait(lambda: (box.poll(), box.counters.requests_served >= served + 2)[1],
              "the box serving a valid stop and start")
        box.publish(TRUE_WRENCH)
        samples = []
        _wait(lambda: samples.extend(client.drain_all()) or samples, "record 1 of the stream")
        streams_to_client = box.client == client.address
    return (streams_to_client and len(samples) == 1 and samples[0].rdt_sequence == 1
            and bool(np.max(np.abs(samples[0].wrench - TRUE_WRENCH)) <= 0.5e-6 + 1e-12))


def fuzz_client(malformed: int = 10_000, seed: int = 15, *, chunk: int = 100) -> FuzzResult:
    """Send datagrams to a fresh :class:`RdtClient` from a socket posing as its box, until
    ``malformed`` of them were invalid; every ``chunk`` of them is followed by the next valid
    record of the stream, which the client must return exactly as its newest sample.

    Raises:
        TimeoutError: The client did not read what was sent (it would have raised otherwise).
    """
    rng = random.Random(seed)
    result = FuzzResult("client", expected=dict.fromkeys(DATAGRAM_FAULTS, 0))
    start = time.monotonic()
    box = _udp_socket()
    client = RdtClient(*box.getsockname())
    fed = 0  # records in well-formed datagrams: each is accepted or dropped as late
    try:
        def deliver(valid: int) -> list:
            samples: list = []
            _wait(lambda: samples.extend(client.drain_all()) or client.counters.datagrams >= valid,
                  f"the client reading {valid} datagrams")
            return samples

        rdt, exact, rounds, sent = 0, 0, 0, 0
        previous = b""
        while result.invalid < malformed or rounds == 0:
            if previous:
                for _ in range(chunk):
                    data = _record_datagram(rng, previous)
                    kind = classify_datagram(data)
                    if kind == "records":
                        fed += len(data) // _RECORD
                    else:
                        result.expected[kind] += 1
                        result.invalid += 1
                    box.sendto(data, client.address)
                    result.sent += 1
            rdt += 1
            counts = [rng.randrange(-(2**31), 2**31) for _ in range(6)]
            previous = _record(rdt, 7 * rdt, counts)
            box.sendto(previous, client.address)
            sent = result.sent + rdt
            samples = deliver(sent)
            newest = samples[-1] if samples else None
            exact += (newest is not None and newest.rdt_sequence == rdt and newest.ft_sequence == 7 * rdt
                      and np.array_equal(newest.wrench, np.array(counts, dtype=float) / 1e6))
            rounds += 1
        c = client.counters
        result.counted = {cause: getattr(c, f"{cause}_datagrams") for cause in DATAGRAM_FAULTS}
        result.figures["valid records decoded exactly"] = f"{exact} of {rounds}"
        result.checks["the next valid record decoded exactly after every chunk"] = exact == rounds
        result.checks["malformed_datagrams is the sum of its causes"] = \
            c.malformed_datagrams == sum(result.counted.values())
        result.checks["every datagram read"] = c.datagrams == sent
        result.checks["every whole record accepted or dropped as late"] = \
            c.records + c.out_of_order + c.non_finite == fed + rdt
        result.checks["no socket error"] = c.socket_errors == 0 and c.unreachable == 0
    finally:
        client.close()
        box.close()
    result.seconds = time.monotonic() - start
    return result
