"""End-to-end check of the F/T path in realtime (a script, not a test: it measures timing).

Starts ``gen3_driver`` (realtime, reality gap off so the simulated box adds no noise, a force on
the tool that changes every step) and ``wrench_publisher`` as processes on their own ROS
domain, listens to ``/sim/ft_wrench`` (the truth) and ``/ft_sensor/wrench`` (through RDT/UDP and
the publisher) for ``--seconds``, then reports:

* rate of /ft_sensor/wrench [Hz] and the share of simulation steps that reached it;
* for every published wrench, the error against the truth of its step, matched by value along
  the truth's sequence, and its delay: the publisher's stamp (read time) minus the driver's
  stamp of that step, in 1 ms steps ("at most one sample of delay" = delay under 1);
* the publisher's own lost / out-of-order counters from /diagnostics.

Exit code 1 when the error exceeds 1e-5 N, the rate is under ``--min-hz``, or more than 0.1 % of
the records are lost or later than one sample.
"""

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["main"]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="check_ft_path", description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--min-hz", type=float, default=995.0)
    args = parser.parse_args(argv)
    from kinova_safe_compliance.experiments.processes import (ManagedProcess, RosEnvironment, default_domain_id,
                                                              free_udp_port)
    env = RosEnvironment(default_domain_id()).variables()  # the caller's ROS_DOMAIN_ID, else a free one
    os.environ.update({k: v for k, v in env.items() if k.startswith("ROS_")})
    port = free_udp_port()
    tmp = Path(tempfile.mkdtemp(prefix="check_ft_"))
    # A force on the tool that changes every step (the arm at rest would repeat its wrench, and
    # values are what the measured stream is matched by): replaced each 1 ms, a 3 mN staircase.
    steps = int((args.seconds + 40.0) * 1000)
    lines = [f"- {{t: {k * 1e-3:.3f}, action: apply_wrench, body: tool, force: [0, 0, {-1.0 - 0.003 * (k % 1000):.3f}]}}"
             for k in range(steps)]
    (tmp / "scenario.yaml").write_text("\n".join(lines) + "\n")
    py = sys.executable
    procs = [ManagedProcess([py, "-m", "kinova_safe_compliance.nodes.gen3_driver", "--ros-args",
                             "-p", "reality_gap:=false",
                             # warn: the driver logs each scheduled action, here 1000 lines a
                             # second, and writing them stalled its loop for 15-50 ms once a second
                             "--log-level", "warn", "-p", f"ft_box.port:={port}",
                             "-p", f"scenario_file:={tmp / 'scenario.yaml'}"], tmp / "gen3_driver.log", env),
             ManagedProcess([py, "-m", "kinova_safe_compliance.nodes.wrench_publisher", "--ros-args",
                             "-p", f"sensor_port:={port}"], tmp / "wrench_publisher.log", env)]
    try:
        return measure(args, tmp)
    finally:
        for proc in procs:
            proc.stop(grace_s=10.0)


def measure(args, tmp: Path) -> int:
    """Record both streams for ``args.seconds``, match them, print the figures; the exit code."""
    recorded = _record(args.seconds)
    if recorded is None:
        print(f"no /ft_sensor/wrench within 30 s; logs in {tmp}")
        return 1
    truth, measured, diag = recorded
    T, arrived = np.array([w for _, w in truth]), np.array([t for t, _ in truth])  # the driver's stamps
    W, stamps = np.array([w for _, w in measured]), np.array([t for t, _ in measured])  # the publisher's
    errors, delays = _match(T, arrived, W, stamps)
    if os.environ.get("CHECK_FT_DEBUG"):
        np.savez(tmp / "match.npz", T=T, arrived=arrived, W=W, stamps=stamps, errors=errors, delays=delays)
        print(f"match data in {tmp / 'match.npz'}")
    return _report(args, T, W, stamps, errors, delays, diag)


def _record(seconds: float):
    """(truth, measured, wrench publisher diagnostics) over ``seconds``, each stream a list of
    (stamp [s], wrench); None if no wrench came within 30 s."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import WrenchStamped
    from rclpy.qos import QoSProfile, ReliabilityPolicy

    rclpy.init()
    node = rclpy.create_node("check_ft_path")
    qos = QoSProfile(depth=2000, reliability=ReliabilityPolicy.BEST_EFFORT)
    truth, measured, diag = [], [], {}

    def stamp_s(msg):  # both stamps are the system clock: the driver's at publishing, the
        return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec  # publisher's at reading

    def as_array(msg):
        f, m = msg.wrench.force, msg.wrench.torque
        return (f.x, f.y, f.z, m.x, m.y, m.z)

    def on_diag(msg):
        for status in msg.status:
            if status.name.startswith("wrench_publisher"):
                diag.update({kv.key: kv.value for kv in status.values})

    node.create_subscription(WrenchStamped, "/sim/ft_wrench", lambda m: truth.append((stamp_s(m), as_array(m))), qos)
    node.create_subscription(WrenchStamped, "/ft_sensor/wrench", lambda m: measured.append((stamp_s(m), as_array(m))), qos)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    try:
        deadline = time.monotonic() + 30.0
        while not measured and time.monotonic() < deadline:  # wait for the stream
            rclpy.spin_once(node, timeout_sec=0.05)
        if not measured:
            return None
        truth.clear(), measured.clear()
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.01)
        for _ in range(200):  # the tail of both streams, and one more diagnostics message
            rclpy.spin_once(node, timeout_sec=0.01)
        return truth, measured, diag
    finally:
        node.destroy_node()
        rclpy.shutdown()


def _match(T, arrived, W, stamps):
    """Each measured wrench matched to the truth sequence by value (the values change every
    step: the payload jitters), moving forward only: (|measured − truth|, delay [steps of 1 ms]).
    The delay is the publisher's stamp (its clock when it read the record) minus the driver's
    stamp of the same step; "at most one sample of delay" = read before the driver's next step."""
    first = next(i for i, w in enumerate(W) if np.abs(T[:50] - w).max(axis=1).min() <= 1e-5)
    j, errors, delays = 0, [], []
    for w, t in zip(W[first:], stamps[first:]):
        window = T[j:j + 200]
        if not len(window):  # the truth's tail was cut before the measured one's
            break
        d = np.abs(window - w).max(axis=1)
        k = j + int(np.argmin(d))
        errors.append(d.min())
        delays.append((t - arrived[k]) / 1e-3)
        j = k + 1
    return np.array(errors), np.array(delays)


def _report(args, T, W, stamps, errors, delays, diag: dict) -> int:
    rate = (len(W) - 1) / (stamps[-1] - stamps[0])
    share = len(W) / max(len(T), 1)
    late = float(np.mean(delays > 1))
    print(f"/ft_sensor/wrench: {len(W)} messages in {stamps[-1] - stamps[0]:.2f} s = {rate:.1f} Hz; "
          f"/sim/ft_wrench: {len(T)} messages; published/steps = {share:.4f}")
    print(f"max |measured - truth| = {errors.max():.3g} (N and N.m); p99 = {np.percentile(errors, 99):.3g}")
    print(f"delay read - published [steps of 1 ms]: p50 {np.percentile(delays, 50):.2f}, "
          f"p99 {np.percentile(delays, 99):.2f}, max {delays.max():.2f}; share later than one sample {late:.4f}")
    print(f"wrench_publisher diagnostics: {diag}")
    lost = int(diag.get("lost", "0")) / max(int(diag.get("records", "1")), 1)
    ok = errors.max() <= 1e-5 and rate >= args.min_hz and share >= 0.999 and lost <= 1e-3 and late <= 1e-3
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
