"""The stamp order of bag messages: what a lockstep playback or replay feeds, whatever the
order in which the recorder took them (no ROS import)."""

from __future__ import annotations

from rosbags.interfaces import Nodetype

from kinova_safe_compliance.bags.io import TYPESTORE
from kinova_safe_compliance.wire.cdr import leading_stamp_ns

__all__ = ["header_stamp_ns", "in_stamp_order"]

_HEADERED: dict[str, bool] = {}  # message type → starts with a Header (or a Time)


def header_stamp_ns(msgtype: str, raw: bytes) -> int | None:
    """The stamp of a message that starts with a Header (or is a Clock), read from its CDR bytes;
    ``None`` for other types and for bytes too short to hold one."""
    if len(raw) < 12 or not _first_field_is_header(msgtype):
        return None
    return leading_stamp_ns(raw)


def _first_field_is_header(msgtype: str) -> bool:
    if msgtype not in _HEADERED:
        fields = TYPESTORE.fielddefs[msgtype][1]
        first = fields[0][1] if fields else None
        _HEADERED[msgtype] = bool(first) and first[0] == Nodetype.NAME and first[1] in ("std_msgs/msg/Header",
                                                                           "builtin_interfaces/msg/Time")
    return _HEADERED[msgtype]


def in_stamp_order(messages) -> list:
    """Bag messages, (topic, type, bag timestamp [ns], CDR bytes), sorted by header stamp; ties,
    and messages without a stamp (another type, garbage), keep the bag's order after the message
    before them. The bag timestamps are made non-decreasing.

    A lockstep run pairs by stamp whatever the order, but a recorder takes ready messages topic by
    topic: a bag can hold the wrench stamped t after the joint state stamped t + 1, and after a
    pause a batch of joint states before the wrenches of the same steps (one held 54 in a row).
    A lockstep playback must send both of sample t before waiting for its answer; an offline
    replay fed in the recorder's order gave up on 16 held joint states (its bound is 50) and
    processed them unfused, although the node had fused them.
    """
    messages = list(messages)  # an iterator from iter_messages, too
    rows, last = [], -1
    for index, (_, msgtype, _, raw) in enumerate(messages):
        stamp = header_stamp_ns(msgtype, raw)
        last = stamp if stamp is not None else last
        rows.append((last, index))
    rows.sort()
    out, now = [], None
    for _, index in rows:
        topic, msgtype, timestamp, raw = messages[index]
        now = timestamp if now is None else max(now, timestamp)
        out.append((topic, msgtype, now, raw))
    return out
