"""bag_record's Fast DDS profile: the port that keeps a stalled recorder whole, set only where the user chose
none, and made anew where a killed process left one."""

from __future__ import annotations

import fcntl
import os
import subprocess
import time
import xml.etree.ElementTree as ET

import pytest

from kinova_safe_compliance.resources import config_path
from kinova_safe_compliance.ros_domain import PORT_PREFIX, domain_port_range
from kinova_safe_compliance.tools.fastdds import (BAG_RECORD_PROFILE, PROFILE_VARIABLES, SHM_DIR, remove_unused_ports,
                                                  with_profile)

from ..conftest import PYTHON, private_domain_id, ros_environment, wait_for_line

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


def test_the_recorder_keeps_both_default_transports_a_port_of_8192_messages_and_a_5_s_health_check():
    shm, udp = _used(BAG_RECORD_PROFILE)
    assert shm["type"] == "SHM" and int(shm["port_queue_capacity"]) == 8192  # default 512
    assert int(shm["healthy_check_timeout_ms"]) == 5000  # default 1000
    assert udp["type"] == "UDPv4"  # a graph on the default transports, or on another host


def test_a_profile_is_set_only_where_the_user_named_none():
    for name in PROFILE_VARIABLES:
        chosen = {name: "/theirs.xml", "OTHER": "1"}
        assert with_profile(chosen, BAG_RECORD_PROFILE) == chosen
    env = {"OTHER": "1", PROFILE_VARIABLES[0]: ""}  # set but empty: none chosen
    result = with_profile(env, BAG_RECORD_PROFILE)
    assert result == {"OTHER": "1", **dict.fromkeys(PROFILE_VARIABLES, str(config_path(BAG_RECORD_PROFILE)))}
    assert env == {"OTHER": "1", PROFILE_VARIABLES[0]: ""}  # not changed in place


def _port(domain_id: int, offset: int) -> str:
    return f"{PORT_PREFIX}{domain_port_range(domain_id).start + offset}"


def test_only_unused_port_files_of_the_domain_are_removed(tmp_path):
    shm, proc = tmp_path / "shm", tmp_path / "proc"
    shm.mkdir()
    names = {"unused": _port(7, 11), "listened": _port(7, 13), "mapped": _port(7, 15), "remapped": _port(7, 17),
             "other domain": _port(8, 11), "lock file": _port(7, 19) + "_el", "mutex": f"sem.{_port(7, 21)}_mutex",
             "segment": "fastrtps_0888f381ecc09829"}
    for name in names.values():
        (shm / name).write_bytes(b"")
    (shm / (names["listened"] + "_el")).write_bytes(b"")
    (proc / "4242").mkdir(parents=True)
    (proc / "4242" / "maps").write_text(  # the mapped file, and an earlier file of the remapped one's name
        f"7f00-7f01 rw-s 00000000 00:19 11 /dev/shm/{names['mapped']}\n"
        f"7f01-7f02 rw-s 00000000 00:19 12 /dev/shm/{names['remapped']} (deleted)\n")
    (proc / "4243" / "maps").mkdir(parents=True)  # unreadable maps: skipped
    fd = os.open(shm / (names["listened"] + "_el"), os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # a listener holds its port
        removed = remove_unused_ports(7, shm, proc)
    finally:
        os.close(fd)
    assert sorted(path.name for path in removed) == sorted([names["unused"], names["remapped"]])
    assert sorted(path.name for path in shm.iterdir()) == sorted(
        set(names.values()) - {names["unused"], names["remapped"]} | {names["listened"] + "_el"})
    assert [path.name for path in remove_unused_ports(7, shm, proc)] == [names["listened"]]  # lock released


_LISTENER = """
import sys, time
import rclpy
from std_msgs.msg import Empty
rclpy.init()
node = rclpy.create_node("listener")
got = []
node.create_subscription(Empty, "t", got.append, 10)
end = time.monotonic() + 30
while not got and time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.05)
print("heard" if got else "nothing", flush=True)
sys.stdin.read()  # until the test has killed the talker
node.destroy_node()
rclpy.shutdown()  # a clean exit, but the killed talker's hold keeps the port's file
"""
_TALKER = """
import time
import rclpy
from std_msgs.msg import Empty
rclpy.init()
node = rclpy.create_node("talker")
pub = node.create_publisher(Empty, "t", 10)
while True:
    pub.publish(Empty())
    time.sleep(0.01)
"""


@pytest.mark.stress
@pytest.mark.slow
def test_the_recorder_makes_its_port_anew_where_a_killed_process_left_one(spawn, tmp_path):
    """A listener's port that a SIGKILLed talker had open stays behind, and the next participant
    with the listener's index opened it again at its old size: a recorder's port had 512 messages."""
    domain = private_domain_id()  # of this test alone: the session's own participant is not in it
    env = {**ros_environment(), "ROS_DOMAIN_ID": str(domain)}
    port = SHM_DIR / _port(domain, 11)  # the user-data port of participant index 0
    remove_unused_ports(domain)  # what earlier runs in this domain left
    listener = spawn([PYTHON, "-c", _LISTENER], env=env, stdin=subprocess.PIPE)
    time.sleep(1.0)  # so that the listener takes index 0
    talker = spawn([PYTHON, "-c", _TALKER], env=env)
    wait_for_line(listener, "heard", 40)
    talker.kill()
    talker.wait(timeout=10)
    listener.communicate(timeout=30)  # closes its stdin: it exits
    assert listener.returncode == 0
    left = port.stat()
    recorder = spawn([PYTHON, "-m", "kinova_safe_compliance.tools.bag_record", "-o", str(tmp_path / "bag"),
                      "--topics", "/gen3/joint_states", "--duration", "20"], env=env)
    lines = wait_for_line(recorder, "bag_record: recording", 30)  # printed once its participant exists
    made = port.stat()
    assert made.st_ino != left.st_ino and made.st_size > left.st_size, (left, made)  # 8192 messages, not 512
    assert lines[0].startswith("bag_record: removed "), lines
    assert remove_unused_ports(domain) == [] and port.stat().st_ino == made.st_ino  # in use: kept
