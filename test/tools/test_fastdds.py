"""bag_record's Fast DDS profile: the port that keeps a stalled recorder whole, set only where the user chose none."""

from __future__ import annotations

import xml.etree.ElementTree as ET

from kinova_safe_compliance.resources import config_path
from kinova_safe_compliance.tools.fastdds import BAG_RECORD_PROFILE, PROFILE_VARIABLES, with_profile

NS = {"dds": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}


def _transports(profile: str) -> tuple[dict, ET.Element]:
    """(transport id -> its descriptor's fields, the default participant profile) of a profile file."""
    root = ET.parse(config_path(profile)).getroot()
    descriptors = {d.findtext("dds:transport_id", namespaces=NS): {c.tag.split("}")[1]: c.text for c in d}
                   for d in root.iterfind(".//dds:transport_descriptor", NS)}
    (participant,) = [p for p in root.iterfind(".//dds:participant", NS) if p.get("is_default_profile") == "true"]
    return descriptors, participant


def _used(profile: str) -> list[dict]:
    descriptors, participant = _transports(profile)
    assert participant.findtext("dds:rtps/dds:useBuiltinTransports", namespaces=NS) == "false"
    return [descriptors[t.text] for t in participant.iterfind("dds:rtps/dds:userTransports/dds:transport_id", NS)]


def test_the_recorder_keeps_both_default_transports_and_a_port_of_8192_messages():
    shm, udp = _used(BAG_RECORD_PROFILE)
    assert shm["type"] == "SHM" and int(shm["port_queue_capacity"]) == 8192  # default 512
    assert udp["type"] == "UDPv4"  # a graph on the default transports, or on another host


def test_a_profile_is_set_only_where_the_user_named_none():
    for name in PROFILE_VARIABLES:
        chosen = {name: "/theirs.xml", "OTHER": "1"}
        assert with_profile(chosen, BAG_RECORD_PROFILE) == chosen
    env = {"OTHER": "1", PROFILE_VARIABLES[0]: ""}  # set but empty: none chosen
    result = with_profile(env, BAG_RECORD_PROFILE)
    assert result == {"OTHER": "1", **dict.fromkeys(PROFILE_VARIABLES, str(config_path(BAG_RECORD_PROFILE)))}
    assert env == {"OTHER": "1", PROFILE_VARIABLES[0]: ""}  # not changed in place
