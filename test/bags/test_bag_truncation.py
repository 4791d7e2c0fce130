"""No recorded data lost: a bag's writer puts its chunks on disk as it goes, and a killed or cut
bag is read up to its last complete chunk, with a warning that says how much that is."""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from kinova_safe_compliance.bags import (
    FLUSH_INTERVAL_S,
    BagError,
    BagRecoveredWarning,
    BagWriter,
    bag_topics,
    iter_messages,
    read_bag,
)
from kinova_safe_compliance.bags.recovery import MAGIC

from ..conftest import wait_for_line

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).parent
JS, WRENCH = "/gen3/joint_states", "/ft_sensor/wrench"
STEP_S = 2.0 ** -10  # a fake clock step that adds up exactly: 512 steps are 0.5 s


def _recovered(bag: Path) -> tuple[list, str]:
    """(the messages of ``bag``, the recovery warning's text); fails without exactly that warning."""
    with pytest.warns(BagRecoveredWarning) as record:
        messages = list(iter_messages(bag))
    notes = {str(w.message) for w in record if issubclass(w.category, BagRecoveredWarning)}
    assert len(notes) == 1, notes
    return messages, notes.pop()


def test_a_chunk_goes_to_disk_once_its_oldest_message_is_flush_interval_old(tmp_path, bagkit):
    """On a fake clock: the file on disk while the writer is open is what SIGKILL would leave
    (what Python still buffers is not in it). The header is there from the start."""
    now = [0.0]
    writer = BagWriter(tmp_path / "bag", flush_interval_s=0.5, clock=lambda: now[0])
    writer.add_topic(JS, "sensor_msgs/msg/JointState")
    mcap = writer.staged / "bag.mcap"
    assert mcap.read_bytes()[:8] == MAGIC and mcap.stat().st_size > 8
    raw = [bagkit.joint_state_cdr(k, [0.001 * k] * 7, [0.0] * 7, [0.0] * 7) for k in range(1400)]
    on_disk = {}
    for k in range(1400):
        now[0] = k * STEP_S
        writer.write(JS, 1_000_000 * k, raw[k])
        if k + 1 in (512, 513, 1025, 1026, 1400):
            on_disk[k + 1] = _recovered(writer.staged)[0]
    # Message 0 at t = 0 is due at 0.5 s: message 512 (t = 0.5 s) closes the chunk 0..512.
    assert {n: len(m) for n, m in on_disk.items()} == {512: 0, 513: 513, 1025: 513, 1026: 1026, 1400: 1026}
    assert on_disk[1400] == [(JS, "sensor_msgs/msg/JointState", 1_000_000 * k, raw[k]) for k in range(1026)]
    # Idle: nothing is written, and the pending 374 messages reach the disk when due.
    now[0] = 1026 * STEP_S + 0.5 - STEP_S
    assert not writer.flush_if_due()
    now[0] += STEP_S
    assert writer.flush_if_due()
    messages, note = _recovered(writer.staged)
    assert len(messages) == 1400 and "read 1400 messages of 1 topic from its 3 complete chunks" in note
    assert writer.close() == tmp_path / "bag"
    assert len(list(iter_messages(tmp_path / "bag"))) == 1400  # and the finished bag reads without a warning


@pytest.mark.integration  # starts a process
@pytest.mark.parametrize("compress", [False, True], ids=["plain", "zstd"])
def test_a_writer_killed_with_sigkill_loses_at_most_its_last_flush_interval(tmp_path, compress):
    """A process writing 1 kHz of joint states and wrenches in real time kills itself after 3 s."""
    bag = tmp_path / "bag"
    proc = subprocess.run([sys.executable, str(HERE / "write_until_killed.py"), str(bag), "3",
                           *(["--compress"] if compress else [])],
                          capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == -signal.SIGKILL, proc.stdout + proc.stderr
    samples, last_write_ns = map(int, proc.stdout.split("killing ")[1].split())
    staged = tmp_path / "bag.partial" / "bag"
    assert not bag.exists() and sorted(p.name for p in staged.iterdir()) == ["bag.mcap"]  # no metadata.yaml
    with pytest.warns(BagRecoveredWarning, match=r"read \d+ messages of 2 topics"):
        data = read_bag(staged)
    n = len(data[WRENCH].stamp_ns)
    lost_s = (last_write_ns - data[WRENCH].recv_ns[-1]) / 1e9
    print(f"recovered {n} of {samples} samples; the last recovered was written {lost_s:.3f} s before the kill")
    assert 0 < n < samples and len(data[JS].stamp_ns) - n in (0, 1)  # a chunk may end inside a sample
    for topic in (JS, WRENCH):  # every sample once, in order, up to the last flush
        np.testing.assert_array_equal(data[topic].stamp_ns, np.arange(len(data[topic].stamp_ns)) * 1_000_000)
    np.testing.assert_array_equal(data[WRENCH].values["wrench"][:, 0], np.arange(n))
    assert lost_s <= 1.0


def _chunk_ends(mcap: Path) -> list[tuple[int, int]]:
    """(end offset, last log time) of each chunk of a finished MCAP file, from its summary (the
    ``mcap`` package, an independent reader)."""
    from mcap.reader import make_reader

    with open(mcap, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    return sorted((c.chunk_start_offset + c.chunk_length, c.message_end_time) for c in chunks)


@pytest.fixture(scope="module", params=[False, True], ids=["plain", "zstd"])
def chunked(request, tmp_path_factory, bagkit):
    """A 2 s synthetic bag (2000 joint states and wrenches) in chunks of 0.25 s, its messages."""
    bag = bagkit.make(tmp_path_factory.mktemp("chunked") / "bag", 2.0, compress=request.param, chunk_s=0.25)
    return bag, list(iter_messages(bag))


def _cut(bag: Path, tmp_path: Path, size: int) -> Path:
    out = tmp_path / f"cut_{size}"
    shutil.copytree(bag, out)
    mcap = out / "bag.mcap"
    mcap.write_bytes(mcap.read_bytes()[:size])
    return out


def _cuts(mcap: Path) -> dict[str, int]:
    size, ends = mcap.stat().st_size, [end for end, _ in _chunk_ends(mcap)]
    return {"magic only": 8, "inside the magic": 5, "inside chunk 1": ends[0] - 1, "at chunk 3's end": ends[2],
            "a byte after chunk 3": ends[2] + 1, "half": size // 2, "before the summary": ends[-1] + 100,
            "37 bytes short": size - 37, "a few bytes short": size - 5, "one byte short": size - 1}


@pytest.mark.parametrize("where", ["magic only", "inside the magic", "inside chunk 1", "at chunk 3's end",
                                   "a byte after chunk 3", "half", "before the summary", "37 bytes short",
                                   "a few bytes short", "one byte short"])
def test_a_truncated_bag_reads_up_to_its_last_complete_chunk(chunked, tmp_path, where):
    bag, written = chunked
    mcap = bag / "bag.mcap"
    ends = _chunk_ends(mcap)
    assert len(ends) >= 7 and len(written) == 4000  # a chunk every 0.25 s of 2 s
    cut = _cuts(mcap)[where]
    complete = [t for end, t in ends if end <= cut]
    expected = [m for m in written if complete and m[2] <= complete[-1]]  # bag timestamps increase
    messages, note = _recovered(_cut(bag, tmp_path, cut))
    assert messages == expected  # topic, type, timestamp and bytes
    n, chunks = len(expected), len(complete)
    assert (f"read {n} messages of {2 if n else 0} topics from its {chunks} complete chunk{'' if chunks == 1 else 's'}"
            in note), note
    assert "its metadata.yaml lists 4000" in note
    if n:
        span = (expected[-1][2] - expected[0][2]) / 1e9
        assert f"{span:.3f} s of bag time" in note, note
    with pytest.warns(BagRecoveredWarning):
        counts = {t: c for t, (_, c) in bag_topics(tmp_path / f"cut_{cut}").items()}
    assert counts == Counter(m[0] for m in expected)  # a chunk may end between a step's wrench and joint state


@pytest.mark.parametrize("compress", [False, True], ids=["plain", "zstd"])
def test_a_corrupt_chunk_of_an_unfinished_file_is_still_an_error(tmp_path, bagkit, compress):
    """Only the cut is forgiven: a whole chunk that does not decode (here: its uncompressed size
    is wrong) is corruption. (rosbags writes no chunk checksums, so damage to the records' bytes
    themselves shows only if it breaks their structure or CDR, as in a finished file.)"""
    bag = bagkit.make(tmp_path / "bag", 2.0, compress=compress, chunk_s=0.25)
    mcap = bag / "bag.mcap"
    raw = bytearray(mcap.read_bytes()[: mcap.stat().st_size // 2])
    chunk = 8 + 9 + int.from_bytes(raw[9:17], "little")  # the first chunk record follows the header record
    assert raw[chunk] == 0x06
    raw[chunk + 9 + 16] ^= 0x01  # its uncompressed size
    mcap.write_bytes(bytes(raw))
    for read in (read_bag, lambda b: list(iter_messages(b))):
        with pytest.raises(BagError, match=rf"cannot read the bag at .*: the chunk at byte {chunk} is corrupt: "
                                           rf".*Chunk size mismatch"):
            read(bag)


def test_reading_an_interrupted_bag_by_its_final_name_says_where_the_data_is(tmp_path, bagkit):
    writer = BagWriter(tmp_path / "bag")
    writer.add_topic(JS, "sensor_msgs/msg/JointState")
    writer.write(JS, 1, bagkit.joint_state_cdr(0, [0.0] * 7, [0.0] * 7, [0.0] * 7))
    with pytest.raises(BagError, match=re.escape(f"an interrupted recording: what it wrote, up to its last flush, "
                                                 f"is in {tmp_path / 'bag.partial' / 'bag'}")):
        read_bag(tmp_path / "bag")
    writer.abort()


def _bag_replay(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "kinova_safe_compliance.tools.bag_replay", *map(str, args)],
                          capture_output=True, text=True, timeout=120, cwd=ROOT)


@pytest.mark.integration  # starts a process
def test_offline_replay_of_a_truncated_bag_warns_once_and_replays_its_complete_chunks(chunked, tmp_path):
    bag, written = chunked
    cut = _cut(bag, tmp_path, (bag / "bag.mcap").stat().st_size // 2)
    counts = Counter(m[0] for m in _recovered(cut)[0])
    assert 0 < counts[JS] < 2000
    proc = _bag_replay("offline", cut, "-o", tmp_path / "out.npz")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (line,) = proc.stderr.strip().splitlines()
    assert line.startswith(f"bag_replay: warning: {cut}: unfinished MCAP file bag.mcap") and \
        f"read {counts.total()} messages of 2 topics" in line, line
    assert (f"lockstep bag, {counts[JS]} joint states and {counts[WRENCH]} wrenches -> {counts[JS]} estimates"
            in proc.stdout), proc.stdout


@pytest.mark.integration  # starts a process
def test_online_replay_of_a_truncated_bag_warns_once_and_publishes_its_complete_chunks(chunked, tmp_path):
    bag, written = chunked
    cut = _cut(bag, tmp_path, (bag / "bag.mcap").stat().st_size // 2)
    counts = Counter(m[0] for m in _recovered(cut)[0])
    proc = _bag_replay("online", cut, "--fast", "--subscribers", "0", "--delay", "0")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (line,) = proc.stderr.strip().splitlines()
    assert line.startswith("bag_replay: warning: ") and f"read {counts.total()} messages" in line, line
    for topic in (JS, WRENCH):
        assert f"bag_replay: {topic}: {counts[topic]} messages published" in proc.stdout, proc.stdout


TOPICS = [JS, WRENCH, "/torque_estimator/external_torque", "/gen3/joint_command"]


@pytest.mark.stress
@pytest.mark.slow
def test_a_recorder_killed_with_sigkill_keeps_all_but_its_last_second(spawn, tmp_path):
    """``bag_record`` takes 4 kHz (four 1 kHz topics) and is killed with SIGKILL 3 s in. Every
    tick published at least 1 s before the kill is in ``<out>.partial/<out>``, once and in order."""
    kill_a_recorder(spawn, tmp_path)


def kill_a_recorder(spawn, tmp_path) -> dict:
    """The test above (also the chaos suite's): its figures, asserted here."""
    bag = tmp_path / "rec"
    recorder = spawn([str(Path(sys.executable).with_name("bag_record")), "-o", str(bag), "--topics", *TOPICS])
    (started,) = [line for line in wait_for_line(recorder, "bag_record: recording", 30) if "recording" in line]
    staged = tmp_path / "rec.partial" / "rec"
    assert f"in {staged}, on disk but for its last {FLUSH_INTERVAL_S:g} s" in started, started
    publisher = spawn([sys.executable, str(HERE / "publish_ticks.py"), "--progress", "100", "5", "1"])
    progress = wait_for_line(publisher, "tick 3000 ", 60)
    killed_ns = time.monotonic_ns()
    os.kill(recorder.pid, signal.SIGKILL)
    assert recorder.wait(timeout=10) == -signal.SIGKILL
    out, _ = publisher.communicate(timeout=60)
    assert publisher.returncode == 0, out
    ticks = [tuple(map(int, line.split()[1:])) for line in progress if line.startswith("tick ")]
    before = max(k for k, t in ticks if t <= killed_ns - 1_000_000_000)  # ticks 0..before: published 1 s before
    assert not bag.exists() and not (staged / "metadata.yaml").exists()
    with pytest.warns(BagRecoveredWarning, match=r"read \d+ messages of 4 topics"):
        data = read_bag(staged)
    counts = {topic: len(data[topic].stamp_ns) for topic in TOPICS}
    # The newest tick kept on every topic, and (a lower bound) how long before the kill it was published.
    kept = min(counts.values()) - 1
    published_s = (killed_ns - min(t for k, t in ticks if k >= kept)) / 1e9 if kept <= ticks[-1][0] else 0.0
    print(f"killed after tick {ticks[-1][0]}; tick {before} was published 1 s before the kill; recovered {counts}: "
          f"tick {kept} kept, published at least {published_s:.3f} s before the kill")
    for topic in TOPICS:  # every message once, in order: stamps 0..n-1 ms
        np.testing.assert_array_equal(data[topic].stamp_ns, np.arange(counts[topic]) * 1_000_000)
        assert before + 1 <= counts[topic] < 5000, (topic, counts[topic], before)
    return {"published": ticks[-1][0] + 1, "kept": kept + 1, "lost_s": published_s}
