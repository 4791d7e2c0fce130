"""The contract's topic names as attributes: ``TOPICS.gen3.joint_states == "/gen3/joint_states"``.

Built from ``msg_conventions/interfaces.yaml`` when first imported, so code names a topic through
the contract instead of a string literal: a topic renamed in the contract is renamed everywhere,
and a name the contract does not have fails at import (``AttributeError`` naming the topics that
exist) instead of subscribing to nothing. ``/clock`` and ``/diagnostics`` are ``TOPICS.clock`` and
``TOPICS.diagnostics``.
"""

from __future__ import annotations

from kinova_safe_compliance.contract import Contract, load_contract

__all__ = ["TOPICS", "TopicNames", "topic_names"]


class TopicNames:
    """One level of the topic tree: a leaf is the full name, a namespace another :class:`TopicNames`."""

    def __init__(self, prefix: str, children: dict):
        self._prefix = prefix
        self.__dict__.update(children)

    def __getattr__(self, name: str):
        if name.startswith("_"):  # not a topic (copy, pickle and the like probe these)
            raise AttributeError(name)
        known = ", ".join(sorted(k for k in self.__dict__ if not k.startswith("_")))
        raise AttributeError(f"the contract has no topic {self._prefix}/{name}; under {self._prefix or '/'}: {known}")

    def __repr__(self) -> str:
        return f"TopicNames({self._prefix or '/'!r})"


def topic_names(contract: Contract | None = None) -> TopicNames:
    """The tree of the contract's topic names (default: the installed contract)."""
    contract = load_contract() if contract is None else contract
    tree: dict = {}
    for name in contract.topics:
        *namespaces, leaf = name.strip("/").split("/")
        node = tree
        for part in namespaces:
            node = node.setdefault(part, {})
        node[leaf] = name
    return _build("", tree)


def _build(prefix: str, tree: dict) -> TopicNames:
    return TopicNames(prefix, {key: value if isinstance(value, str) else _build(f"{prefix}/{key}", value)
                               for key, value in tree.items()})


TOPICS = topic_names()
