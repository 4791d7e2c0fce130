"""rosbag2 bags without rosbag2: writing and reading with rosbags (no ROS import).

Bags are standard rosbag2 (metadata version 9, MCAP by default, sqlite3 as an option) that
Jazzy's ``ros2 bag`` and Foxglove open. A bag is written into ``<path>.partial`` and renamed to
``<path>`` only when it was closed cleanly, so nothing half-written ever looks complete.
Reading turns the graph's message types into numpy arrays keyed by topic.
"""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path
from typing import Iterator

import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import CompressionFormat, CompressionMode, Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from kinova_safe_compliance.errors import KinovaSafeComplianceError

__all__ = ["BagError", "BagWriter", "TopicData", "bag_topics", "deserialize", "iter_messages", "qos_profile",
           "read_bag", "TYPESTORE"]

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
_STORAGE = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}


class BagError(KinovaSafeComplianceError):
    """A bag that is missing, incomplete, corrupt or holds unexpected message types."""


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

    Args:
        path: the bag directory to create (must not exist).
        storage: ``mcap`` (default) or ``sqlite3``.
        custom_data: string pairs for the metadata's ``custom_data`` (how the bag was made);
            ``writer`` is always set, so the field is a mapping as ``ros2 bag info`` reads it.
        compress: zstd-compress the MCAP chunks (MCAP's own compression, which ``ros2 bag``,
            Foxglove and the ``mcap`` readers decode; the bag stays one ``.mcap`` file).

    Raises:
        BagError: if the path exists, the storage is unknown, or compression is asked of sqlite3.
    """

    def __init__(self, path: str | Path, storage: str = "mcap", custom_data: dict | None = None,
                 compress: bool = False):
        self.path = Path(path)
        if storage not in _STORAGE:
            raise BagError(f"storage must be one of {', '.join(_STORAGE)}, got {storage!r}")
        if compress and storage != "mcap":
            raise BagError("compression is for MCAP bags (zstd chunks); sqlite3 bags are written plain")
        if self.path.exists():
            raise BagError(f"{self.path} exists already; choose another output path")
        # Staged as <parent>/<name>.partial/<name>, so the storage file already has its final name.
        self.partial = self.path.with_name(self.path.name + ".partial")
        if self.partial.exists():
            shutil.rmtree(self.partial)
        self.partial.mkdir(parents=True)
        self._writer = Writer(self.partial / self.path.name, version=9, storage_plugin=_STORAGE[storage])
        if compress:
            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        for key, value in {"writer": "kinova_safe_compliance", **(custom_data or {})}.items():
            self._writer.set_custom_data(str(key), str(value))
        self._writer.open()
        self._connections: dict[str, object] = {}
        self.counts: dict[str, int] = {}

    def add_topic(self, topic: str, msgtype: str, qos: Qos | None = None) -> None:
        """Declare a topic with its type (``pkg/msg/Name``) and offered QoS before writing to it."""
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, typestore=TYPESTORE, offered_qos_profiles=[qos] if qos is not None else ())
        self.counts[topic] = 0

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        self._writer.write(self._connections[topic], int(timestamp_ns), data)
        self.counts[topic] += 1

    def close(self) -> Path:
        """Finish the bag and move it to its final path; returns that path."""
        self._writer.close()
        (self.partial / self.path.name).rename(self.path)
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


def _open(path: Path) -> Reader:
    if not path.is_dir():
        hint = " (an interrupted recording: .partial)" if path.with_name(path.name + ".partial").exists() else ""
        raise BagError(f"no bag at {path}{hint}")
    try:
        reader = Reader(path)
        reader.open()
    except Exception as error:  # rosbags raises several types for missing, truncated or corrupt files
        raise BagError(f"cannot read the bag at {path}: {type(error).__name__}: {error}") from None
    return reader


def bag_topics(path: str | Path) -> dict[str, tuple[str, int]]:
    """topic → (message type, message count) of a bag, from its metadata.

    Raises:
        BagError: missing, incomplete or unreadable bag.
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

    Args:
        path: the bag directory.
        topics: topic names to read (default: all); each must be in the bag.
        expected_types: topic → required message type; a mismatch is an error.

    Raises:
        BagError: missing or incomplete bag, unreadable storage (also midway: a truncated or
            corrupt file), a requested topic absent, or a topic of the wrong type.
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
        return TYPESTORE.deserialize_cdr(raw, msgtype)
    except Exception as error:  # noqa: BLE001 - malformed CDR raises several types
        raise BagError(f"{where}: cannot decode a {msgtype}: {type(error).__name__}: {error}") from None


def read_bag(path: str | Path, topics=None, expected_types: dict | None = None) -> dict[str, TopicData]:
    """Read a bag's topics into arrays.

    Args:
        path: the bag directory.
        topics: topic names to read (default: all).
        expected_types: topic → required message type; a mismatch is an error.

    Raises:
        BagError: missing or incomplete bag, unreadable storage, a requested topic absent, or a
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
