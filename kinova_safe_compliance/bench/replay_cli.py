"""Speed of ``bag_replay offline`` (issue 7: a 10 s bag at least 10x faster than real time).

Runs what the command runs (mode probe, the estimator pipeline over the bag, writing the output
bag) in this process, ``--repeat`` times, on ``--bag`` or on a 10 s lockstep-stamped bag made
first (:func:`kinova_safe_compliance.bench.replay_realtime_factor`), and prints the bag seconds
per wall second of the replay, the same on CPU time, and of the whole command, with their
ranges; the machine is shared, so the load is printed too.

Usage: scripts/bench_replay [--bag BAG] [--seconds S] [--repeat R] [--json FILE]
"""

import argparse
import json
import os
from pathlib import Path

from kinova_safe_compliance.bench.replay import replay_realtime_factor

__all__ = ["main"]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="bench_replay", description=__doc__.splitlines()[0])
    parser.add_argument("--bag", type=Path, help="a bag with /gen3/joint_states (default: a synthetic one)")
    parser.add_argument("--seconds", type=float, default=10.0, help="duration of the synthetic bag [s]")
    parser.add_argument("--repeat", type=int, default=3, help="runs")
    parser.add_argument("--json", type=Path, help="also write the figures to this file")
    args = parser.parse_args(argv)
    load = os.getloadavg()[0]
    result = replay_realtime_factor(args.bag, args.repeat, args.seconds)
    print(f"bag_replay offline of a {result['bag_s']:g} s bag, {args.repeat} runs (load average {load:.2f}):")
    for key, label in (("replay_factor", "read + probe + replay (wall)"), ("cpu_factor", "the same on CPU time"),
                       ("end_to_end_factor", "whole command (with writing the bag)")):
        r = result[key]
        print(f"  {label:38s} {r['median']:5.1f}x real time (range {r['min']:.1f}-{r['max']:.1f})")
    if args.json:
        args.json.write_text(json.dumps({"load_average": load, **result}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
