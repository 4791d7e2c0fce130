"""One trial: the whole graph in lockstep on a timed scenario, recorded to a bag.

A :class:`Trial` is data (scenario actions, parameter overrides, topics to record); the
:class:`TrialRunner` turns it into processes. Timeline of :meth:`TrialRunner.run`:

1. write ``scenario.yaml`` (the driver's ``scenario_file``) and ``parameters.yaml`` (every
   override passed to bringup, for the record) into the trial's directory; pick a free UDP port
   for the simulated F/T box and the wrench publisher;
2. start ``bag_record`` and wait until it has created its subscriptions;
3. start ``bringup --mode lockstep``; the driver's start gate waits for the estimator, the
   controller *and* the recorder on ``/gen3/joint_states``, and for the wrench publisher's
   stream, which waits for the estimator and the recorder on ``/ft_sensor/wrench``; so no sample
   is published before the recorder listens; and it holds its steps while the recorder is more
   than ``RECORDER_LAG_S`` behind (``lockstep_recorder_lag_s``), so none is lost after;
   the scenario's last action is ``end``: the driver exits 0 and bringup with it;
4. wait for bringup (bounded by ``timeout_s``), then stop the recorder with SIGINT so that it
   closes the bag;
5. check from the recorded ``/diagnostics`` (always recorded) that no wall-clock timeout fired
   in any node (:mod:`~kinova_safe_compliance.experiments.exactness`): such a trial is not what
   its scenario says, so it fails (and is retried) instead of being scored; return the bag's path.

Whatever happens, both processes are stopped before :meth:`run` returns or raises.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from pathlib import Path

import yaml

from kinova_safe_compliance.errors import KinovaSafeComplianceError
from kinova_safe_compliance.experiments.exactness import lockstep_problems
from kinova_safe_compliance.experiments.processes import ManagedProcess, RosEnvironment, free_udp_port
from kinova_safe_compliance.wire.topics import TOPICS

__all__ = ["Trial", "TrialError", "TrialResult", "TrialRunner", "format_parameter"]

_RECORDER_READY = "bag_record: recording"
_LISTENERS = 2  # torque_estimator and qp_controller subscribe to /gen3/joint_states
_WRENCH_LISTENERS = 1  # torque_estimator subscribes to /ft_sensor/wrench
# The recorder may be this far behind the graph [s of simulation time]: well inside what its
# queues and the publishers' shared-memory segments hold (~130 steps, tools/fastdds.py).
RECORDER_LAG_S = 0.05


class TrialError(KinovaSafeComplianceError):
    """A trial that did not complete: a process failed, timed out, or left no bag."""


@dataclasses.dataclass(frozen=True)
class Trial:
    """What one trial runs.

    Attributes:
        name: directory name of the trial (``trial_003``, ``ki_0.5``).
        scenario: timed actions in the driver's scenario format
            (:mod:`kinova_safe_compliance.sim.schedule`); the last must be ``end``.
        parameters: node name → {parameter: value}, passed to bringup as ``-p``.
        topics: topics to record.
    """

    name: str
    scenario: tuple
    parameters: dict
    topics: tuple

    def __post_init__(self):
        if not self.scenario or self.scenario[-1].get("action") != "end":
            raise TrialError(f"trial {self.name}: the scenario must end with an 'end' action, "
                             "or the driver never stops")

    @property
    def sim_duration_s(self) -> float:
        """Simulated time of the trial [s]: the time of its ``end`` action."""
        return float(self.scenario[-1]["t"])


@dataclasses.dataclass(frozen=True)
class TrialResult:
    """A completed trial: its bag, the wall time it took [s] and how many attempts."""

    name: str
    bag: Path
    wall_time_s: float
    attempts: int


def format_parameter(value) -> str:
    """A parameter value as bringup's ``-p`` parses it (YAML), numbers of arrays as floats.

    ROS rejects a double array written with an integer in it (``[0, 0.5]``: "Sequence should be
    of same type"), so every number of a numeric list is written as a float (the experiments
    pass no integer arrays).
    """
    if isinstance(value, (list, tuple)):
        if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in value):
            return "[" + ", ".join(repr(float(x)) for x in value) + "]"
        return yaml.safe_dump(list(value), default_flow_style=True).strip()
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if not math.isfinite(value):
            raise TrialError(f"parameter value must be finite, got {value!r}")
        return repr(value)
    return str(value)


class TrialRunner:
    """Runs :class:`Trial` s one at a time on one ROS domain; see the module docstring.

    Args:
        ros: the ROS environment of the run.
        timeout_s: wall time a trial's graph may run [s] before it is stopped as failed.
        ready_timeout_s: bringup's wait for every node to join the graph [s].
        recorder_timeout_s: wait for the recorder to start and to close its bag [s].
        retries: extra attempts for a failed trial (each with new ports).
        python: interpreter of the child processes (default: this one).
        require_exact: fail a trial whose graph hit a wall-clock timeout (step 5); False leaves
            the check to the caller (:func:`~kinova_safe_compliance.experiments.exactness.lockstep_problems`).
    """

    def __init__(self, ros: RosEnvironment, timeout_s: float = 300.0, ready_timeout_s: float = 60.0,
                 recorder_timeout_s: float = 30.0, retries: int = 1, python: str | None = None,
                 require_exact: bool = True):
        self.ros, self.timeout_s, self.ready_timeout_s = ros, timeout_s, ready_timeout_s
        self.recorder_timeout_s, self.retries = recorder_timeout_s, retries
        self.python = python or sys.executable
        self.require_exact = require_exact

    def run(self, trial: Trial, directory: Path) -> TrialResult:
        """Run ``trial`` into ``directory`` (attempt k in ``directory/attempt_k`` after a failure).

        Raises:
            TrialError: if every attempt failed; the message holds each attempt's reason.
        """
        reasons, start = [], time.monotonic()
        for attempt in range(1, self.retries + 2):
            where = Path(directory) if attempt == 1 else Path(directory) / f"attempt_{attempt}"
            try:
                bag = self._attempt(trial, where)
                return TrialResult(trial.name, bag, time.monotonic() - start, attempt)
            except TrialError as error:
                reasons.append(f"attempt {attempt}: {error}")
        raise TrialError(f"trial {trial.name} failed:\n" + "\n".join(reasons))

    def _attempt(self, trial: Trial, directory: Path) -> Path:
        directory.mkdir(parents=True, exist_ok=True)
        scenario = directory / "scenario.yaml"
        scenario.write_text(yaml.safe_dump(list(trial.scenario), sort_keys=False))
        parameters = self._parameters(trial, scenario)
        (directory / "parameters.yaml").write_text(yaml.safe_dump(parameters, sort_keys=False))
        bag = directory / "bag"
        env = self.ros.variables()
        recorder = graph = None
        try:
            recorder = ManagedProcess(self._recorder_args(trial, bag), directory / "bag_record.log", env)
            if not recorder.wait_for_output(_RECORDER_READY, self.recorder_timeout_s):
                raise TrialError(f"bag_record did not start:\n{recorder.log_tail()}")
            graph = ManagedProcess(self._bringup_args(parameters), directory / "bringup.log", env)
            code = graph.wait(self.timeout_s)
            if code is None:
                raise TrialError(f"bringup still running after {self.timeout_s:g} s:\n{graph.log_tail()}")
            if code != 0:
                raise TrialError(f"bringup exited with code {code}:\n{graph.log_tail()}")
            code = recorder.stop(self.recorder_timeout_s)
            if code != 0 or not bag.is_dir():
                raise TrialError(f"bag_record exited with code {code}, bag {'present' if bag.is_dir() else 'missing'}:\n"
                                 f"{recorder.log_tail()}")
            problems = lockstep_problems(bag) if self.require_exact else []
            if problems:
                raise TrialError("lockstep not exact (a wall-clock timeout decided): " + "; ".join(problems))
            return bag
        finally:
            for proc in (graph, recorder):
                if proc is not None:
                    proc.stop()

    def _parameters(self, trial: Trial, scenario: Path) -> dict:
        port = free_udp_port()
        # The recorder is a third subscriber of /gen3/joint_states: counting it in the driver's
        # start gate means state 0 is only published once the recorder listens too.
        # Likewise of /ft_sensor/wrench: the wrench publisher's stream (and so the driver's gate,
        # which waits for it) only starts once the recorder listens there too.
        listeners = _LISTENERS + (TOPICS.gen3.joint_states in trial.topics)
        wrench_listeners = _WRENCH_LISTENERS + (TOPICS.ft_sensor.wrench in trial.topics)
        pace = RECORDER_LAG_S if TOPICS.gen3.joint_states in trial.topics else 0.0
        fixed = {"gen3_driver": {"scenario_file": str(scenario), "ft_box.port": port,
                                 "lockstep_min_subscribers": listeners, "lockstep_recorder_lag_s": pace},
                 "wrench_publisher": {"sensor_port": port, "min_subscribers": wrench_listeners}}
        merged = {node: dict(values) for node, values in trial.parameters.items()}
        for node, values in fixed.items():
            merged.setdefault(node, {}).update(values)
        return merged

    def _recorder_args(self, trial: Trial, bag: Path) -> list[str]:
        topics = [*trial.topics, *(() if TOPICS.diagnostics in trial.topics else (TOPICS.diagnostics,))]
        return [self.python, "-m", "kinova_safe_compliance.tools.bag_record", "-o", str(bag), "--topics", *topics]

    def _bringup_args(self, parameters: dict) -> list[str]:
        args = [self.python, "-m", "kinova_safe_compliance.tools.bringup", "--mode", "lockstep",
                "--ready-timeout", repr(float(self.ready_timeout_s))]
        for node, values in parameters.items():
            for name, value in values.items():
                args += ["-p", f"{node}:{name}:={format_parameter(value)}"]
        return args
