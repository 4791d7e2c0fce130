"""Read an ATI Net F/T or Axia box (or gen3_driver's simulated one) over RDT; print the wrenches.

Plain sockets and struct, no ROS and no other module of this package (not even its RDT codec), so
it checks a box independently of the node and runs on any python3 (``scripts/read_netft`` needs no
venv). Wire format: ati_rdt_protocol.md (big-endian; the
8-byte request !HHI with header 0x1234; the 36-byte record !III6i).

    scripts/read_netft --host 192.168.1.1 --count 10
    scripts/read_netft --port 49152 --count 1000 --quiet     # just the summary

Prints one line per record: rdt_sequence ft_sequence status Fx Fy Fz [N] Tx Ty Tz [N.m], then a
summary (records, lost, rate) on stderr. Exit code 0 when --count records arrived, 1 otherwise.
"""

import argparse
import socket
import struct
import sys
import time

__all__ = ["main"]

REQUEST = struct.Struct("!HHI")
RECORD = struct.Struct("!III6i")
HEADER, STOP, START_REALTIME, BIAS = 0x1234, 0x0000, 0x0002, 0x0042


def parse_args(argv):
    parser = argparse.ArgumentParser(prog="read_netft", description=__doc__.split("\n\n")[0])
    parser.add_argument("--host", default="127.0.0.1", help="box address (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=49152, help="RDT UDP port (default 49152)")
    parser.add_argument("--count", type=int, default=10, help="records to read (default 10)")
    parser.add_argument("--cpf", type=float, default=1e6, help="counts per N (default 1e6)")
    parser.add_argument("--cpt", type=float, default=1e6, help="counts per N.m (default 1e6)")
    parser.add_argument("--timeout", type=float, default=5.0,
                        help="give up after this long without a record [s] (default 5)")
    parser.add_argument("--bias", action="store_true", help="send software bias (0x0042) first")
    parser.add_argument("--quiet", action="store_true", help="print only the summary")
    args = parser.parse_args(argv)
    if args.count < 1 or args.cpf <= 0 or args.cpt <= 0 or args.timeout <= 0:
        parser.error("--count, --cpf, --cpt and --timeout must be positive")
    return args


def request(sock, command):
    try:
        sock.send(REQUEST.pack(HEADER, command, 0))
    except OSError:  # an ICMP "port unreachable" from an earlier send: the box is not there yet
        pass


def read(sock, args):
    """Yield records (rdt, ft, status, counts) until --count arrived or --timeout passed."""
    got, last_record, last_start = 0, time.monotonic(), 0.0
    while got < args.count:
        now = time.monotonic()
        if now - last_record > args.timeout:
            return
        if now - last_start > 0.1:  # the start itself may be lost: re-send while nothing comes
            request(sock, START_REALTIME)
            last_start = now
        try:
            data = sock.recv(65536)
        except (socket.timeout, ConnectionRefusedError):
            continue
        if not data or len(data) % RECORD.size:
            print(f"# ignored a datagram of {len(data)} bytes", file=sys.stderr)
            continue
        last_record = last_start = time.monotonic()
        for offset in range(0, len(data), RECORD.size):
            yield RECORD.unpack_from(data, offset)
            got += 1


def main(argv=None):
    args = parse_args(argv)
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.connect((args.host, args.port))  # only the box's replies get through
    sock.settimeout(0.05)
    if args.bias:
        request(sock, BIAS)
    if not args.quiet:
        print("# rdt_sequence ft_sequence status Fx Fy Fz [N] Tx Ty Tz [N.m]")
    records, lost, previous, start = 0, 0, None, time.monotonic()
    try:
        for rdt, ft, status, *counts in read(sock, args):
            if previous is not None:
                lost += max((rdt - previous) % 2**32 - 1, 0)
            previous, records = rdt, records + 1
            wrench = [c / args.cpf for c in counts[:3]] + [c / args.cpt for c in counts[3:]]
            if not args.quiet:
                print(f"{rdt} {ft} 0x{status:08x} " + " ".join(f"{x:+.9f}" for x in wrench),
                      flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        request(sock, STOP)
        sock.close()
    elapsed = time.monotonic() - start
    print(f"# {records} records, {lost} lost, {records / max(elapsed, 1e-9):.1f} records/s "
          f"from {args.host}:{args.port}", file=sys.stderr)
    return 0 if records >= args.count else 1


if __name__ == "__main__":
    sys.exit(main())
