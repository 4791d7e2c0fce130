"""Command line of ``scripts/reproduce``: run one experiment, write its report, print its folder.

    python -m kinova_safe_compliance.experiments <experiment> [--trials N] [--config FILE]
                                                 [--out DIR] [--domain-id ID]

Writes ``DIR/report.md``, ``DIR/results.json``, PNG plots and ``DIR/trials/<trial>/`` (scenario,
parameters, logs, kept bags); DIR defaults to ``runs/<experiment>-<YYYYmmdd-HHMMSS>/`` under
``--runs-root`` (default ``./runs``). The last line printed on stdout is DIR. Exit code 0 when
the report was written (whatever the numbers), 1 when the run failed, 2 on bad arguments, 130
when interrupted (Ctrl-C or SIGTERM: the running trial's processes are stopped first).
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path

from kinova_safe_compliance.errors import KinovaSafeComplianceError
from kinova_safe_compliance.experiments.context import ExperimentContext
from kinova_safe_compliance.experiments.processes import RosEnvironment, default_domain_id
from kinova_safe_compliance.experiments.registry import EXPERIMENTS, load_experiment
from kinova_safe_compliance.experiments.report import write_json
from kinova_safe_compliance.experiments.settings import load_settings
from kinova_safe_compliance.experiments.trial import TrialRunner

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="reproduce", description=__doc__.split("\n\n")[0])
    parser.add_argument("experiment", choices=list(EXPERIMENTS), help="which experiment to run")
    parser.add_argument("--trials", type=int, default=None, help="number of trials (default: the settings')")
    parser.add_argument("--config", type=Path, default=None,
                        help="YAML overriding any subset of config/experiments.yaml")
    parser.add_argument("--out", type=Path, default=None, help="run directory (must not exist or be empty)")
    parser.add_argument("--runs-root", type=Path, default=Path("runs"),
                        help="parent of the default run directory (default: ./runs)")
    parser.add_argument("--domain-id", type=int, default=None,
                        help="ROS_DOMAIN_ID of every process of the run (default: the environment's "
                             "ROS_DOMAIN_ID, else a domain no participant on this host uses)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def _out_dir(args) -> Path:
    out = args.out or args.runs_root / f"{args.experiment}-{time.strftime('%Y%m%d-%H%M%S')}"
    if out.exists() and any(out.iterdir()):
        raise KinovaSafeComplianceError(f"run directory {out} exists and is not empty; choose another --out")
    out.mkdir(parents=True, exist_ok=True)
    return out


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.trials is not None and args.trials < 1:
        print(f"reproduce: --trials must be >= 1, got {args.trials}", file=sys.stderr)
        return 2
    try:
        settings, run = load_settings(args.experiment, args.config, args.trials)
        ros = RosEnvironment(default_domain_id() if args.domain_id is None else args.domain_id)
        out = _out_dir(args)
    except (KinovaSafeComplianceError, ValueError) as error:
        print(f"reproduce: {error}", file=sys.stderr)
        return 2
    runner = TrialRunner(ros, timeout_s=run["trial_timeout_s"], ready_timeout_s=run["ready_timeout_s"],
                         recorder_timeout_s=run["recorder_timeout_s"], retries=run["retries"])
    module = load_experiment(args.experiment)
    print(f"reproduce: {args.experiment} — {module.DESCRIPTION}; ROS_DOMAIN_ID={ros.domain_id}; "
          f"output in {out}", file=sys.stderr, flush=True)
    ctx = ExperimentContext(args.experiment, settings, run, out, runner, progress=not args.no_progress)
    # SIGTERM would end this process at once and orphan the trial's bringup and recorder (their own
    # sessions); as an interrupt it unwinds through TrialRunner, which stops them first.
    signal.signal(signal.SIGTERM, _interrupt)
    start = time.monotonic()
    try:
        results, report = module.run(ctx)
    except KinovaSafeComplianceError as error:
        print(f"reproduce: {args.experiment} failed: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # the trial's processes were stopped on the way out (trial.py)
        print(f"reproduce: interrupted; partial trials in {out}", file=sys.stderr)
        return 130
    results["wall_time_run_s"] = time.monotonic() - start
    write_json(out / "results.json", results)
    (out / "report.md").write_text(report, encoding="utf-8")
    print(out, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
