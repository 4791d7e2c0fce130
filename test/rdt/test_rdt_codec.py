"""Tests of the RDT wire codec against the reference's byte vectors."""

import numpy as np
import pytest

from kinova_safe_compliance.errors import KinovaSafeComplianceError
from kinova_safe_compliance.rdt import (
    DATAGRAM_FAULTS, REQUEST_FAULTS, RdtCommand, RdtError, RdtRecord, RdtRequest, decode_datagram,
    decode_record, decode_request, encode_extended_request, encode_record, encode_records,
    encode_request)

REQUEST_VECTORS = [  # ati_rdt_protocol.md §2.1
    (RdtCommand.START_REALTIME, 0, "12 34 00 02 00 00 00 00"),
    (RdtCommand.STOP, 0, "12 34 00 00 00 00 00 00"),
    (RdtCommand.SET_SOFTWARE_BIAS, 0, "12 34 00 42 00 00 00 00"),
    (RdtCommand.START_BUFFERED, 1000, "12 34 00 03 00 00 03 e8"),
]
ATI_EXTENDED = bytes([0x12, 0x34, 0x80, 0x02, 0, 0, 0, 0, 224, 0, 5, 128, 0x6E, 0x5A])  # §2.3
RECORD = RdtRecord(7, 123456, 0x80020000, (1, -1, 1_000_000, -(2**31), 2**31 - 1, 0))
RECORD_HEX = ("00000007 0001e240 80020000 00000001 ffffffff 000f4240 80000000 7fffffff 00000000")


def test_command_codes_match_the_reference():
    assert {c.name: c.value for c in RdtCommand} == {
        "STOP": 0x0000, "START_SINGLE_BLOCK_AXIA": 0x0001, "START_REALTIME": 0x0002,
        "START_BUFFERED": 0x0003, "START_MULTI_UNIT": 0x0004, "RESET_THRESHOLD_LATCH": 0x0041,
        "SET_SOFTWARE_BIAS": 0x0042}


@pytest.mark.parametrize(("command", "count", "hex_bytes"), REQUEST_VECTORS)
def test_request_vectors_encode_and_decode(command, count, hex_bytes):
    assert encode_request(command, count) == bytes.fromhex(hex_bytes)
    assert decode_request(bytes.fromhex(hex_bytes)) == RdtRequest(command, count)


def test_extended_request_matches_ati_example():
    assert encode_extended_request(RdtCommand.START_REALTIME, 0, "224.0.5.128", 28250) \
        == ATI_EXTENDED
    request = decode_request(ATI_EXTENDED)
    assert request == RdtRequest(RdtCommand.START_REALTIME, 0, ("224.0.5.128", 28250))
    assert request.encode() == ATI_EXTENDED


@pytest.mark.parametrize("command", list(RdtCommand))
@pytest.mark.parametrize("count", [0, 1, 0xDEADBEEF, 2**32 - 1])
def test_request_round_trip(command, count):
    for request in (RdtRequest(command, count), RdtRequest(command, count, ("10.1.2.3", 9))):
        data = request.encode()
        assert len(data) == (8 if request.destination is None else 14)
        assert decode_request(data) == request


def test_record_vector():
    data = encode_record(RECORD)
    assert data == bytes.fromhex(RECORD_HEX)
    assert len(data) == 36
    assert decode_record(data) == RECORD


def test_buffered_datagram_splits_into_records_oldest_first():
    rng = np.random.default_rng(3)
    records = [RdtRecord(i + 1, 7 * i, int(rng.integers(0, 2**32)),
                         tuple(int(c) for c in rng.integers(-(2**31), 2**31, 6)))
               for i in range(40)]
    data = encode_records(records)
    assert len(data) == 40 * 36
    assert decode_datagram(data) == records
    assert decode_datagram(data[:36]) == records[:1]


@pytest.mark.parametrize(("data", "message"), [
    (b"\x12\x34\x00", "RDT request of 3 bytes; expected 8 (or 14 for an extended request)"),
    (b"", "RDT request of 0 bytes; expected 8 (or 14 for an extended request)"),
    (bytes.fromhex("43 21 00 02 00 00 00 00"), "RDT request header 0x4321; expected 0x1234"),
    (bytes.fromhex("12 34 00 02 00 00 00 00 00"),
     "standard RDT request (command 0x0002) of 9 bytes; expected 8"),
    (bytes.fromhex("12 34 80 02 00 00 00 00"),
     "extended RDT request (command 0x8002) of 8 bytes; expected 14"),
    (ATI_EXTENDED[:-2] + b"\x00\x00", "destination port = 0 is invalid; expected an integer in "
                                      "1..65535"),
])
def test_malformed_requests_raise_with_what_was_received(data, message):
    with pytest.raises(RdtError) as info:
        decode_request(data)
    assert str(info.value) == message


def test_unknown_command_lists_the_valid_ones():
    with pytest.raises(RdtError) as info:
        decode_request(bytes.fromhex("12 34 00 05 00 00 00 00"))
    assert str(info.value).startswith(
        "unknown RDT command 0x0005; expected one of 0x0000 (STOP), 0x0001 (START_SINGLE_BLOCK_"
        "AXIA), 0x0002 (START_REALTIME)")
    assert isinstance(info.value, KinovaSafeComplianceError)


@pytest.mark.parametrize(("length", "message"), [
    (0, "RDT datagram of 0 bytes; expected a positive multiple of 36 (k records)"),
    (35, "RDT datagram of 35 bytes; expected a positive multiple of 36 (k records)"),
    (73, "RDT datagram of 73 bytes; expected a positive multiple of 36 (k records)"),
])
def test_malformed_datagrams_raise(length, message):
    with pytest.raises(RdtError) as info:
        decode_datagram(bytes(length))
    assert str(info.value) == message


@pytest.mark.parametrize(("data", "cause"), [
    (b"", "short"),
    (b"\x12\x34\x00\x02\x00\x00\x00", "short"),
    (bytes.fromhex("12 34 00 02 00 00 00 00") + bytes(7), "oversized"),  # 15 bytes
    (bytes(1400), "oversized"),
    (bytes.fromhex("43 21 00 02 00 00 00 00"), "header"),
    (bytes.fromhex("12 34 00 02 00 00 00 00 00"), "length"),
    (bytes.fromhex("12 34 80 02 00 00 00 00"), "length"),
    (bytes.fromhex("12 34 00 02 00 00 00 00") + bytes(6), "length"),  # 14 bytes, not extended
    (bytes.fromhex("12 34 00 05 00 00 00 00"), "command"),
    (bytes.fromhex("12 34 ff ff ff ff ff ff") + bytes(6), "command"),
    (ATI_EXTENDED[:-2] + b"\x00\x00", "destination"),
])
def test_each_refused_request_names_its_cause(data, cause):
    with pytest.raises(RdtError) as info:
        decode_request(data)
    assert info.value.cause == cause and cause in REQUEST_FAULTS


def test_any_sample_count_is_valid():
    for count in (0, 1, 2**31, 2**32 - 1):
        data = encode_request(RdtCommand.START_BUFFERED, count)
        assert decode_request(data) == RdtRequest(RdtCommand.START_BUFFERED, count)


def test_an_oversized_request_says_so():
    with pytest.raises(RdtError, match="^RDT request of 15 bytes; no request is longer than 14$"):
        decode_request(bytes(15))


@pytest.mark.parametrize(("length", "cause"), [
    (0, "empty"), (1, "short"), (35, "short"), (37, "partial_record"), (40 * 36 + 1, "partial_record"),
    (41 * 36, "oversized"), (1800 * 36, "oversized"),
])
def test_each_refused_datagram_names_its_cause(length, cause):
    with pytest.raises(RdtError) as info:
        decode_datagram(bytes(length))
    assert info.value.cause == cause and cause in DATAGRAM_FAULTS


def test_more_than_40_records_is_not_a_datagram_of_a_box():
    records = encode_records([RdtRecord(i + 1, 7 * i, 0, (0,) * 6) for i in range(41)])
    with pytest.raises(RdtError, match="^RDT datagram of 41 records; a box sends at most 40 per datagram$"):
        decode_datagram(records)
    assert len(decode_datagram(records[:40 * 36])) == 40


def test_decode_record_needs_exactly_36_bytes():
    with pytest.raises(RdtError, match="^RDT record of 72 bytes; expected 36$"):
        decode_record(bytes(72))


@pytest.mark.parametrize("count", [-1, 2**32, 1.5, True, "3"])
def test_encode_rejects_bad_sample_count(count):
    with pytest.raises(RdtError, match=r"^sample_count = .* is invalid; expected an integer in "
                                       r"0\.\.4294967295$"):
        encode_request(RdtCommand.START_REALTIME, count)


def test_encode_rejects_bad_command_address_and_record_fields():
    with pytest.raises(RdtError, match="^unknown RDT command 0x0007"):
        encode_request(7)
    with pytest.raises(RdtError, match="^destination address '1.2.3' is not a dotted IPv4"):
        encode_extended_request(RdtCommand.START_REALTIME, 0, "1.2.3", 80)
    with pytest.raises(RdtError, match="^RDT record field out of range"):
        encode_record(RdtRecord(1, 0, 0, (2**31, 0, 0, 0, 0, 0)))
    with pytest.raises(RdtError, match="^RDT record needs 6 counts; received 5$"):
        encode_record(RdtRecord(1, 0, 0, (0,) * 5))


def test_numpy_integers_are_accepted_as_sample_count():
    assert encode_request(RdtCommand.START_BUFFERED, np.int64(1000)) == \
        bytes.fromhex("12 34 00 03 00 00 03 e8")
