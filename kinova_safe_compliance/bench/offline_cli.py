"""Offline realtime factor: simulation, estimator and controller stepped in one process, no DDS.

Issue 8's ``offline_realtime_factor`` (target ≥ 20), measured by
:func:`kinova_safe_compliance.bench.offline_realtime_factor` on the in-process lockstep engine
that ``scripts/reproduce`` runs (what runs in a step: that module's docstring). Printed per run: the factor on the wall clock, the same on the steps' thread CPU
time (what the loop would reach with a core to itself: on a loaded machine the wall clock also
counts the time other processes held the CPU), and per component the time per step [µs]
(median / p99 / mean, wall clock; and the thread CPU time of the whole step), plus QP fallbacks
and Kortex faults. With ``--repeat R`` the run is repeated R times and medians over the runs are
printed too; the machine is shared, so note its load (printed) and repeat.

``--solver daqp`` runs the controller on QPSolver's DAQP back-end instead of OSQP;
``--separate-dynamics`` gives estimator and controller one Gen3Dynamics each, as two nodes have.

Usage: scripts/bench_offline [--seconds S] [--repeat R] [--solver osqp|daqp] [--separate-dynamics]
                             [--json FILE]
"""

import argparse
import json
import os
from pathlib import Path

import numpy as np

from kinova_safe_compliance.bench.offline import COMPONENTS, offline_realtime_factor

__all__ = ["main"]

LABELS = {"sim": "driver step + F/T record", "estimator": "estimator pipeline",
          "controller": "controller (QP + dynamics)", "cpu": "whole step, thread CPU"}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="bench_offline", description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="simulated time per run [s]")
    parser.add_argument("--repeat", type=int, default=1, help="runs (median over them)")
    parser.add_argument("--solver", choices=("osqp", "daqp"), default="osqp",
                        help="the controller's QPSolver back-end (default: osqp, the shipped one)")
    parser.add_argument("--separate-dynamics", action="store_true",
                        help="one Gen3Dynamics for the estimator and one for the controller")
    parser.add_argument("--json", type=Path, help="also write the figures to this file")
    args = parser.parse_args(argv)
    runs = []
    for r in range(args.repeat):
        res = offline_realtime_factor(args.seconds, args.solver, not args.separate_dynamics)
        runs.append(res)
        s = res["step_us"]
        print(f"run {r + 1}/{args.repeat} (QPSolver {args.solver}, "
              f"{'shared' if res['share_dynamics'] else 'separate'} dynamics): {res['seconds']:g} s simulated "
              f"in {res['wall_s']:.2f} s wall → offline_realtime_factor {res['offline_realtime_factor']:.1f} "
              f"(load average {res['load_average']:.2f}); from the steps' thread CPU time alone: "
              f"{res['cpu_time_factor']:.1f}")
        for key in COMPONENTS + ("cpu",):
            print(f"  {LABELS[key]:28s} median {s[key]['median']:6.1f}  p99 {s[key]['p99']:7.1f}  "
                  f"mean {s[key]['mean']:6.1f} µs")
        print(f"  QP fallbacks {res['fallbacks']}, Kortex faults {res['faults']} (arm {res['arm_state']})")
    summary = {
        "offline_realtime_factor": float(np.median([r["offline_realtime_factor"] for r in runs])),
        "cpu_time_factor": float(np.median([r["cpu_time_factor"] for r in runs])),
        "step_us": {key: {q: float(np.median([r["step_us"][key][q] for r in runs]))
                          for q in ("median", "p99", "mean")} for key in COMPONENTS + ("cpu",)}}
    if args.repeat > 1:
        factors = [r["offline_realtime_factor"] for r in runs]
        print(f"median over {args.repeat} runs: offline_realtime_factor {summary['offline_realtime_factor']:.1f} "
              f"(range {min(factors):.1f}-{max(factors):.1f}; CPU-time factor {summary['cpu_time_factor']:.1f}); "
              "median µs per step: " + ", ".join(f"{k} {summary['step_us'][k]['median']:.1f}" for k in COMPONENTS))
    factor = summary["offline_realtime_factor"]
    print(f"offline_realtime_factor {factor:.1f} — {'meets' if factor >= 20 else 'MISSES'} issue 8 (≥ 20)")
    if args.json:
        args.json.write_text(json.dumps({"cpus": os.cpu_count(), "solver": args.solver, "runs": runs,
                                         "summary": summary}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
