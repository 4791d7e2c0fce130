"""What an experiment gets to run with, and the loop over its trials (progress bar, failures).

An experiment module (``table1``, ``fig2``, ``table2``, ``fig5``) exposes
``run(ctx: ExperimentContext) -> (results: dict, report: str)``: it plans :class:`Trial` s, runs
them through :meth:`ExperimentContext.run_trials` with a function that scores one bag, writes
its PNGs into ``ctx.out`` and returns what goes into ``results.json`` and ``report.md``.

With ``jobs > 1`` the trials run in that many worker processes (``spawn``: each imports what it
needs; offline trials import no rclpy), each trial run and scored in one worker, so the scoring
function and the runner must be picklable (a module-level function, ``functools.partial`` of one).
Outcomes come back in trial order whatever the order they finished in.
"""

from __future__ import annotations

import concurrent.futures
import contextlib
import dataclasses
import multiprocessing
import shutil
import signal
import time
import traceback
from pathlib import Path
from typing import Callable, Iterator

from tqdm import tqdm

from kinova_safe_compliance.errors import KinovaSafeComplianceError
from kinova_safe_compliance.experiments.trial import Trial, TrialError, TrialRunner

__all__ = ["ExperimentContext", "TrialOutcome", "node_parameters", "run_trial"]

_KEEP = ("all", "example", "none")


@dataclasses.dataclass(frozen=True)
class TrialOutcome:
    """One trial after running and scoring: ``metrics`` is None and ``error`` says why on failure;
    ``series`` is what the scoring function returned besides the metrics (plotted data, or None)."""

    index: int
    name: str
    metrics: dict | None
    wall_time_s: float
    attempts: int
    error: str | None = None
    series: object = None

    @property
    def ok(self) -> bool:
        return self.metrics is not None


@dataclasses.dataclass
class ExperimentContext:
    """Settings, output directory and trial runner of one experiment run.

    Attributes:
        name: the experiment (``table1``).
        settings: its section of the merged settings.
        run: the ``run`` section (timeouts, retries, keep_bags).
        out: the run directory (report.md, results.json, PNGs, trials/).
        runner: runs one trial (``TrialRunner``: the graph's processes; ``OfflineTrialRunner``).
        progress: show a tqdm bar over trials (stderr).
        jobs: trials run at once, each in a worker process (1: one after the other, in this one).
    """

    name: str
    settings: dict
    run: dict
    out: Path
    runner: TrialRunner
    progress: bool = True
    jobs: int = 1

    def trial_dir(self, name: str) -> Path:
        return self.out / "trials" / name

    def run_trials(self, trials: list[Trial], score: Callable, keep: set[int] = frozenset()) -> list[TrialOutcome]:
        """Run and score every trial, one tqdm step each (one bar, whatever ``jobs``); failures are
        kept, not raised; the outcomes in trial order.

        Args:
            trials: what to run.
            score: bag path, trial index → (metrics dict, series or None) (may raise; the trial then
                fails); picklable when ``jobs > 1`` (module docstring).
            keep: indices whose bag is kept with ``keep_bags: example``.
        """
        policy = self.run.get("keep_bags", "example")
        if policy not in _KEEP:
            raise KinovaSafeComplianceError(f"run.keep_bags must be one of {', '.join(_KEEP)}, got {policy!r}")
        tasks = [(self.runner, index, trial, self.trial_dir(trial.name), score,
                  policy == "all" or (policy == "example" and index in keep)) for index, trial in enumerate(trials)]
        outcomes: list[TrialOutcome | None] = [None] * len(trials)
        with tqdm(total=len(trials), desc=self.name, unit="trial", disable=not self.progress,
                  dynamic_ncols=True) as bar, contextlib.closing(self._outcomes(tasks)) as done:
            for outcome in done:
                outcomes[outcome.index] = outcome
                failed = sum(o is not None and not o.ok for o in outcomes)
                bar.update(1)
                bar.set_postfix_str(f"{outcome.wall_time_s:.0f} s/trial" + (f", {failed} failed" if failed else ""))
        return outcomes

    def _outcomes(self, tasks: list[tuple]) -> Iterator[TrialOutcome]:
        """Each task's outcome as it is done: here one by one, or from ``jobs`` worker processes.

        On an interrupt the trials not started are cancelled and the running ones end first (an
        offline trial takes seconds; the workers ignore SIGINT, so that this process decides).
        """
        jobs = min(self.jobs, len(tasks))
        if jobs <= 1:
            yield from (run_trial(*task) for task in tasks)
            return
        pool = concurrent.futures.ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn"),
                                                      initializer=_ignore_interrupts)
        try:
            futures = [pool.submit(run_trial, *task) for task in tasks]
            for future in concurrent.futures.as_completed(futures):
                yield future.result()
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


def _ignore_interrupts() -> None:
    """A worker's start: Ctrl-C reaches the whole process group, but the parent decides."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_trial(runner, index: int, trial: Trial, directory: Path, score: Callable, keep_bag: bool) -> TrialOutcome:
    """Run one trial and score its bag (here or in a worker process); a failure is its outcome."""
    start = time.monotonic()
    try:
        result = runner.run(trial, directory)
    except TrialError as error:
        return TrialOutcome(index, trial.name, None, time.monotonic() - start, runner.retries + 1, str(error))
    try:
        metrics, series = score(result.bag, index)
        error = None
    except Exception as exc:  # a scoring bug must not lose the other trials; say what it was
        metrics, series, error = None, None, f"scoring failed: {type(exc).__name__}: {exc}\n{traceback.format_exc()}"
    if not keep_bag and metrics is not None:
        shutil.rmtree(result.bag, ignore_errors=True)
    return TrialOutcome(index, trial.name, metrics, result.wall_time_s, result.attempts, error, series)


def node_parameters(settings: dict, driver: dict | None = None, estimator: dict | None = None,
                    controller: dict | None = None) -> dict:
    """Per-node overrides: the experiment's free sections, then the trial's own values on top."""
    out = {"gen3_driver": dict(settings.get("driver") or {}),
           "torque_estimator": dict(settings.get("estimator") or {}),
           "qp_controller": dict(settings.get("controller") or {})}
    for node, values in (("gen3_driver", driver), ("torque_estimator", estimator), ("qp_controller", controller)):
        out[node].update(values or {})
    return {node: values for node, values in out.items() if values}
