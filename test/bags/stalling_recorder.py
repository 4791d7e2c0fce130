"""Test helper (run as a script): ``bag_record`` that stalls once, as a recorder starved of CPU.

Usage: stalling_recorder.py AT_S SLEEP_S [bag_record's arguments]. Once the newest joint state it
has written is stamped AT_S or later, the recorder sleeps SLEEP_S of wall time between two takes
(outside every shared-memory port lock, which a SIGSTOP may land inside), takes what came
meanwhile, prints ``stalled <that stamp, ns> <the newest stamp after the stall, ns>`` and records
on. Fast DDS's own threads go on receiving during the sleep, so the second stamp is how far the
graph ran while the recorder's loop stood.
"""

import sys
import time

from kinova_safe_compliance.tools import bag_record


def main() -> int:
    at_ns, sleep_s = round(float(sys.argv[1]) * 1e9), float(sys.argv[2])
    take = bag_record.BagRecorder.take
    stalled: list[int] = []

    def stalling_take(self, timeout_s: float) -> int:
        count = take(self, timeout_s)
        newest = self.progress.newest_ns
        if not stalled and newest is not None and newest >= at_ns:
            stalled.append(newest)
            time.sleep(sleep_s)
            count += take(self, 0.0)
            print(f"stalled {newest} {self.progress.newest_ns}", flush=True)
        return count

    bag_record.BagRecorder.take = stalling_take
    return bag_record.main(sys.argv[3:])


if __name__ == "__main__":
    raise SystemExit(main())
