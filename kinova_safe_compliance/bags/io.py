"""rosbag2 bags without rosbag2: writing and reading with rosbags (no ROS import).

Bags are standard rosbag2 (metadata version 9, MCAP by default, sqlite3 as an option) that
Jazzy's ``ros2 bag`` and Foxglove open. A bag is written into ``<path>.partial/<name>`` and moved
to ``<path>`` only when it was closed cleanly, so nothing half-written ever looks complete.
Reading turns the graph's message types into numpy arrays keyed by topic.

No recorded data lost. rosbags' MCAP writer keeps its chunk in memory until it exceeds 1 MiB
(about 1 s of the graph's four 1 kHz topics, minutes of a slow topic), the file's header in
Python's 8 KiB buffer until then, and writes the summary, footer and ``metadata.yaml`` only at
close: a writer killed before its first 1 MiB left a 0-byte file, and one killed later a file
that rosbags' reader refuses (it needs the footer and ``metadata.yaml``). :class:`BagWriter`
writes the header at once and closes a chunk once its oldest message is ``flush_interval_s`` old
(0.5 s), handing it to the operating system: a writer killed with SIGKILL loses about the last
0.5 s it took (the page cache survives the process; a power cut is another matter: nothing is
fsynced). Such a file has no summary and the directory no ``metadata.yaml``; the readers here
then scan the MCAP file itself and read it up to its last complete chunk
(:mod:`kinova_safe_compliance.bags.recovery`), with a :class:`BagRecoveredWarning` that says
how much that is. A file cut short (a copy, a full disk) is read the same way. ``metadata.yaml``
is not written early: after a kill it would list the counts of its last rewrite, which the
reader would have to distrust anyway, and ``ros2 bag info`` would show them as the bag's; the
MCAP file alone says what it holds.
"""

from __future__ import annotations

import dataclasses
import shutil
import time
import warnings
from datetime import datetime, timezone
from pathlib import Path
from typing import Iterator

import numpy as np
import yaml
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import CompressionFormat, CompressionMode, Reader, StoragePlugin, Writer

from kinova_safe_compliance.bags.recovery import RecoveredMcap, RecoveryError, is_unfinished
from kinova_safe_compliance.errors import KinovaSafeComplianceError
from kinova_safe_compliance.wire.cdr import CdrError, typestore
from kinova_safe_compliance.wire.cdr import deserialize as _deserialize

__all__ = ["BagError", "BagRecoveredWarning", "BagWriter", "FLUSH_INTERVAL_S", "TopicData", "bag_topics",
           "deserialize", "iter_messages", "qos_profile", "read_bag", "TYPESTORE"]

TYPESTORE = typestore()  # the wire codecs' own
_STORAGE = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}


FLUSH_INTERVAL_S = 0.5  # [s] of wall time: the most a killed writer loses of what it took


class BagError(KinovaSafeComplianceError):
    """A bag that is missing, incomplete, corrupt or holds unexpected message types."""


class BagRecoveredWarning(UserWarning):
    """A bag read up to the last complete chunk of its unfinished MCAP file (killed or cut short)."""


_ZERO = QosTime(0, 0)
_INFINITE = QosTime(9223372036, 854775807)  # rmw's "infinite" duration, as ros2 bag writes it


def qos_profile(reliability: str, durability: str = "volatile", history: str = "keep_last",
                depth: int = 10) -> Qos:
    """A rosbag2 ``offered_qos_profiles`` entry from the contract's words (``best_effort``, ...)."""
    return Qos(history=QosHistory[history.upper()], depth=int(depth),
               reliability=QosReliability[reliability.upper()], durability=QosDurability[durability.upper()],
               deadline=_INFINITE, lifespan=_INFINITE, liveliness=QosLiveliness.AUTOMATIC,
               liveliness_lease_duration=_INFINITE, avoid_ros_namespace_conventions=False)


class BagWriter:
    """Write CDR-serialised messages to a new bag; rename into place on :meth:`close`.

    While it is open the bag is :attr:`staged` (``<path>.partial/<name>``), and an MCAP file there
    is on disk up to its last flush: the header at once, then a chunk each time the oldest message
    not yet written out is ``flush_interval_s`` old (checked at each :meth:`write` and
    :meth:`flush_if_due`, which an idle caller calls), or when rosbags' chunk reaches 1 MiB.
    Closing a chunk costs one index entry per message and one ``write`` call, as rosbags' own
    1 MiB chunks do; only their number changes.

    Args:
        path: the bag directory to create (must not exist).
        storage: ``mcap`` (default) or ``sqlite3`` (held in one transaction until :meth:`close`:
            not flushed).
        custom_data: string pairs for the metadata's ``custom_data`` (how the bag was made);
            ``writer`` is always set, so the field is a mapping as ``ros2 bag info`` reads it.
        compress: zstd-compress the MCAP chunks (MCAP's own compression, which ``ros2 bag``,
            Foxglove and the ``mcap`` readers decode; the bag stays one ``.mcap`` file).
        flush_interval_s: [s] of ``clock`` time a message may wait in memory; ``None``: only
            rosbags' 1 MiB chunks (what a killed writer then loses is unbounded).
        clock: the time source of ``flush_interval_s`` [s] (tests pass a fake one).

    Raises:
        BagError: if the path exists, the storage is unknown, compression is asked of sqlite3,
            or ``flush_interval_s`` is not positive.
    """

    def __init__(self, path: str | Path, storage: str = "mcap", custom_data: dict | None = None,
                 compress: bool = False, flush_interval_s: float | None = FLUSH_INTERVAL_S,
                 clock=time.monotonic):
        self.path = Path(path)
        if storage not in _STORAGE:
            raise BagError(f"storage must be one of {', '.join(_STORAGE)}, got {storage!r}")
        if compress and storage != "mcap":
            raise BagError("compression is for MCAP bags (zstd chunks); sqlite3 bags are written plain")
        if flush_interval_s is not None and not flush_interval_s > 0:
            raise BagError(f"flush_interval_s must be > 0 [s] or None, got {flush_interval_s!r}")
        if self.path.exists():
            raise BagError(f"{self.path} exists already; choose another output path")
        # Staged as <parent>/<name>.partial/<name>, so the storage file already has its final name.
        self.partial = self.path.with_name(self.path.name + ".partial")
        self.staged = self.partial / self.path.name
        if self.partial.exists():
            shutil.rmtree(self.partial)
        self.partial.mkdir(parents=True)
        self._writer = Writer(self.staged, version=9, storage_plugin=_STORAGE[storage])
        if compress:
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        for key, value in {"writer": "kinova_safe_compliance", **(custom_data or {})}.items():
            self._writer.set_custom_data(str(key), str(value))
        self._writer.open()
        self._connections: dict[str, object] = {}
        self.counts: dict[str, int] = {}
        # rosbags' McapWriter (0.11.9): `chunk` is the pending chunk, `close_chunk()` writes it, `bio` is the file.
        self._mcap = self._writer.storage if storage == "mcap" else None
        self._interval = flush_interval_s if self._mcap is not None else None
        self._clock = clock
        self._due: float | None = None  # when the oldest message not yet written out is due to be
        if self._mcap is not None:
            self._mcap.bio.flush()  # the magic and header: from here on the file is an MCAP file

    def add_topic(self, topic: str, msgtype: str, qos: Qos | None = None) -> None:
        """Declare a topic with its type (``pkg/msg/Name``) and offered QoS before writing to it.

        Its schema and channel go into the pending chunk (rosbags' layout): a recovered file knows
        the topic once that chunk is complete.
        """
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=TYPESTORE, offered_qos_profiles=[qos] if qos is not None else ())
        self.counts[topic] = 0

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Append one message; closes and writes out the chunk when its flush is due."""
        self._writer.write(self._connections[topic], int(timestamp_ns), data)
        self.counts[topic] += 1
        if self._interval is not None:
            now = self._clock()
            if self._due is None:
                self._due = now + self._interval
            elif now >= self._due:
                self.flush()

    def flush_if_due(self) -> bool:
        """Flush if the oldest message not yet written out is ``flush_interval_s`` old; returns
        whether it did. A caller that may stop writing for a while calls this regularly."""
        if self._due is not None and self._clock() >= self._due:
            self.flush()
            return True
        return False

    def flush(self) -> None:
        """Close the pending MCAP chunk (if it holds messages) and pass the file's buffer to the OS."""
        if self._mcap is None:
            return
        if self._mcap.chunk.msgs:
            self._mcap.close_chunk()
        self._mcap.bio.flush()
        self._due = None

    def close(self) -> Path:
        """Finish the bag and move it to its final path; returns that path."""
        self._writer.close()
        self.staged.rename(self.path)
        self.partial.rmdir()
        return self.path

    def abort(self) -> None:
        """Give up: remove the staged bag, so nothing half-written is left behind."""
        try:
            self._writer.close()
        except Exception:  # noqa: BLE001 - the bag is discarded anyway
            pass
        shutil.rmtree(self.partial, ignore_errors=True)


@dataclasses.dataclass
class TopicData:
    """One topic of a bag as arrays (rows in recording order).

    Attributes:
        msgtype: the message type name.
        recv_ns: bag timestamps [ns] (receive time).
        stamp_ns: header stamps [ns] (0 for messages without a header).
        values: per field name, an (n, k) array: ``position``, ``velocity``, ``effort`` for
            JointState, ``wrench`` (n, 6) for WrenchStamped, ``data`` for Float64(MultiArray),
            ``clock`` for Clock.
    """

    msgtype: str
    recv_ns: np.ndarray
    stamp_ns: np.ndarray
    values: dict


def _stamp(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def _extract(msgtype: str, msg) -> tuple[int, dict]:
    if msgtype == "sensor_msgs/msg/JointState":
        return _stamp(msg.header), {"position": msg.position, "velocity": msg.velocity, "effort": msg.effort}
    if msgtype == "geometry_msgs/msg/WrenchStamped":
        f, m = msg.wrench.force, msg.wrench.torque
        return _stamp(msg.header), {"wrench": [f.x, f.y, f.z, m.x, m.y, m.z]}
    if msgtype == "rosgraph_msgs/msg/Clock":
        t = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec
        return t, {"clock": [t * 1e-9]}
    if msgtype in ("std_msgs/msg/Float64", "std_msgs/msg/Float64MultiArray"):
        return 0, {"data": np.atleast_1d(msg.data)}
    if msgtype == "geometry_msgs/msg/PoseStamped":
        p, o = msg.pose.position, msg.pose.orientation
        return _stamp(msg.header), {"pose": [p.x, p.y, p.z, o.w, o.x, o.y, o.z]}
    return (_stamp(msg.header) if hasattr(msg, "header") else 0), {}


def _open(path: Path):
    """rosbags' reader of a bag, or the recovered chunks of its one unfinished MCAP file (warned)."""
    if not path.is_dir():
        raise BagError(f"no bag at {path}{_interrupted_hint(path)}")
    files = list(path.glob("*.mcap"))
    if len(files) == 1 and is_unfinished(files[0]):
        return _recover(path, files[0])
    try:
        reader = Reader(path)
        reader.open()
    except Exception as error:  # rosbags raises several types for missing, truncated or corrupt files
        raise BagError(f"cannot read the bag at {path}: {type(error).__name__}: {error}") from None
    return reader


def _interrupted_hint(path: Path) -> str:
    partial = path.with_name(path.name + ".partial")
    if not partial.exists():
        return ""
    if (partial / path.name).is_dir():
        return (f" (an interrupted recording: what it wrote, up to its last flush, is in {partial / path.name}, "
                f"which the bag tools read)")
    return f" (an interrupted recording: {partial} holds no bag)"


def _recover(path: Path, storage: Path) -> RecoveredMcap:
    try:
        recovered = RecoveredMcap(storage)
    except RecoveryError as error:
        raise BagError(f"cannot read the bag at {path}: {error}") from None
    warnings.warn(_recovery_note(path, recovered), BagRecoveredWarning)  # one location: shown once per bag
    return recovered


def _iso(ns: int) -> str:
    return datetime.fromtimestamp(ns / 1e9, timezone.utc).isoformat(timespec="milliseconds")


def _recovery_note(path: Path, bag: RecoveredMcap) -> str:
    """What was read of an unfinished bag: messages, topics, time span, and what was left."""
    n, topics = bag.message_count, sum(c.msgcount > 0 for c in bag.connections)
    span = (f"{(bag.end_ns - bag.start_ns) / 1e9:.3f} s of bag time, {_iso(bag.start_ns)} to {_iso(bag.end_ns)}"
            if n else "no messages")
    left = ("its data section is whole (cut in its summary)" if bag.data_complete
            else "it ends at a record's end" if bag.read_bytes == bag.size
            else f"the last {bag.size - bag.read_bytes} bytes, an incomplete record, are not read")
    listed = ""
    try:
        info = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        listed = f"; its metadata.yaml lists {int(info['message_count'])}"
    except Exception:  # noqa: BLE001 - absent (a killed recorder) or unreadable: the MCAP file says enough
        pass
    return (f"{path}: unfinished MCAP file {bag.path.name} (it does not end with MCAP's footer: the recorder was "
            f"killed or the file cut short), {bag.size} bytes: read {n} messages of {topics} topic"
            f"{'' if topics == 1 else 's'} from its {bag.chunks} complete chunk{'' if bag.chunks == 1 else 's'}, "
            f"{span}; {left}{listed}")


def bag_topics(path: str | Path) -> dict[str, tuple[str, int]]:
    """topic → (message type, message count) of a bag, from its metadata.

    An unfinished MCAP file (a killed recorder's, or one cut short) is counted up to its last
    complete chunk, with a :class:`BagRecoveredWarning`.

    Raises:
        BagError: missing or unreadable bag (no metadata.yaml beside a finished MCAP file, a
            corrupt complete chunk), or a bag whose recording was interrupted (the message says
            where the interrupted recording is).
    """
    reader = _open(Path(path))
    try:
        counts: dict[str, int] = {}
        for c in reader.connections:
            counts[c.topic] = counts.get(c.topic, 0) + c.msgcount
        return {c.topic: (c.msgtype, counts[c.topic]) for c in reader.connections}
    finally:
        reader.close()


def iter_messages(path: str | Path, topics=None, expected_types: dict | None = None
                  ) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, message type, bag timestamp [ns], CDR bytes) of a bag, in timestamp order.

    An unfinished MCAP file (a killed recorder's, or one cut short) is read up to its last
    complete chunk, with a :class:`BagRecoveredWarning` that says how much that is.

    Args:
        path: the bag directory.
        topics: topic names to read (default: all); each must be in the bag.
        expected_types: topic → required message type; a mismatch is an error.

    Raises:
        BagError: missing or interrupted bag, unreadable storage (also midway: a corrupt file), a
            requested topic absent, or a topic of the wrong type.
    """
    path = Path(path)
    reader = _open(path)
    try:
        available = {c.topic: c.msgtype for c in reader.connections}
        wanted = set(available) if topics is None else set(topics)
        missing = wanted - set(available)
        if missing:
            raise BagError(f"{path}: topics not in the bag: {', '.join(sorted(missing))}; "
                           f"it has {', '.join(sorted(available)) or 'none'}")
        for topic, msgtype in (expected_types or {}).items():
            if topic in wanted and available[topic] != msgtype:
                raise BagError(f"{path}: {topic} has type {available[topic]}, expected {msgtype}")
        connections = [c for c in reader.connections if c.topic in wanted]
        if not connections:  # no topic asked for (rosbags would read every connection's id)
            return
        read = dict.fromkeys((c.id for c in connections), 0)
        try:
            for connection, timestamp, raw in reader.messages(connections=connections):
                read[connection.id] += 1
                yield connection.topic, connection.msgtype, timestamp, raw
        except Exception as error:  # noqa: BLE001 - every storage failure is the bag's
            raise BagError(f"cannot read the bag at {path}: {type(error).__name__}: {error}") from None
        # A damaged chunk can make the storage skip messages silently: the metadata says how many.
        short = [f"{c.topic} {read[c.id]} of {c.msgcount}" for c in connections if read[c.id] != c.msgcount]
        if short:
            raise BagError(f"{path} is corrupt: read {', '.join(short)} messages listed in its metadata")
    finally:
        try:
            reader.close()
        except Exception:  # noqa: BLE001
            pass


def deserialize(raw: bytes, msgtype: str, where: str = "message"):
    """A rosbags message from CDR bytes.

    Raises:
        BagError: the bytes are not a ``msgtype`` (a corrupt record).
    """
    try:
        return _deserialize(raw, msgtype)
    except CdrError as error:
        raise BagError(f"{where}: cannot decode a {msgtype}: {error}") from None


def read_bag(path: str | Path, topics=None, expected_types: dict | None = None) -> dict[str, TopicData]:
    """Read a bag's topics into arrays (an unfinished MCAP file: up to its last complete chunk,
    with a :class:`BagRecoveredWarning`).

    Args:
        path: the bag directory.
        topics: topic names to read (default: all).
        expected_types: topic → required message type; a mismatch is an error.

    Raises:
        BagError: missing or interrupted bag, unreadable storage, a requested topic absent, or a
            topic of the wrong type. The message says which.
    """
    path = Path(path)
    available = bag_topics(path)
    topics = list(available) if topics is None else list(topics)
    rows: dict[str, list] = {}
    for topic, msgtype, timestamp, raw in iter_messages(path, topics, expected_types):
        msg = deserialize(raw, msgtype, f"{path}: {topic}")
        rows.setdefault(topic, []).append((timestamp, *_extract(msgtype, msg)))
    return {topic: _to_arrays(available[topic][0], rows.get(topic, [])) for topic in topics}


def _to_arrays(msgtype: str, rows: list) -> TopicData:
    recv = np.array([r[0] for r in rows], dtype=np.int64)
    stamps = np.array([r[1] for r in rows], dtype=np.int64)
    values = {}
    for key in (rows[0][2] if rows else {}):
        try:
            values[key] = np.array([np.asarray(r[2][key], dtype=float) for r in rows])
        except ValueError:  # ragged (e.g. empty fields in some messages): keep a list
            values[key] = [np.asarray(r[2][key], dtype=float) for r in rows]
    return TopicData(msgtype, recv, stamps, values)
