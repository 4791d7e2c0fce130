"""The bag an engine run leaves: what the graph's recorder would write for the same topics.

Topics, types and offered QoS are the contract's (as ``bag_record`` declares them), in the order
asked; every message is the CDR bytes its node publishes, stamped as the node stamps it. The bag
timestamp (the recorder's receive time in the graph, wall time) is the message's stamp plus 1 µs
per message already published in that step, so a bag read in timestamp order gives each step's
messages in publication order. ``/diagnostics`` is never written: no node runs to report, and
no wall clock could have decided anything (the experiments' exactness check is for graph bags).
"""

from __future__ import annotations

from pathlib import Path

from kinova_safe_compliance.bags import BagWriter, qos_profile
from kinova_safe_compliance.contract import load_contract
from kinova_safe_compliance.errors import KinovaSafeComplianceError

__all__ = ["Recording"]

_ORDER_NS = 1_000  # bag timestamp between two messages of one step [ns]


class Recording:
    """Messages of ``topics`` into a new bag at ``path``; :meth:`close` moves it into place.

    Args:
        path: the bag directory to create (must not exist).
        topics: the topics to record (those of the contract the engine publishes).

    Raises:
        KinovaSafeComplianceError: a topic the contract does not have; BagError: the path exists.
    """

    def __init__(self, path: str | Path, topics):
        contract = load_contract()
        missing = [topic for topic in topics if topic not in contract.topics]
        if missing:
            raise KinovaSafeComplianceError(f"topics not in the contract: {missing}")
        self.topics = tuple(topics)
        self.writer = BagWriter(path)
        try:
            for topic in self.topics:
                entry = contract.topic(topic)
                offered = entry["qos_profile"]
                self.writer.add_topic(topic, entry["type"], qos_profile(
                    offered["reliability"], offered["durability"], offered["history"], offered["depth"]))
        except BaseException:
            self.writer.abort()
            raise
        self._step_ns, self._order = None, 0

    def write(self, topic: str, stamp_ns: int, data: bytes) -> None:
        """One message of ``topic`` stamped ``stamp_ns`` [ns] (the step's), in publication order."""
        if stamp_ns != self._step_ns:
            self._step_ns, self._order = stamp_ns, 0
        self.writer.write(topic, stamp_ns + self._order * _ORDER_NS, data)
        self._order += 1

    def close(self) -> Path:
        """Finish the bag; its path."""
        return self.writer.close()

    def abort(self) -> None:
        """Remove the unfinished bag."""
        self.writer.abort()
