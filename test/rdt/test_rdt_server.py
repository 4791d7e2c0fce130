"""Tests of the simulated box, driven by plain UDP sockets playing the client."""

import select

import numpy as np
import pytest

from kinova_safe_compliance.rdt import (
    Device, RdtCommand, RdtError, SimulatedNetFt, StreamMode, Transducer, decode_datagram,
    encode_extended_request, encode_request)

W = np.array([1.0, -2.0, 3.0, 0.1, -0.2, 0.3])
W_COUNTS = [1_000_000, -2_000_000, 3_000_000, 100_000, -200_000, 300_000]


@pytest.fixture
def request_to(until):
    """Send a request from ``sock`` and poll the server until it has read it."""

    def send(server, sock, command, count=0):
        sock.sendto(encode_request(command, count), server.address)
        until(lambda: server.poll() > 0)

    return send


def records(recv, sock):
    return decode_datagram(recv(sock))


def test_realtime_stream_numbers_records_from_one(server, make_socket, request_to, recv):
    sock = make_socket()
    request_to(server, sock, RdtCommand.START_REALTIME)
    assert server.mode is StreamMode.REALTIME and server.client == sock.getsockname()
    for i in range(1, 4):
        assert server.publish(W * i) == 1
        (record,) = records(recv, sock)
        assert (record.rdt_sequence, record.ft_sequence, record.status) == (i, 7 * i, 0)
        assert list(record.counts) == [c * i for c in W_COUNTS]
    assert (server.counters.records_sent, server.counters.datagrams_sent) == (3, 3)


def test_ft_sequence_advances_by_the_step_even_when_idle(make_server, make_socket, request_to,
                                                         recv):
    server = make_server(ft_sequence_step=3)
    server.publish(W)  # idle: nothing sent, but the internal counter runs
    sock = make_socket()
    request_to(server, sock, RdtCommand.START_REALTIME)
    server.publish(W)
    server.publish(W)
    assert [records(recv, sock)[0].ft_sequence for _ in range(2)] == [6, 9]


def test_replies_come_from_the_bound_port(server, make_socket, request_to, until):
    sock = make_socket()
    request_to(server, sock, RdtCommand.START_REALTIME)
    server.publish(W)

    def attempt():
        try:
            return sock.recvfrom(64)
        except BlockingIOError:
            return None

    data, source = until(attempt)
    assert len(data) == 36 and source == server.address


def test_buffered_stream_packs_k_records(make_server, make_socket, request_to, recv):
    server = make_server(buffer_size=4)
    sock = make_socket()
    request_to(server, sock, RdtCommand.START_BUFFERED)
    sent = [server.publish(W) for _ in range(8)]
    assert sent == [0, 0, 0, 4, 0, 0, 0, 4]
    first, second = records(recv, sock), records(recv, sock)
    assert [r.rdt_sequence for r in first + second] == list(range(1, 9))
    assert (server.counters.records_sent, server.counters.datagrams_sent) == (8, 2)


def test_sample_count_stops_the_stream_and_flushes(make_server, make_socket, request_to, recv):
    server = make_server(buffer_size=4)
    sock = make_socket()
    request_to(server, sock, RdtCommand.START_BUFFERED, 6)
    assert [server.publish(W) for _ in range(9)] == [0, 0, 0, 4, 0, 2, 0, 0, 0]
    assert [len(records(recv, sock)) for _ in range(2)] == [4, 2]
    assert server.mode is StreamMode.IDLE
    request_to(server, sock, RdtCommand.START_REALTIME, 2)
    assert [server.publish(W) for _ in range(4)] == [1, 1, 0, 0]
    assert server.counters.records_sent == 8


def test_stop_stops_and_restart_resets_rdt_but_not_ft(server, make_socket, request_to, recv):
    sock = make_socket()
    request_to(server, sock, RdtCommand.START_REALTIME)
    for _ in range(3):
        server.publish(W)
        records(recv, sock)
    request_to(server, sock, RdtCommand.STOP)
    assert [server.publish(W) for _ in range(5)] == [0] * 5
    assert server.counters.records_sent == 3
    assert server.ft_sequence == 8 * 7  # the internal counter kept running
    request_to(server, sock, RdtCommand.START_REALTIME)
    server.publish(W)
    (record,) = records(recv, sock)
    assert (record.rdt_sequence, record.ft_sequence) == (1, 9 * 7)


def test_republish_sends_the_newest_sample_again_as_the_next_record(make_server, make_socket, request_to, recv):
    server = make_server(transducer=Transducer(noise_std=[0.01] * 6, rng=np.random.default_rng(3)))
    sock = make_socket()
    assert server.republish() == 0  # idle, nothing sampled
    request_to(server, sock, RdtCommand.START_REALTIME)
    assert server.republish() == 0  # streaming, nothing sampled yet
    server.publish(W)
    (first,) = records(recv, sock)
    assert server.republish() == 1 and server.republish() == 1
    copies = [records(recv, sock)[0] for _ in range(2)]
    assert [c.rdt_sequence for c in copies] == [2, 3]
    assert all((c.ft_sequence, c.status, c.counts) == (first.ft_sequence, first.status, first.counts) for c in copies)
    server.publish(W)  # a new sample: new noise, the next ft_sequence, the stream goes on
    (after,) = records(recv, sock)
    assert (after.rdt_sequence, after.ft_sequence) == (4, 14) and after.counts != first.counts
    request_to(server, sock, RdtCommand.STOP)
    assert server.republish() == 0 and server.counters.records_sent == 4


def test_bias_zeroes_at_the_current_load_and_keeps_streaming(server, make_socket, request_to,
                                                             recv):
    sock = make_socket()
    request_to(server, sock, RdtCommand.START_REALTIME)
    server.publish(W)
    records(recv, sock)
    request_to(server, sock, RdtCommand.SET_SOFTWARE_BIAS)
    assert server.mode is StreamMode.REALTIME
    server.publish(W)
    (zeroed,) = records(recv, sock)
    server.publish(W + [0, 0, 0.5, 0, 0, 0])
    (delta,) = records(recv, sock)
    assert (zeroed.rdt_sequence, delta.rdt_sequence) == (2, 3)
    assert zeroed.counts == (0,) * 6
    assert delta.counts == (0, 0, 500_000, 0, 0, 0)


def test_newest_requester_wins(server, make_socket, request_to, recv):
    first, second = make_socket(), make_socket()
    request_to(server, first, RdtCommand.START_REALTIME)
    server.publish(W)
    assert records(recv, first)[0].rdt_sequence == 1
    request_to(server, second, RdtCommand.START_REALTIME)
    server.publish(W)
    assert records(recv, second)[0].rdt_sequence == 1
    with pytest.raises(BlockingIOError):  # loopback delivers synchronously: nothing is coming
        first.recv(64)
    assert server.client == second.getsockname()
    assert server.counters.clients_seen == 2
    assert (server.counters.takeovers, server.counters.takeovers_refused) == (1, 0)


def test_a_restart_by_the_same_client_is_no_takeover(server, make_socket, request_to):
    sock = make_socket()
    for command in (RdtCommand.START_REALTIME, RdtCommand.START_BUFFERED, RdtCommand.START_REALTIME):
        request_to(server, sock, command)
    assert server.counters.takeovers == 0 and server.counters.requests_served == 3


def test_without_takeover_the_box_keeps_its_client(make_server, make_socket, request_to, recv):
    server = make_server(allow_takeover=False)
    first, second = make_socket(), make_socket()
    request_to(server, first, RdtCommand.START_REALTIME)
    server.publish(W)
    assert records(recv, first)[0].rdt_sequence == 1
    for command in (RdtCommand.START_REALTIME, RdtCommand.START_BUFFERED):
        request_to(server, second, command)  # ignored while the first one streams
    server.publish(W)
    assert records(recv, first)[0].rdt_sequence == 2  # the stream goes on, not restarted
    with pytest.raises(BlockingIOError):
        second.recv(64)
    c = server.counters
    assert (c.takeovers, c.takeovers_refused, c.requests_served, c.clients_seen) == (0, 2, 1, 1)
    request_to(server, second, RdtCommand.STOP)  # a stop is obeyed from anyone, as on the box
    assert server.mode is StreamMode.IDLE
    request_to(server, second, RdtCommand.START_REALTIME)  # no stream runs: anyone may start one
    server.publish(W)
    assert records(recv, second)[0].rdt_sequence == 1 and server.client == second.getsockname()
    assert server.counters.takeovers_refused == 2


def test_without_takeover_a_finished_stream_is_free_for_another_client(make_server, make_socket,
                                                                        request_to, recv):
    server = make_server(allow_takeover=False)
    first, second = make_socket(), make_socket()
    request_to(server, first, RdtCommand.START_REALTIME, 1)
    server.publish(W)
    assert server.mode is StreamMode.IDLE  # sample_count reached
    request_to(server, second, RdtCommand.START_REALTIME)
    server.publish(W)
    assert records(recv, second)[0].rdt_sequence == 1 and server.counters.takeovers_refused == 0


def test_a_huge_sample_count_streams_and_counts_down(server, make_socket, request_to, recv):
    sock = make_socket()
    request_to(server, sock, RdtCommand.START_REALTIME, 2**32 - 1)
    for i in range(1, 4):
        server.publish(W)
        assert records(recv, sock)[0].rdt_sequence == i
    assert server.mode is StreamMode.REALTIME and server.counters.malformed_requests == 0


def test_extended_request_streams_elsewhere(server, make_socket, serve_until, recv):
    requester, target = make_socket(), make_socket()
    host, port = target.getsockname()
    requester.sendto(encode_extended_request(RdtCommand.START_REALTIME, 0, host, port),
                     server.address)
    serve_until(server, lambda: server.mode is StreamMode.REALTIME)
    server.publish(W)
    assert records(recv, target)[0].counts == tuple(W_COUNTS)
    assert server.client == (host, port)


def test_axia_accepts_0x0001_and_ignores_net_ft_only_commands(make_server, make_socket,
                                                              request_to, recv):
    netft = make_server()
    sock = make_socket()
    request_to(netft, sock, RdtCommand.START_SINGLE_BLOCK_AXIA)
    assert netft.mode is StreamMode.IDLE and netft.counters.ignored_requests == 1
    axia = make_server(transducer=Transducer(device=Device.AXIA))
    request_to(axia, sock, RdtCommand.RESET_THRESHOLD_LATCH)
    request_to(axia, sock, RdtCommand.START_SINGLE_BLOCK_AXIA)
    assert axia.mode is StreamMode.REALTIME and axia.counters.ignored_requests == 1
    axia.publish([0, 0, 1500.0, 0, 0, 0])  # 107 % of the Mini58-like Fz range
    assert records(recv, sock)[0].status == 0xC0000000


def test_status_bits_in_records(server, make_socket, request_to, recv):
    sock = make_socket()
    request_to(server, sock, RdtCommand.START_REALTIME)
    server.publish([0, 0, 1500.0, 0, 0, 0])
    assert records(recv, sock)[0].status == 0x80020000
    server.monitor_latched = True
    server.publish(W)
    assert records(recv, sock)[0].status == 0x80010000
    request_to(server, sock, RdtCommand.RESET_THRESHOLD_LATCH)
    server.publish(W)
    assert records(recv, sock)[0].status == 0


def test_fuzzed_requests_are_counted_and_ignored(server, make_socket, serve_until, recv):
    rng = np.random.default_rng(2024)
    sock = make_socket()
    valid = {c.value for c in RdtCommand}
    unknown = [c for c in range(0x8000) if c not in valid]
    datagrams = []
    for i in range(300):
        kind = i % 5
        if kind == 0:  # short
            datagrams.append(rng.bytes(int(rng.integers(0, 8))))
        elif kind == 1:  # long, anything inside
            datagrams.append(b"\x12\x34" + rng.bytes(int(rng.integers(13, 300))))
        elif kind == 2:  # wrong header
            header = int(rng.integers(0, 0x10000)) | 1  # odd, so never 0x1234
            datagrams.append(header.to_bytes(2, "big") + b"\x00\x02" + rng.bytes(4))
        elif kind == 3:  # right header, unknown command
            command = unknown[int(rng.integers(0, len(unknown)))]
            datagrams.append(b"\x12\x34" + command.to_bytes(2, "big") + rng.bytes(4))
        else:  # extended flag on an 8-byte request
            datagrams.append(b"\x12\x34\x80\x02" + rng.bytes(4))
    for start in range(0, len(datagrams), 50):  # batches stay far below the receive buffer
        for data in datagrams[start:start + 50]:
            sock.sendto(data, server.address)
        target = start + len(datagrams[start:start + 50])
        serve_until(server, lambda: server.counters.malformed_requests == target)
    c = server.counters
    assert c.malformed_requests == 300
    # one cause per kind: short, longer than any request (15-301 bytes), header, length, command
    assert (c.short_requests, c.oversized_requests, c.bad_header_requests, c.bad_length_requests,
            c.unknown_command_requests, c.bad_destination_requests) == (60, 60, 60, 60, 60, 0)
    assert server.mode is StreamMode.IDLE and server.counters.records_sent == 0
    sock.sendto(encode_request(RdtCommand.START_REALTIME), server.address)
    serve_until(server, lambda: server.mode is StreamMode.REALTIME)
    server.publish(W)
    assert records(recv, sock)[0].rdt_sequence == 1


def test_fileno_signals_pending_requests(server, make_socket, until):
    make_socket().sendto(encode_request(RdtCommand.START_REALTIME), server.address)
    until(lambda: select.select([server], [], [], 0)[0])
    assert server.poll() == 1 and server.counters.requests_served == 1
    assert select.select([server], [], [], 0)[0] == []


def test_port_zero_binds_a_free_port_and_close_is_idempotent():
    server = SimulatedNetFt(port=0)
    assert server.address[0] == "127.0.0.1" and server.address[1] > 0
    server.close()
    server.close()


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"buffer_size": 41}, r"^buffer_size = 41 is invalid; expected an integer in 1\.\.40$"),
    ({"buffer_size": 0}, r"^buffer_size = 0 is invalid"),
    ({"ft_sequence_step": 0}, r"^ft_sequence_step = 0 is invalid"),
    ({"port": 70000}, r"^port = 70000 is invalid; expected an integer in 0\.\.65535$"),
    ({"allow_takeover": "no"}, r"^allow_takeover = 'no' is invalid; expected a bool$"),
])
def test_bad_parameters_are_rejected(kwargs, message):
    with pytest.raises(RdtError, match=message):
        SimulatedNetFt(**{"port": 0, **kwargs})


def test_publish_rejects_non_finite_wrench(server):
    with pytest.raises(RdtError, match=r"^wrench must be finite"):
        server.publish([np.nan] * 6)
