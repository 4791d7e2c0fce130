"""Speed of ``bag_replay offline`` (issue 7: a 10 s bag at least 10x faster than real time).

What ``bag_replay offline BAG -o OUT`` does, timed in this process: find the bag's timing mode,
run its joint states and wrenches through the estimator pipeline of the ``torque_estimator`` node
(:func:`~kinova_safe_compliance.bags.replay.replay_estimator`, all four output topics, so the
equivalent wrench (Jᵀ)⁺τ̂e too) and write the outputs as a new MCAP bag. Without a bag, a 10 s
lockstep-stamped one is made first (1 kHz joint states and wrenches of a smooth motion with
noise: the message sizes and the pairing of a recorded run).
"""

from __future__ import annotations

import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from kinova_safe_compliance.bags import TYPESTORE, BagWriter, qos_profile
from kinova_safe_compliance.bags.replay import (
    JOINT_STATES, WRENCH, estimator_parameters, is_lockstep, read_inputs, replay_estimator, write_bag,
)
from kinova_safe_compliance.description import JOINT_NAMES

__all__ = ["lockstep_bag", "replay_realtime_factor"]

_NS = 1_000_000_000
_Q0 = np.array([0.0, 0.26, 3.14, -2.27, 0.0, 0.96, 1.57])  # a pose away from singularities [rad]


def lockstep_bag(path: str | Path, seconds: float = 10.0, seed: int = 0) -> Path:
    """Write a bag of 1 kHz joint states and wrenches with equal stamps (as in lockstep)."""
    t = TYPESTORE.types
    header, stamp = t["std_msgs/msg/Header"], t["builtin_interfaces/msg/Time"]
    vector = t["geometry_msgs/msg/Vector3"]
    rng = np.random.default_rng(seed)
    writer = BagWriter(path)
    try:
        for topic, msgtype in ((JOINT_STATES, "sensor_msgs/msg/JointState"), (WRENCH, "geometry_msgs/msg/WrenchStamped")):
            writer.add_topic(topic, msgtype, qos_profile("best_effort", depth=1))
        rates = np.arange(1.0, 8.0)  # [rad/s] one frequency per joint
        for k in range(int(round(seconds * 1000))):
            h = header(stamp=stamp(sec=k // 1000, nanosec=(k % 1000) * 1_000_000), frame_id="")
            q, v = _Q0 + 0.1 * np.sin(rates * k * 1e-3), 0.1 * rates * np.cos(rates * k * 1e-3)
            js = t["sensor_msgs/msg/JointState"](header=h, name=list(JOINT_NAMES), position=q, velocity=v,
                                                 effort=rng.normal(size=7))
            f, m = rng.normal(size=3) * 5.0, rng.normal(size=3) * 0.5
            w = t["geometry_msgs/msg/WrenchStamped"](
                header=header(stamp=h.stamp, frame_id="ft_frame"),
                wrench=t["geometry_msgs/msg/Wrench"](force=vector(*f), torque=vector(*m)))
            recv = 1_700_000_000 * _NS + k * 1_000_000
            writer.write(WRENCH, recv, bytes(TYPESTORE.serialize_cdr(w, "geometry_msgs/msg/WrenchStamped")))
            writer.write(JOINT_STATES, recv + 100_000, bytes(TYPESTORE.serialize_cdr(js, "sensor_msgs/msg/JointState")))
        return writer.close()
    except BaseException:
        writer.abort()
        raise


def _one_replay(bag: Path, out: Path) -> dict:
    from kinova_safe_compliance.timing_modes import mode_overrides  # the value bringup gives the node

    start, c0 = time.perf_counter(), time.process_time()
    messages = read_inputs(bag)
    mode = "lockstep" if is_lockstep(bag, messages=messages) else "realtime"
    params = estimator_parameters(None, {"sync_timeout_s": mode_overrides(mode)["torque_estimator"]["sync_timeout_s"]})
    result = replay_estimator(bag, params, messages=messages)
    t1, c1 = time.perf_counter(), time.process_time()
    write_bag(result, out)
    end = time.perf_counter()
    span = float((result.stamp_ns[-1] - result.stamp_ns[0]) / _NS + params["dt"]) if len(result) else 0.0
    return {"span_s": span, "replay_s": t1 - start, "replay_cpu_s": c1 - c0, "write_s": end - t1, "total_s": end - start}


def _spread(values: list) -> dict:
    return {"median": float(np.median(values)), "min": float(min(values)), "max": float(max(values))}


def replay_realtime_factor(bag: str | Path | None = None, repeat: int = 3, seconds: float = 10.0) -> dict:
    """Time ``bag_replay offline`` on ``bag`` (default: a :func:`lockstep_bag` of ``seconds``).

    Returns:
        ``replay_factor``: bag seconds per wall second of reading the bag, probing its mode and
        replaying it; ``cpu_factor`` the same on this process's CPU time; ``end_to_end_factor``
        with the writing of the output bag too (what the command takes); each median / min / max
        over ``repeat`` runs; ``runs`` (seconds per phase), ``bag_s`` (bag duration).
    """
    with tempfile.TemporaryDirectory(prefix="bench_replay_") as tmp:
        tmp = Path(tmp)
        path = Path(bag) if bag is not None else lockstep_bag(tmp / "bag", seconds)
        runs = []
        for r in range(repeat):
            runs.append(_one_replay(path, tmp / f"out_{r}"))
            shutil.rmtree(tmp / f"out_{r}", ignore_errors=True)
    span = runs[0]["span_s"]
    return {"bag_s": span, "runs": runs,
            "replay_factor": _spread([span / r["replay_s"] for r in runs]),
            "cpu_factor": _spread([span / r["replay_cpu_s"] for r in runs]),
            "end_to_end_factor": _spread([span / r["total_s"] for r in runs])}
