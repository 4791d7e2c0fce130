"""Tests of the RDT client against a fake box: a plain UDP socket that sends crafted datagrams."""

import select
import time

import numpy as np
import pytest

from kinova_safe_compliance.rdt import (
    RdtCommand, RdtError, RdtRecord, StatusLevel, encode_record, encode_records, encode_request)

COUNTS = (1_000_000, -2_000_000, 3_000_000, 100_000, -200_000, 300_000)


def record(rdt, ft=None, status=0, counts=COUNTS):
    return RdtRecord(rdt, 7 * rdt if ft is None else ft, status, counts)


@pytest.fixture
def box(make_socket):
    """The fake box: a bound socket the client connects to."""
    return make_socket()


@pytest.fixture
def client(box, make_client):
    return make_client(box.getsockname())


@pytest.fixture
def send(box, client):
    """Send datagrams from the box to the client."""

    def send_all(*datagrams):
        for data in datagrams:
            box.sendto(data, client.address)

    return send_all


@pytest.fixture
def drained(client, until):
    """Drain until ``client.counters.datagrams`` reaches ``n``; return the newest sample seen."""

    def drain(n):
        newest = [None]

        def done():
            sample = client.drain()
            newest[0] = newest[0] if sample is None else sample
            return client.counters.datagrams >= n

        until(done)
        return newest[0]

    return drain


def test_requests_on_the_wire(box, client, recv):
    client.start()
    client.bias()
    client.stop()
    client.bias()  # not streaming: bias only
    client.start(5, buffered=True)
    wire = [recv(box) for _ in range(6)]
    assert [w.hex(" ") for w in wire] == [
        "12 34 00 02 00 00 00 00", "12 34 00 42 00 00 00 00", "12 34 00 02 00 00 00 00",
        "12 34 00 00 00 00 00 00", "12 34 00 42 00 00 00 00", "12 34 00 03 00 00 00 05"]


def test_record_to_si_with_status(box, make_client, until):
    client = make_client(box.getsockname(), counts_per_force=1e3, counts_per_torque=1e4)
    box.sendto(encode_record(record(1, ft=99, status=0x80020000)), client.address)
    sample = until(client.drain)
    assert sample.wrench.tolist() == [1000.0, -2000.0, 3000.0, 10.0, -20.0, 30.0]
    assert (sample.rdt_sequence, sample.ft_sequence) == (1, 99)
    assert sample.status.saturated and sample.status.level is StatusLevel.ERROR


def test_gaps_are_counted_as_lost(client, send, drained):
    send(*(encode_record(record(s)) for s in (1, 2, 5, 6, 10)))
    assert drained(5).rdt_sequence == 10
    counters = client.counters
    assert (counters.records, counters.lost, counters.out_of_order) == (5, 5, 0)


def test_duplicates_and_late_records_are_dropped(client, send, drained):
    send(*(encode_record(record(s)) for s in (1, 2, 3, 2, 3)))
    assert drained(5).rdt_sequence == 3
    assert (client.counters.records, client.counters.out_of_order) == (3, 2)
    send(encode_record(record(2)))
    drained(6)
    assert client.drain() is None  # a late record is never returned as the newest


def test_buffered_datagram_yields_the_newest(client, send, drained):
    send(encode_records([record(s, counts=(s,) * 6) for s in range(1, 11)]))
    sample = drained(1)
    assert sample.rdt_sequence == 10 and sample.wrench.tolist() == [1e-5] * 6
    assert client.counters.records == 10


def test_ft_sequence_anomalies_are_counted_not_dropped(client, send, drained):
    send(*(encode_record(record(s, ft=f)) for s, f in ((1, 70), (2, 77), (3, 77), (4, 10))))
    assert drained(4).rdt_sequence == 4
    assert (client.counters.records, client.counters.ft_sequence_anomalies) == (4, 2)


def test_start_discards_stale_datagrams(client, send, until):
    send(encode_records([record(1), record(2)]))  # one datagram: readable means all of it
    until(lambda: select.select([client], [], [], 0)[0])
    client.start()
    assert client.counters.stale_discarded == 1 and client.drain() is None
    assert client.counters.records == 0


def test_a_start_that_keeps_pending_datagrams_loses_nothing_across_the_restart(client, send, drained, until):
    """A start re-sent on silence, with a record that came in meanwhile: the record is new."""
    client.start()
    send(encode_record(record(1)), encode_record(record(2)))
    assert drained(2).rdt_sequence == 2
    send(encode_record(record(3)))  # arrives just as the start is re-sent
    until(lambda: select.select([client], [], [], 0)[0])
    client.start(discard_pending=False)
    send(encode_record(record(1)), encode_record(record(2)))  # the box restarted its stream at 1
    seen = []
    until(lambda: (seen.extend(client.drain_all()), client.counters.datagrams >= 5)[1])
    assert [s.rdt_sequence for s in seen] == [3, 1, 2]
    counters = client.counters
    assert (counters.stale_discarded, counters.lost, counters.out_of_order, counters.stream_restarts) == (0, 0, 0, 1)


def test_a_start_re_sent_as_the_box_began_the_previous_stream_loses_nothing(client, send, drained, until):
    client.start()
    send(*(encode_record(record(s)) for s in range(1, 4)))
    drained(3)
    client.start()  # start A: the box begins a new stream at 1...
    send(encode_record(record(1, ft=700)))
    until(lambda: select.select([client], [], [], 0)[0])
    client.start(discard_pending=False)  # ...and start B goes out before A's record 1 is read
    send(encode_record(record(1, ft=707)), encode_record(record(2, ft=714)))  # B's stream
    seen = []
    until(lambda: (seen.extend(client.drain_all()), client.counters.datagrams >= 6)[1])
    assert [(s.rdt_sequence, s.ft_sequence) for s in seen] == [(1, 700), (1, 707), (2, 714)]
    assert (client.counters.lost, client.counters.out_of_order) == (0, 0)


def test_datagrams_from_elsewhere_never_arrive(client, make_socket, send, drained):
    make_socket().sendto(encode_record(record(1, counts=(7,) * 6)), client.address)
    send(encode_record(record(1)))
    sample = drained(1)
    assert sample.wrench.tolist() == [1.0, -2.0, 3.0, 0.1, -0.2, 0.3]
    assert client.drain() is None and client.counters.datagrams == 1


def test_fuzzed_datagrams_never_come_out(client, send, drained):
    rng = np.random.default_rng(99)
    sent, valid, bad, seq = 0, 0, 0, 0
    for _ in range(30):  # 30 batches of 12: well below any receive buffer
        batch, newest = [], None
        for j in range(12):
            kind = int(rng.integers(0, 4))
            if j == 11 or kind == 0:  # a valid record with random counts
                seq += 1
                counts = tuple(int(c) for c in rng.integers(-(2**31), 2**31, 6))
                batch.append(encode_record(record(seq, counts=counts)))
                newest, valid = counts, valid + 1
            elif kind == 1:  # short
                batch.append(rng.bytes(int(rng.integers(0, 36))))
                bad += 1
            elif kind == 2:  # long, not whole records
                k = int(rng.integers(1, 40))
                batch.append(rng.bytes(36 * k + int(rng.integers(1, 36))))
                bad += 1
            else:  # a request sent back at the client: the wrong header for a record
                batch.append(encode_request(RdtCommand.START_REALTIME))
                bad += 1
        send(*batch)
        sent += len(batch)
        sample = drained(sent)
        assert sample is not None and sample.rdt_sequence == seq
        assert np.array_equal(sample.wrench, np.array(newest) / 1e6)
        assert np.all(np.isfinite(sample.wrench))
    counters = client.counters
    assert (counters.records, counters.malformed_datagrams) == (valid, bad)
    assert (counters.lost, counters.out_of_order, counters.datagrams) == (0, 0, sent)
    causes = (counters.empty_datagrams, counters.short_datagrams, counters.partial_record_datagrams,
              counters.oversized_datagrams)
    assert sum(causes) == bad and counters.oversized_datagrams == 0


def test_malformed_datagrams_are_counted_per_cause(client, send, drained):
    send(b"", bytes(1), bytes(35), bytes(37), bytes(36 * 40 + 35), bytes(36 * 41), bytes(36 * 1800),
         encode_records([record(1), record(2)]))
    assert drained(8).rdt_sequence == 2
    c = client.counters
    assert (c.empty_datagrams, c.short_datagrams, c.partial_record_datagrams, c.oversized_datagrams) == (1, 2, 2, 2)
    assert (c.malformed_datagrams, c.records, c.lost, c.out_of_order) == (7, 2, 0, 0)


def _nobody_at(make_socket):
    closed = make_socket()
    address = closed.getsockname()
    closed.close()
    return address


def test_nobody_listening_is_counted_as_unreachable_not_raised(make_socket, make_client, until):
    client = make_client(_nobody_at(make_socket))
    client.start()  # comes back as ICMP port unreachable: the socket turns readable
    until(lambda: select.select([client], [], [], 0)[0])
    assert client.drain() is None and client.counters.unreachable == 1
    assert not select.select([client], [], [], 0)[0]  # reading the error cleared it
    for _ in range(3):
        client.start()  # each start is refused in turn; none raises
        until(lambda: select.select([client], [], [], 0)[0])
        time.sleep(0.001)
    client.start()  # the pending error is reported by the send: counted, and the send retried
    client.stop()
    until(lambda: client.drain() is None and client.counters.unreachable >= 6)
    c = client.counters
    assert (c.records, c.datagrams, c.malformed_datagrams, c.socket_errors) == (0, 0, 0, 0)


def test_a_pending_icmp_error_is_not_a_waiting_datagram(make_socket, make_client, until):
    client = make_client(_nobody_at(make_socket))
    client.start()
    until(lambda: select.select([client], [], [], 0)[0])  # what select says: readable
    assert client.datagram_waiting() is False and client.unreachable == 1
    assert client.datagram_waiting() is False and client.unreachable == 1  # read once


def test_datagram_waiting_peeks_without_reading(client, send, until):
    assert client.datagram_waiting() is False
    send(encode_record(record(1)))
    until(client.datagram_waiting)
    assert client.datagram_waiting() and client.counters.datagrams == 0
    assert until(client.drain).rdt_sequence == 1
    assert client.datagram_waiting() is False


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"port": 0}, r"^port = 0 is invalid; expected an integer in 1\.\.65535$"),
    ({"counts_per_force": 0.0}, r"^counts_per_force = 0.0 is invalid"),
    ({"reorder_window": 0}, r"^reorder_window = 0 is invalid"),
    ({"max_datagrams_per_drain": 0}, r"^max_datagrams_per_drain = 0 is invalid"),
])
def test_bad_parameters_are_rejected(make_client, kwargs, message):
    port = kwargs.pop("port", 49152)
    with pytest.raises(RdtError, match=message):
        make_client(("127.0.0.1", port), **kwargs)
