"""Test helper (run as a script): write a bag at 1 kHz of real time, then SIGKILL this process.

Usage: write_until_killed.py BAG SECONDS [--compress]. Writes, every 1 ms (absolute deadlines), a
joint state and a wrench stamped k ms for sample k, each with the CLOCK_MONOTONIC time of its
write as its bag timestamp, through :class:`~kinova_safe_compliance.bags.BagWriter` with its
default flush interval. After SECONDS it prints ``killing <samples> <monotonic ns of the last
write>`` and kills itself with SIGKILL: no close, no ``finally``, no interpreter exit.
"""

import os
import signal
import sys
import time

import numpy as np
from rosbags.typesys import Stores, get_typestore

from kinova_safe_compliance.bags import BagWriter

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def joint_state(k: int) -> bytes:
    t = TYPESTORE.types
    msg = t["sensor_msgs/msg/JointState"](
        header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=k // 1000,
                                                                              nanosec=(k % 1000) * 1_000_000),
                                        frame_id=""),
        name=[f"joint_{i}" for i in range(1, 8)], position=np.full(7, 0.001 * k), velocity=np.zeros(7),
        effort=np.ones(7))
    return bytes(TYPESTORE.serialize_cdr(msg, "sensor_msgs/msg/JointState"))


def wrench(k: int) -> bytes:
    t = TYPESTORE.types
    v3 = t["geometry_msgs/msg/Vector3"]
    msg = t["geometry_msgs/msg/WrenchStamped"](
        header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=k // 1000,
                                                                              nanosec=(k % 1000) * 1_000_000),
                                        frame_id="ft_frame"),
        wrench=t["geometry_msgs/msg/Wrench"](force=v3(x=float(k), y=0.0, z=0.0), torque=v3(x=0.0, y=0.0, z=0.0)))
    return bytes(TYPESTORE.serialize_cdr(msg, "geometry_msgs/msg/WrenchStamped"))


def main() -> None:
    bag, seconds = sys.argv[1], float(sys.argv[2])
    writer = BagWriter(bag, compress="--compress" in sys.argv[3:])
    writer.add_topic("/gen3/joint_states", "sensor_msgs/msg/JointState")
    writer.add_topic("/ft_sensor/wrench", "geometry_msgs/msg/WrenchStamped")
    samples = int(seconds * 1000)
    js, ws = [joint_state(k) for k in range(samples)], [wrench(k) for k in range(samples)]
    print(f"writing {writer.staged}", flush=True)
    start = time.monotonic()
    last = 0
    for k in range(samples):
        while (wait := start + k * 1e-3 - time.monotonic()) > 0:
            time.sleep(wait)
        writer.write("/gen3/joint_states", time.monotonic_ns(), js[k])
        last = time.monotonic_ns()
        writer.write("/ft_sensor/wrench", last, ws[k])
    print(f"killing {samples} {last}", flush=True)
    os.kill(os.getpid(), signal.SIGKILL)


if __name__ == "__main__":
    main()
