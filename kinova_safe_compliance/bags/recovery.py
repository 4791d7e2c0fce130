"""Reading an unfinished MCAP file up to its last complete chunk: a killed or cut-short bag.

An MCAP file is finished by its summary and footer, which rosbags' reader needs (it seeks to
the end first). A recorder that is killed never writes them, nor ``metadata.yaml``; a copy cut
short loses them. Every chunk written before that is still whole: it holds its messages and,
in the first chunk rosbags writes, the schemas and channels. This module scans the file from
its start, record by record, and keeps each record whose declared length is in the file; the
first one that runs past the end is the cut, and nothing of it is read. A chunk that is whole
but does not decode is corruption, not a cut, and raises :class:`RecoveryError`.

The scanner is written here on :mod:`struct` rather than taken from the ``mcap`` package: its
stream reader returns a short read as data (only an empty read ends the file), so a cut chunk
or message would come back shortened instead of refused, and the completeness check is most
of the work anyway.
"""

from __future__ import annotations

import heapq
import mmap
from pathlib import Path
from struct import unpack_from
from typing import Iterator, NamedTuple

from rosbags.rosbag2.storage_mcap import decompress

from kinova_safe_compliance.errors import KinovaSafeComplianceError

__all__ = ["MAGIC", "RecoveredConnection", "RecoveredMcap", "RecoveryError", "is_unfinished"]

MAGIC = b"\x89MCAP0\r\n"
_FOOTER_START = b"\x02\x14\x00\x00\x00\x00\x00\x00\x00"  # opcode 0x02, length 20: the last 37 bytes hold it
_SCHEMA, _CHANNEL, _MESSAGE, _CHUNK, _DATA_END = 0x03, 0x04, 0x05, 0x06, 0x0F


class RecoveryError(KinovaSafeComplianceError):
    """The file is not an MCAP file, or a complete record in it does not decode (the bag
    reader reports it as a ``BagError``)."""


class RecoveredConnection(NamedTuple):
    """A channel of the file, shaped like the rosbags connection the bag reader uses."""

    id: int
    topic: str
    msgtype: str
    msgcount: int


class _Chunk(NamedTuple):
    start: int  # body offsets in the file
    end: int
    message_start_time: int


def is_unfinished(path: str | Path) -> bool:
    """True if the file lacks MCAP's closing footer and end magic (killed or cut short)."""
    with open(path, "rb") as f:
        head = f.read(len(MAGIC))
        size = f.seek(0, 2)
        if head != MAGIC or size < len(MAGIC) + 37:
            return head == MAGIC[:len(head)]  # an MCAP start (or empty); anything else is not MCAP
        f.seek(-37, 2)
        tail = f.read(37)
    return tail[-8:] != MAGIC or tail[:9] != _FOOTER_START


def _records(buf, start: int, end: int) -> Iterator[tuple[int, int, int]]:
    """(opcode, body start, body end) of each record of ``buf[start:end]`` that is complete."""
    pos = start
    while pos + 9 <= end:
        opcode, length = buf[pos], unpack_from("<Q", buf, pos + 1)[0]
        if pos + 9 + length > end:
            return
        yield opcode, pos + 9, pos + 9 + length
        pos += 9 + length


def _string(buf, pos: int) -> tuple[str, int]:
    (n,) = unpack_from("<I", buf, pos)
    return bytes(buf[pos + 4:pos + 4 + n]).decode(), pos + 4 + n


class RecoveredMcap:
    """The complete chunks of an unfinished MCAP file: channels, counts, messages.

    Args:
        path: the ``.mcap`` file.

    Attributes:
        connections: one per channel, with its message count in the complete chunks.
        message_count: messages in the complete chunks.
        start_ns, end_ns: the first and last message's log time [ns] (0 without messages).
        chunks: how many complete chunks were read.
        read_bytes, size: bytes of the file that are complete records, and the file's size.
        data_complete: the file holds its whole data section (it was cut in its summary or footer).

    Raises:
        RecoveryError: not an MCAP file, an unchunked message, or a complete chunk that does not
            decode (size, checksum or records).
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        with open(self.path, "rb") as f:
            self.size = f.seek(0, 2)
            self._buf = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) if self.size else b""
        head = bytes(self._buf[:len(MAGIC)])
        if head != MAGIC[:len(head)]:  # a file cut inside its magic (or empty) is an empty recording
            raise RecoveryError(f"{self.path} is not an MCAP file (no MCAP magic at its start)")
        self._schemas: dict[int, str] = {}
        self._channels: dict[int, tuple[str, int]] = {}
        self._counts: dict[int, int] = {}
        self._chunks: list[_Chunk] = []
        self.start_ns, self.end_ns, self.read_bytes, self.data_complete = 2**63 - 1, 0, len(head), False
        for opcode, start, end in _records(self._buf, len(MAGIC), self.size):
            self.read_bytes = end
            if opcode == _DATA_END:
                self.data_complete = True  # what follows is the summary: nothing more to recover
                break
            if opcode == _CHUNK:
                self._scan_chunk(start, end)
            elif opcode in (_SCHEMA, _CHANNEL):
                self._definition(opcode, self._buf, start)
            elif opcode == _MESSAGE:
                raise RecoveryError(f"{self.path}: messages outside chunks are not recovered")
        self.message_count = sum(self._counts.values())
        if not self.message_count:
            self.start_ns = 0
        self.chunks = len(self._chunks)
        self.connections = [RecoveredConnection(cid, topic, self._schemas.get(sid, ""), self._counts.get(cid, 0))
                            for cid, (topic, sid) in sorted(self._channels.items())]

    def _definition(self, opcode: int, buf, pos: int) -> None:
        (key,) = unpack_from("<H", buf, pos)
        if opcode == _SCHEMA:
            self._schemas[key] = _string(buf, pos + 2)[0]
        else:
            (schema_id,) = unpack_from("<H", buf, pos + 2)
            self._channels[key] = (_string(buf, pos + 4)[0], schema_id)

    def _decode(self, start: int, end: int) -> bytes:
        buf = self._buf
        try:
            _, _, size, crc = unpack_from("<QQQI", buf, start)  # message start and end times, sizes, CRC
            compression, pos = _string(buf, start + 28)
            (length,) = unpack_from("<Q", buf, pos)
            if pos + 8 + length > end:
                raise ValueError("its records run past the chunk's end")
            return decompress(bytes(buf[pos + 8:pos + 8 + length]), compression, size, crc)
        except Exception as error:  # noqa: BLE001 - struct, decompressor and rosbags errors alike
            raise RecoveryError(f"{self.path}: the chunk at byte {start - 9} is corrupt: "
                                f"{type(error).__name__}: {error}") from None

    def _scan_chunk(self, start: int, end: int) -> None:
        data = self._decode(start, end)
        counts, first, last = {}, 2**63 - 1, 0
        records = 0
        for opcode, rec, rec_end in _records(data, 0, len(data)):
            records = rec_end
            if opcode == _MESSAGE:
                if rec_end - rec < 22:
                    raise RecoveryError(f"{self.path}: the chunk at byte {start - 9} is corrupt: a message "
                                        f"record of {rec_end - rec} bytes")
                channel, _, log_time = unpack_from("<HIQ", data, rec)
                counts[channel] = counts.get(channel, 0) + 1
                first, last = min(first, log_time), max(last, log_time)
            elif opcode in (_SCHEMA, _CHANNEL):
                self._definition(opcode, data, rec)
        if records != len(data):
            raise RecoveryError(f"{self.path}: the chunk at byte {start - 9} is corrupt: a record runs past its end")
        for channel, n in counts.items():
            self._counts[channel] = self._counts.get(channel, 0) + n
        self.start_ns, self.end_ns = min(self.start_ns, first), max(self.end_ns, last)
        self._chunks.append(_Chunk(start, end, first))

    def _chunk_messages(self, index: int, wanted: set[int]) -> Iterator[tuple]:
        chunk = self._chunks[index]
        yield chunk.message_start_time, index, -1, 0, b""  # the chunk is decoded only when the merge reaches it
        data = self._decode(chunk.start, chunk.end)
        rows = []
        for opcode, rec, rec_end in _records(data, 0, len(data)):
            if opcode == _MESSAGE:
                channel, _, log_time = unpack_from("<HIQ", data, rec)
                if channel in wanted:
                    rows.append((log_time, index, len(rows), channel, data[rec + 22:rec_end]))
        rows.sort()  # by log time, then file order (rows are unique before the bytes)
        yield from rows

    def messages(self, connections=None) -> Iterator[tuple[RecoveredConnection, int, bytes]]:
        """(connection, log time [ns], CDR bytes) of the complete chunks, in log-time order
        (ties in file order), as rosbags' reader gives them; ``connections``: those to read."""
        chosen = {c.id: c for c in (self.connections if connections is None else connections)}
        merged = heapq.merge(*(self._chunk_messages(i, set(chosen)) for i in range(len(self._chunks))))
        for log_time, _, position, channel, raw in merged:
            if position >= 0:
                yield chosen[channel], log_time, raw

    def close(self) -> None:
        """Release the file's mapping."""
        if isinstance(self._buf, mmap.mmap):
            self._buf.close()
