"""One trial through the in-process engine: the lockstep graph's cores in this process, no DDS.

:class:`OfflineTrialRunner` has :class:`~kinova_safe_compliance.experiments.trial.TrialRunner`'s
interface and files: it writes ``scenario.yaml`` (the driver's ``scenario_file``) and
``parameters.yaml`` (every override, for the record) into the trial's directory, runs the trial
through :class:`~kinova_safe_compliance.engine.LockstepEngine` with each node's parameters as
``bringup --mode lockstep`` would give them (``config/<node>.yaml``, the lockstep mode, the
trial's overrides parsed as bringup parses ``-p``), and leaves ``bag/`` with the trial's topics
as the graph's recorder writes them, which the experiments score unchanged. ``engine.log`` holds
the driver's lines (scenario changes, faults, the end and its state digest, which a graph run of
the same trial prints too).

Differences from a graph trial: ``/diagnostics`` is not recorded and the exactness check of
:mod:`~kinova_safe_compliance.experiments.exactness` is skipped, since no wall clock runs that
could decide anything (a step that would need one fails the trial instead, see the engine); a
run is deterministic, so a failed trial is not retried.
"""

from __future__ import annotations

import time
from pathlib import Path

import yaml

from kinova_safe_compliance.errors import KinovaSafeComplianceError
from kinova_safe_compliance.experiments.trial import Trial, TrialError, TrialResult, format_parameter
from kinova_safe_compliance.wire.topics import TOPICS

__all__ = ["OfflineTrialRunner"]


def _as_bringup_parses(parameters: dict) -> dict:
    """The overrides as bringup gets them from ``-p node:name:=value`` (YAML of format_parameter)."""
    return {node: {name: yaml.safe_load(format_parameter(value)) for name, value in values.items()}
            for node, values in parameters.items()}


class OfflineTrialRunner:
    """Runs :class:`Trial` s through the engine, one per call (in parallel across processes).

    Args:
        share_dynamics: one ``Gen3Dynamics`` for the estimator and the controller (the same bits,
            a tenth faster; see :class:`~kinova_safe_compliance.engine.LockstepEngine`).

    Attributes:
        retries: 0: a deterministic run fails again.
    """

    retries = 0

    def __init__(self, share_dynamics: bool = True):
        self.share_dynamics = share_dynamics

    def run(self, trial: Trial, directory: Path) -> TrialResult:
        """Run ``trial`` into ``directory`` (see the module docstring).

        Raises:
            TrialError: the engine refused the trial or a step failed; the message says why.
        """
        start = time.monotonic()
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        scenario = directory / "scenario.yaml"
        scenario.write_text(yaml.safe_dump(list(trial.scenario), sort_keys=False))
        overrides = {node: dict(values) for node, values in trial.parameters.items()}
        overrides.setdefault("gen3_driver", {})["scenario_file"] = str(scenario)
        (directory / "parameters.yaml").write_text(yaml.safe_dump(overrides, sort_keys=False))
        lines: list[str] = []
        try:
            bag = self._run(trial, directory / "bag", _as_bringup_parses(overrides), lines)
        except KinovaSafeComplianceError as error:
            raise TrialError(f"trial {trial.name} failed:\nattempt 1: {error}") from None
        finally:
            (directory / "engine.log").write_text("".join(f"{line}\n" for line in lines), encoding="utf-8")
        return TrialResult(trial.name, bag, time.monotonic() - start, 1)

    def _run(self, trial: Trial, bag: Path, overrides: dict, lines: list) -> Path:
        from kinova_safe_compliance.engine import LockstepEngine, Recording, lockstep_parameters  # the cores

        params = lockstep_parameters(overrides)
        recording = Recording(bag, [topic for topic in trial.topics if topic != TOPICS.diagnostics])
        try:
            engine = LockstepEngine(params, recording, log=lambda kind, text: lines.append(f"[{kind}] {text}"),
                                    share_dynamics=self.share_dynamics)
            engine.run()
            return recording.close()
        except BaseException:
            recording.abort()
            raise
