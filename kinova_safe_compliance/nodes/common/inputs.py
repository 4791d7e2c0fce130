"""Received bytes that may be anything: decoded in a ``try``, rejected with a typed error.

A subscription's message is deserialised by rclpy before any callback of the node runs, where a
malformed message (truncated, a sequence length past the end, a string that is not UTF-8) raises
``RMWError`` in the executor or is dropped by rmw without a count. So every subscription of the
nodes is raw (``raw=True``) and decodes inside the node's own error handling: bad bytes become
a rejection counted per cause, and the node goes on. The 1 kHz JointState and WrenchStamped are
decoded by the pure codecs of :mod:`kinova_safe_compliance.wire`; every other type here, with
rclpy's ``deserialize_message``.
"""

from __future__ import annotations

from typing import Callable

from rclpy.serialization import deserialize_message

from kinova_safe_compliance.errors import KinovaSafeComplianceError

__all__ = ["MessageDecodeError", "checked_subscription", "deserialize_or_reject"]


class MessageDecodeError(KinovaSafeComplianceError):
    """Received bytes that are not a message of the subscription's type."""

    cause = "undecodable"


def deserialize_or_reject(raw: bytes, msg_type, error=MessageDecodeError):
    """rclpy's ``deserialize_message``, raising ``error`` (cause ``undecodable``) on bad bytes.

    Raises:
        error: whatever the decoding raised, with the type and the byte count in the message.
    """
    try:
        return deserialize_message(raw, msg_type)
    except Exception as failure:  # RMWError, MemoryError on a huge length, UnicodeDecodeError, ...
        name = f"{msg_type.__module__.split('.')[0]}/{msg_type.__name__}"
        raise error(f"{len(raw)} bytes are not a {name}: {type(failure).__name__}: {failure}",
                    cause="undecodable") from None


def checked_subscription(node, msg_type, topic: str, callback: Callable, qos,
                         on_reject: Callable[[KinovaSafeComplianceError], None], **kwargs):
    """A raw subscription whose bytes are decoded here: ``callback(msg)`` with the message, or
    ``on_reject(error)`` with a :class:`MessageDecodeError` when they are no ``msg_type``."""

    def receive(raw: bytes) -> None:
        try:
            msg = deserialize_or_reject(raw, msg_type)
        except MessageDecodeError as error:
            on_reject(error)
            return
        callback(msg)

    return node.create_subscription(msg_type, topic, receive, qos, raw=True, **kwargs)
