"""Bad bags: one clear line, a non-zero exit, and no output that looks complete.

A truncated MCAP file is not among them: it is read up to its last complete chunk, with a warning
(test_bag_truncation.py). A finished MCAP file without its metadata.yaml still is: a recorder that
finishes the file writes metadata.yaml right after, so its absence is damage, not a kill.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from kinova_safe_compliance.bags import BagError, BagWriter, iter_messages, read_bag
from kinova_safe_compliance.bags.replay import estimator_parameters, replay_estimator

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def good(tmp_path_factory, bagkit):
    return bagkit.make(tmp_path_factory.mktemp("good") / "good", 2.0)


def _copy(good, tmp_path, name):
    bag = tmp_path / name
    shutil.copytree(good, bag)
    return bag, next(bag.glob("*.mcap"))


def _corrupt(good, tmp_path):
    bag, data = _copy(good, tmp_path, "corrupt")
    raw = bytearray(data.read_bytes())
    for i in range(len(raw) // 2, len(raw) // 2 + 300):
        raw[i] ^= 0x5A
    data.write_bytes(bytes(raw))
    return bag


def _no_metadata(good, tmp_path):
    bag, _ = _copy(good, tmp_path, "no_metadata")
    (bag / "metadata.yaml").unlink()
    return bag


def _wrong_types(good, tmp_path):
    bag = tmp_path / "wrong_types"
    writer = BagWriter(bag)
    writer.add_topic("/gen3/joint_states", "geometry_msgs/msg/WrenchStamped")
    writer.add_topic("/ft_sensor/wrench", "geometry_msgs/msg/WrenchStamped")
    writer.close()
    return bag


def _no_joint_states(good, tmp_path):
    bag = tmp_path / "no_joint_states"
    writer = BagWriter(bag)
    writer.add_topic("/ft_sensor/wrench", "geometry_msgs/msg/WrenchStamped")
    writer.close()
    return bag


def _undecodable_message(good, tmp_path):
    # A sound container whose 1500th joint state is not a JointState: found only midway.
    from kinova_safe_compliance.bags import iter_messages as messages

    bag = tmp_path / "undecodable"
    writer = BagWriter(bag)
    writer.add_topic("/gen3/joint_states", "sensor_msgs/msg/JointState")
    writer.add_topic("/ft_sensor/wrench", "geometry_msgs/msg/WrenchStamped")
    n = 0
    for topic, _, t, raw in messages(good):
        if topic == "/gen3/joint_states":
            n += 1
            raw = b"\x00\x01\x00\x00\xff\xff\xff\x7f" if n == 1500 else raw
        writer.write(topic, t, raw)
    return writer.close()


def _interrupted(good, tmp_path):
    bag = tmp_path / "interrupted"
    (tmp_path / "interrupted.partial").mkdir()
    return bag


def _says(line: str, words) -> bool:
    return any(w in line for w in ((words,) if isinstance(words, str) else words))


CASES = {
    "missing": (lambda good, tmp: tmp / "nothing_here", "no bag at"),
    "interrupted": (_interrupted, "an interrupted recording"),
    "corrupt": (_corrupt, ("is corrupt", "cannot decode")),  # a damaged chunk, or damaged message bytes
    "no_metadata": (_no_metadata, "cannot read the bag"),
    "wrong_types": (_wrong_types, "/gen3/joint_states has type geometry_msgs/msg/WrenchStamped, "
                                  "expected sensor_msgs/msg/JointState"),
    "no_joint_states": (_no_joint_states, "topics not in the bag: /gen3/joint_states"),
    "undecodable_message": (_undecodable_message, "cannot decode a sensor_msgs/msg/JointState"),
}


@pytest.mark.integration  # starts a process
@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("output", ["out_bag", "out.npz"])
def test_offline_replay_of_a_bad_bag(good, tmp_path, case, output):
    make, words = CASES[case]
    bag = make(good, tmp_path)
    out = tmp_path / output
    proc = subprocess.run([sys.executable, "-m", "kinova_safe_compliance.tools.bag_replay", "offline", str(bag),
                           "-o", str(out)], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("bag_replay: ") and _says(lines[0], words), proc.stderr
    assert "Traceback" not in proc.stderr
    leftovers = [p.name for p in tmp_path.iterdir() if p.name.startswith(out.name)]
    assert leftovers == [], leftovers  # neither the output nor a .partial of it


@pytest.mark.integration  # starts a process
@pytest.mark.parametrize("case", ["corrupt", "wrong_types", "missing"])
def test_online_replay_of_a_bad_bag(good, tmp_path, case):
    make, words = CASES[case]
    bag = make(good, tmp_path)
    args = ["online", str(bag), "--delay", "0"]
    if case == "wrong_types":
        args += ["--topics", "/gen3/joint_states"]
    proc = subprocess.run([sys.executable, "-m", "kinova_safe_compliance.tools.bag_replay", *args],
                          capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    if case == "wrong_types":
        assert "/gen3/joint_states is geometry_msgs/msg/WrenchStamped, the contract says sensor_msgs/msg/JointState" \
            in lines[0]
    else:
        assert _says(lines[0], words), lines[0]


def test_the_library_raises_bag_errors(good, tmp_path):
    for case in ("corrupt", "no_metadata", "missing"):
        bag = CASES[case][0](good, tmp_path)
        with pytest.raises(BagError):
            read_bag(bag)
        with pytest.raises(BagError):
            list(iter_messages(bag))
    with pytest.raises(BagError, match="cannot decode"):
        replay_estimator(_undecodable_message(good, tmp_path), estimator_parameters())


def test_an_interrupted_writer_leaves_only_a_partial(tmp_path, bagkit):
    writer = BagWriter(tmp_path / "bag")
    writer.add_topic("/gen3/joint_states", "sensor_msgs/msg/JointState")
    writer.write("/gen3/joint_states", 1, bagkit.joint_state_cdr(0, [0.0] * 7, [0.0] * 7, [0.0] * 7))
    assert not (tmp_path / "bag").exists() and (tmp_path / "bag.partial").is_dir()
    with pytest.raises(BagError, match="interrupted recording"):
        read_bag(tmp_path / "bag")
    writer.abort()
    assert list(tmp_path.iterdir()) == []
