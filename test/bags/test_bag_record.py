"""bag_record: no loss at 1 kHz, bags that independent MCAP readers and ``ros2 bag info`` accept."""

from __future__ import annotations

import os
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from kinova_safe_compliance.bags import bag_topics, read_bag
from kinova_safe_compliance.contract import load_contract

from ..conftest import session_ros_environment, wait_for_line

ROOT = Path(__file__).resolve().parents[2]
PUBLISHER = Path(__file__).with_name("publish_ticks.py")
TOPICS = ["/gen3/joint_states", "/ft_sensor/wrench", "/torque_estimator/external_torque", "/gen3/joint_command"]
SECONDS = 60


@pytest.mark.stress
@pytest.mark.slow
def test_60_s_at_1_khz_of_four_topics_loses_nothing(spawn, tmp_path):
    bag = tmp_path / "rec"
    recorder = spawn([sys.executable, "-m", "kinova_safe_compliance.tools.bag_record", "-o", str(bag),
                      "--topics", *TOPICS])
    wait_for_line(recorder, "bag_record: recording", 30)
    publisher = spawn([sys.executable, str(PUBLISHER), str(SECONDS), "1"])
    out, _ = publisher.communicate(timeout=SECONDS + 60)
    assert publisher.returncode == 0, out
    published = {line.split()[1]: int(line.split()[2]) for line in out.splitlines() if line.startswith("published")}
    assert published == dict.fromkeys(TOPICS, SECONDS * 1000), out
    recorder.send_signal(signal.SIGINT)
    log, _ = recorder.communicate(timeout=60)
    assert recorder.returncode == 0, log
    received = {t: int(line.rsplit(":", 1)[1].split()[0]) for line in log.splitlines()
                for t in TOPICS if line.startswith(f"bag_record: {t}:")}
    lost = {t: published[t] - received[t] for t in TOPICS}
    print(f"published {published}; received {received}; lost {lost}; publisher: {out.splitlines()[-1]}")
    assert received == published, lost
    # Every message once, in order: stamps 0..N-1 ms on every topic.
    assert {t: n for t, (_, n) in bag_topics(bag).items()} == published
    data = read_bag(bag, ["/gen3/joint_states", "/gen3/joint_command"])
    for topic in data:
        np.testing.assert_array_equal(data[topic].stamp_ns, np.arange(SECONDS * 1000) * 1_000_000)


def test_a_recorded_bag_opens_in_the_mcap_readers_with_schemas_and_counts(lockstep_bag):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    expected = {t: (mt, n) for t, (mt, n) in bag_topics(lockstep_bag).items()}
    mcap_file = next(Path(lockstep_bag).glob("*.mcap"))
    with open(mcap_file, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        channels = {c.topic: c for c in summary.channels.values()}
        assert set(channels) == set(expected)
        for topic, channel in channels.items():
            schema = summary.schemas[channel.schema_id]
            assert schema.name == expected[topic][0] and schema.encoding == "ros2msg"
            assert channel.message_encoding == "cdr"
            assert summary.statistics.channel_message_counts[channel.id] == expected[topic][1]
        counts, first = dict.fromkeys(expected, 0), {}
        for _, channel, _, msg in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            first.setdefault(channel.topic, msg)
    assert counts == {t: n for t, (_, n) in expected.items()}
    js = first["/gen3/joint_states"]
    assert list(js.name) == [f"joint_{i}" for i in range(1, 8)] and len(js.effort) == 7
    assert first["/ft_sensor/wrench"].header.frame_id == "ft_frame"
    assert first["/clock"].clock.sec == 0


def test_metadata_has_what_jazzy_ros2_bag_info_reads(lockstep_bag):
    info = yaml.safe_load((Path(lockstep_bag) / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    for key in ("duration", "starting_time", "message_count", "topics_with_message_count", "compression_format",
                "compression_mode", "relative_file_paths", "files", "custom_data", "ros_distro"):
        assert key in info, key
    assert isinstance(info["custom_data"], dict) and isinstance(info["ros_distro"], str)
    assert info["duration"]["nanoseconds"] > 0 and info["starting_time"]["nanoseconds_since_epoch"] > 0
    assert info["relative_file_paths"] == [f["path"] for f in info["files"]]
    assert (Path(lockstep_bag) / info["relative_file_paths"][0]).is_file()
    total = 0
    contract = load_contract()
    for entry in info["topics_with_message_count"]:
        meta = entry["topic_metadata"]
        assert set(meta) >= {"name", "type", "serialization_format", "offered_qos_profiles", "type_description_hash"}
        assert meta["serialization_format"] == "cdr" and meta["type_description_hash"].startswith("RIHS01_")
        assert meta["type"] == contract.topic(meta["name"])["type"]
        (qos,) = meta["offered_qos_profiles"]  # the contract's profile, as a v9 list of mappings
        profile = contract.topic(meta["name"])["qos_profile"]
        assert (qos["reliability"], qos["durability"], qos["depth"]) == (
            profile["reliability"], profile["durability"], profile["depth"])
        total += entry["message_count"]
    assert total == info["message_count"] == info["files"][0]["message_count"]


@pytest.mark.stress
@pytest.mark.slow
def test_a_recorder_stopped_for_4_s_of_wall_time_is_not_taken_for_dead(spawn, tmp_path):
    """Each process that has a port open takes a waiting listener that has not moved for the
    port's health-check time (Fast DDS: 1 s) for dead, and drops all that is queued for it. The
    recorder's port waits 5 s. 400 messages of one writer fit its segment and the port."""
    bag = tmp_path / "rec"
    recorder = spawn([sys.executable, "-m", "kinova_safe_compliance.tools.bag_record", "-o", str(bag),
                      "--topics", "/gen3/joint_states"])
    wait_for_line(recorder, "bag_record: recording", 30)
    talker = spawn([sys.executable, str(PUBLISHER), "6", "1", "100", "/gen3/joint_states"])  # 600 messages
    wait_for_line(talker, "publishing", 30)
    time.sleep(1.0)
    os.kill(recorder.pid, signal.SIGSTOP)
    try:
        time.sleep(4.0)
    finally:
        os.kill(recorder.pid, signal.SIGCONT)
    out, _ = talker.communicate(timeout=60)
    assert talker.returncode == 0 and "published /gen3/joint_states 600" in out, out
    recorder.send_signal(signal.SIGINT)
    log, _ = recorder.communicate(timeout=60)
    assert recorder.returncode == 0, log
    stamps = read_bag(bag, ["/gen3/joint_states"])["/gen3/joint_states"].stamp_ns
    missing = sorted(set(range(600)) - set((stamps // 10_000_000).tolist()))
    assert not missing, (missing[0], missing[-1], len(missing))


def test_ctrl_z_does_not_stop_the_recorder(spawn, tmp_path):
    """A stopped recorder can hold up the graph (see ``_stall_recorder``), so SIGTSTP is refused."""
    recorder = spawn([sys.executable, "-m", "kinova_safe_compliance.tools.bag_record", "-o", str(tmp_path / "rec"),
                      "--topics", "/gen3/joint_states"])
    wait_for_line(recorder, "bag_record: recording", 30)
    recorder.send_signal(signal.SIGTSTP)
    wait_for_line(recorder, "Ctrl-Z ignored", 10)
    state = Path(f"/proc/{recorder.pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    assert state != "T"  # not stopped
    recorder.send_signal(signal.SIGINT)
    log, _ = recorder.communicate(timeout=30)
    assert recorder.returncode == 0 and "bag_record: wrote" in log, log


STALLING_RECORDER = Path(__file__).with_name("stalling_recorder.py")


@pytest.mark.integration
def test_a_recorder_whose_loop_stalls_for_1_s_holds_the_lockstep_graph_within_its_lag(tmp_path, bagkit):
    """The recorder's loop sleeps 1 s of wall time at 0.3 s (simulated). Unheld, the lockstep graph
    ran on to its end meanwhile (0.3 -> 1.0 s); the driver holds it once the recorder is
    ``lockstep_recorder_lag_s`` (0.05 s, the trial runner's) behind what it last reported (every
    10 ms), and every step of every 1 kHz topic is in the bag."""
    from kinova_safe_compliance.experiments.exactness import final_counters
    from kinova_safe_compliance.experiments.trial import Trial, TrialRunner

    class StallingRunner(TrialRunner):
        def _recorder_args(self, trial, bag):
            return [self.python, str(STALLING_RECORDER), "0.3", "1.0", *super()._recorder_args(trial, bag)[3:]]

    topics = bagkit.lockstep_topics
    scenario = ({"t": 0.0, "action": "start_torque_mode"}, {"t": 1.0, "action": "end"})
    runner = StallingRunner(session_ros_environment(), timeout_s=150.0, retries=0)
    bag = runner.run(Trial("stall", scenario, {}, topics), tmp_path).bag
    log = (tmp_path / "bag_record.log").read_text()
    stalled = [line.split() for line in log.splitlines() if line.startswith("stalled ")]
    assert len(stalled) == 1, log
    at_s, after_s = int(stalled[0][1]) * 1e-9, int(stalled[0][2]) * 1e-9
    assert 0.3 <= at_s < 0.4 and after_s - at_s <= 0.05 + 0.01 + 0.005, (at_s, after_s)  # lag, report, 5 steps
    data = read_bag(bag)
    missing = {topic: sorted(set(range(1000)) - set((data[topic].stamp_ns // 1_000_000).tolist()))
               for topic in topics}
    assert not any(missing.values()), {topic: (m[0], m[-1], len(m)) for topic, m in missing.items() if m}
    assert int(final_counters(bag)["gen3_driver"]["recorder_holds"]) >= 1


def _recorder_pids(directory: Path) -> list[int]:
    """Pids of the bag_record processes recording into ``directory``."""
    found = []
    for entry in Path("/proc").glob("[0-9]*"):
        try:
            cmdline = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"kinova_safe_compliance.tools.bag_record" in cmdline and str(directory / "bag").encode() in cmdline:
            found.append(int(entry.name))
    return found


def _stall_recorder(context, directory: Path, at_s: float, stop_s: float, done: list) -> None:
    """From ``at_s`` of simulated time (/clock) on, SIGSTOP the trial's recorder for ``stop_s`` of
    wall time; ``done`` gets (simulated time stopped, simulated time at the end of the stop, pids,
    undone stops, wall time the stop lasted).

    A stop that lands while the recorder's listener holds its port's lock holds up every writer
    that sends to it: Fast DDS times the lock out after 1 s and remakes the port, which lost the
    whole stall (the 100 steps took 3.3-7.5 s of wall time in 4 of 32 runs), and in a fifth the
    graph hung for good. A stop during which the graph does not move on 3 steps in 0.25 s of wall
    time is therefore undone at once, before that timeout, and tried again 0.1 s (simulated) later.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rosgraph_msgs.msg import Clock

    from kinova_safe_compliance.nodes.common import qos_for

    node = rclpy.create_node("stall_trigger", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    now = [0.0]
    node.create_subscription(Clock, "/clock", lambda m: now.__setitem__(0, m.clock.sec + m.clock.nanosec * 1e-9),
                             qos_for("/clock"))

    def spin_until(t: float, limit_s: float = 60.0) -> bool:
        deadline = time.monotonic() + limit_s
        while now[0] < t - 1e-6 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        return now[0] >= t - 1e-6

    def spin_for(wall_s: float) -> None:
        deadline = time.monotonic() + wall_s
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)

    pids, stopped_at, undone, wall_s = [], None, [], None
    try:
        spin_until(at_s)
        pids = _recorder_pids(directory)
        for _ in range(5):
            start = now[0]
            for pid in pids:
                os.kill(pid, signal.SIGSTOP)
            if spin_until(start + 3e-3, limit_s=0.25):
                stopped_at, began = start, time.monotonic()
                spin_for(stop_s)
                wall_s = time.monotonic() - began
                break
            for pid in pids:
                os.kill(pid, signal.SIGCONT)
            undone.append(start)
            spin_until(now[0] + 0.1)
    finally:
        for pid in pids:
            os.kill(pid, signal.SIGCONT)
        node.destroy_node()
    done.append((stopped_at, now[0], pids, undone, wall_s))


def _stalled_trial(directory: Path, context, topics) -> tuple[tuple, dict[str, list[int]]]:
    """A 3 s lockstep trial whose recorder is stopped for 1 s of wall time from 0.5 s on: (how the
    stop went, the steps missing from each 1 kHz topic of its bag)."""
    from kinova_safe_compliance.experiments.trial import Trial, TrialRunner

    directory.mkdir()
    scenario = ({"t": 0.0, "action": "start_torque_mode"}, {"t": 3.0, "action": "end"})
    done: list = []
    stopper = threading.Thread(target=_stall_recorder, args=(context, directory, 0.5, 1.0, done), daemon=True)
    stopper.start()
    runner = TrialRunner(session_ros_environment(), timeout_s=150.0, retries=0)
    bag = runner.run(Trial("stall", scenario, {}, topics), directory).bag
    stopper.join(5)
    (stopped, resumed, pids, undone, wall_s), = done
    assert len(pids) == 1 and stopped is not None and 0.5 <= stopped < 1.2, done  # mid-run
    assert wall_s >= 1.0 and 0.003 <= resumed - stopped <= 0.05 + 0.01 + 0.005, done  # held within the lag
    data = read_bag(bag)
    steps = set(range(3000))  # /clock's stamps are the steps too: its losses count like the others'
    return done[0], {topic: sorted(steps - set((data[topic].stamp_ns // 1_000_000).tolist())) for topic in topics}


@pytest.mark.stress
@pytest.mark.slow
def test_a_recorder_stopped_for_1_s_of_a_lockstep_run_holds_the_graph_and_loses_nothing(tmp_path, rclpy_context,
                                                                                         bagkit):
    """A whole recorder process stopped (SIGSTOP: Fast DDS's threads too) takes nothing; unheld,
    the graph ran on past what the best-effort queues hold (the estimator's segment: ~130 steps,
    tools/fastdds.py). The driver holds it within ``lockstep_recorder_lag_s`` of the recorder's
    last report, so the stop costs wall time, not samples. A stop that holds up the writers (it
    landed in a port's lock) is undone and tried again; 1 of 18 runs of the older, unheld test
    lost the whole stall with no sign why, so this is a stress test, run once (no second trial):
    a loss fails it with the stop's figures (when, how long in wall time, undone stops)."""
    topics = bagkit.lockstep_topics  # the nine 1 kHz topics of the lockstep bag fixture
    done, missing = _stalled_trial(tmp_path / "trial", rclpy_context, topics)
    lost = {topic: (m[0], m[-1], len(m)) for topic, m in missing.items() if m}
    stopped, resumed, _, undone, wall_s = done
    assert not lost, (f"a recorder stopped at {stopped:.3f} s (simulated) until {resumed:.3f} s, {wall_s:.2f} s of "
                      f"wall time, after undone stops at {undone}, lost (first, last, count) of steps: {lost}")
