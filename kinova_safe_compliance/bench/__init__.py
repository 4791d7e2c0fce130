"""Benchmarks of the cores without ROS (what ``scripts/bench`` and ``scripts/bench_offline`` print)."""

from kinova_safe_compliance.bench.offline import bench_engine, offline_realtime_factor
from kinova_safe_compliance.bench.replay import lockstep_bag, replay_realtime_factor

__all__ = ["bench_engine", "lockstep_bag", "offline_realtime_factor", "replay_realtime_factor"]
