"""The contract's topic names as attributes (kinova_safe_compliance.wire.topics)."""

from __future__ import annotations

import copy

import pytest

from kinova_safe_compliance.contract import load_contract
from kinova_safe_compliance.wire.topics import TOPICS, topic_names


def _leaves(names, out):
    for key, value in vars(names).items():
        if not key.startswith("_"):
            _leaves(value, out) if not isinstance(value, str) else out.append(value)
    return out


def test_every_contract_topic_is_an_attribute_and_nothing_else():
    assert sorted(_leaves(TOPICS, [])) == sorted(load_contract().topics)
    assert TOPICS.gen3.joint_states == "/gen3/joint_states" and TOPICS.clock == "/clock"
    assert TOPICS.torque_estimator.external_torque == "/torque_estimator/external_torque"


def test_a_name_the_contract_lacks_fails_naming_the_ones_it_has():
    with pytest.raises(AttributeError, match=r"no topic /gen3/joint_state; under /gen3: joint_command, joint_states"):
        TOPICS.gen3.joint_state
    with pytest.raises(AttributeError, match="no topic /nowhere"):
        topic_names().nowhere
    assert copy.copy(TOPICS.gen3).status == "/gen3/status"
