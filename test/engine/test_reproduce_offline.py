"""``scripts/reproduce`` on the in-process engine: trials in worker processes give the results of one
process, in trial order; the options a run cannot take are refused; SIGTERM ends the workers too."""

import argparse
import json
import os
import subprocess
import sys
import time

import pytest

from kinova_safe_compliance.experiments import cli

SMALL = """\
table1:
  settle_time_s: 0.3     # [s]
  window_s: 0.2          # [s]
  rest_window_s: 0.1     # [s]
"""


@pytest.mark.parametrize("argv, says", [
    (["table1", "--engine", "graph", "--jobs", "2"], "--jobs > 1 needs --engine offline"),
    (["table1", "--jobs", "0"], "--jobs must be >= 1, got 0"),
    (["demo", "--engine", "offline"], "demo runs on --engine graph only"),
])
def test_what_a_run_cannot_take_is_refused_before_it_starts(tmp_path, capsys, argv, says):
    out = tmp_path / "run"
    assert cli.main([*argv, "--out", str(out)]) == 2
    assert says in capsys.readouterr().err and not out.exists()


def test_jobs_default_to_the_cpus_offline_and_to_one_on_the_graph():
    assert cli._jobs(argparse.Namespace(jobs=None, engine="offline")) == os.cpu_count()
    assert cli._jobs(argparse.Namespace(jobs=None, engine="graph")) == 1
    assert cli._engine(argparse.Namespace(engine=None, experiment="table1"), cli.load_experiment("table1")) == "offline"
    assert cli._engine(argparse.Namespace(engine=None, experiment="demo"), cli.load_experiment("demo")) == "graph"


def _reproduce(spawn, tmp_path, name: str, *extra) -> dict:
    config = tmp_path / "small.yaml"
    config.write_text(SMALL)
    out = tmp_path / name
    done = spawn([sys.executable, "-m", "kinova_safe_compliance.experiments", "table1", "--trials", "3",
                  "--config", str(config), "--out", str(out), "--no-progress", *extra], stderr=subprocess.PIPE)
    stdout, stderr = done.communicate(timeout=120)
    assert done.returncode == 0, stdout + stderr
    return json.loads((out / "results.json").read_text())


@pytest.mark.integration  # starts the CLI and its workers
@pytest.mark.timeout(240)
def test_trials_in_two_workers_give_the_results_of_one_in_trial_order(tmp_path, spawn):
    parallel = _reproduce(spawn, tmp_path, "two", "--jobs", "2")
    serial = _reproduce(spawn, tmp_path, "one", "--jobs", "1")
    assert (parallel["engine"], parallel["jobs"], serial["jobs"]) == ("offline", 2, 1)
    assert [t["seed"] for t in parallel["per_trial"]] == [1, 2, 3]
    for a, b in zip(parallel["per_trial"], serial["per_trial"]):
        a.pop("wall_time_s"), b.pop("wall_time_s")
        assert a == b  # every metric to the bit (JSON keeps doubles exactly)
    assert parallel["rmse_fused"] == serial["rmse_fused"] and len(set(parallel["rmse_fused"])) == 3


@pytest.mark.integration  # starts the CLI and its workers
@pytest.mark.timeout(120)
def test_sigterm_ends_an_offline_run_and_its_workers(tmp_path, spawn):
    out = tmp_path / "run"
    proc = spawn([sys.executable, "-m", "kinova_safe_compliance.experiments", "table1", "--trials", "40",
                  "--out", str(out), "--no-progress", "--jobs", "2"])
    first = out / "trials" / "trial_000" / "engine.log"
    deadline = time.monotonic() + 60.0
    while time.monotonic() < deadline and not first.is_file():
        time.sleep(0.1)  # polled: the first trial's log appears when it ends
    assert first.is_file(), "the first trial never ended"
    proc.terminate()
    output, _ = proc.communicate(timeout=60)
    assert proc.returncode == 130 and "interrupted" in output, output
    done = [d for d in (out / "trials").iterdir() if (d / "engine.log").is_file()]
    assert 1 <= len(done) < 40  # the trials not started were cancelled
    # (the session's process check fails this test if a worker is left running)
