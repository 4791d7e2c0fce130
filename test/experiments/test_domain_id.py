"""ROS_DOMAIN_ID: the caller's when given, else one that no participant on this host uses."""

from __future__ import annotations

import socket

import pytest

from kinova_safe_compliance.experiments.processes import default_domain_id
from kinova_safe_compliance.ros_domain import domain_in_use, domain_port_range


def test_the_callers_domain_is_used_as_given():
    assert default_domain_id({"ROS_DOMAIN_ID": "42"}, in_use=lambda d: True) == 42
    with pytest.raises(ValueError, match="ROS_DOMAIN_ID must be an integer, got 'x'"):
        default_domain_id({"ROS_DOMAIN_ID": "x"})


def test_without_one_the_first_free_domain_from_the_pids_start_is_chosen():
    busy = {8, 9, 10}
    assert default_domain_id({}, pid=7, in_use=busy.__contains__) == 11  # starts at 1 + 7 % 100 = 8
    assert default_domain_id({"ROS_DOMAIN_ID": " "}, pid=99, in_use=lambda d: d == 100) == 1
    with pytest.raises(ValueError, match="every ROS domain in 1..100 is in use"):
        default_domain_id({}, pid=0, in_use=lambda d: True)


def test_a_bound_udp_port_of_a_domain_marks_it_in_use():
    domain = 150
    assert not domain_in_use(domain)  # 44900-45149: nothing of Fast DDS's here unless domain 150 runs
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", domain_port_range(domain).start + 11))
        assert domain_in_use(domain)
        assert not domain_in_use(domain + 1)


def test_a_mapped_shared_memory_port_marks_its_domain_in_use(tmp_path):
    (tmp_path / "net").mkdir()
    (tmp_path / "net" / "udp").write_text("  sl  local_address rem_address\n")
    (tmp_path / "77").mkdir()
    port = domain_port_range(3).start + 2
    (tmp_path / "77" / "maps").write_text(f"7f00-7f10 rw-s 0 00:1a 5 /dev/shm/fastrtps_port{port}\n")
    assert domain_in_use(3, tmp_path) and not domain_in_use(4, tmp_path)
    (tmp_path / "77" / "maps").write_text(f"7f00-7f10 rw-s 0 00:1a 5 /dev/shm/fastrtps_port{port} (deleted)\n")
    assert not domain_in_use(3, tmp_path)


@pytest.mark.integration  # starts a process
def test_the_suite_runs_on_the_callers_domain(tmp_path):
    import os
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    env = dict(os.environ, ROS_DOMAIN_ID="137")
    out = subprocess.run([sys.executable, "-m", "pytest", "--co", "-p", "no:cacheprovider",
                          "test/foundation/test_rejections.py"], cwd=root, env=env, capture_output=True,
                         text=True, timeout=120).stdout
    assert "ROS_DOMAIN_ID: 137 (the caller's)" in out, out
