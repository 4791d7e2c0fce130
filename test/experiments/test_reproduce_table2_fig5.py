"""End to end: ``python -m kinova_safe_compliance.experiments table2`` and ``fig5`` on short settings.

On the default engine (offline: the graph's cores in one process, which
test/engine/test_engine_vs_graph.py holds to the graph bit for bit), as in test_reproduce_table1.py:
each test checks the run folder (report, results.json, PNG, kept bags) and that no process of its
ROS domain (one of its own: ``private_domain_id``) outlives the run. fig5's short run keeps the
protocol's elbow push, so it also checks the issue's null-space-compliance acceptance through the
whole loop, reality gap on.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from ..conftest import private_domain_id, processes_of_domain

TABLE2 = """\
table2:
  torque_mode_s: 0.5     # [s] r has settled to e^-5
  weight_s: 0.7          # [s]
  window_s: 0.5          # [s] the wrist peaks ~0.3 s after the catch
  check_trials: 0        # [-]
run:
  trial_timeout_s: 60.0  # [s]
  retries: 0             # [-] a failure must show
"""
FIG5 = """\
fig5:
  torque_mode_s: 0.5          # [s]
  elbow_push_s: 0.6           # [s]
  elbow_push_duration_s: 1.5  # [s] enough for > 0.1 rad in the null space
  settle_s: 0.3               # [s]
  end_s: 2.4                  # [s] the tool push (4.5 s) is left out
run:
  trial_timeout_s: 90.0       # [s]
  retries: 0                  # [-]
"""


def _reproduce(spawn, tmp_path, experiment: str, config: str, budget_s: float, *extra) -> Path:
    settings = tmp_path / "small.yaml"
    settings.write_text(config)
    out, domain = tmp_path / "run", private_domain_id()
    done = spawn([sys.executable, "-m", "kinova_safe_compliance.experiments", experiment, *extra,
                  "--config", str(settings), "--out", str(out), "--domain-id", str(domain), "--no-progress"],
                 stderr=subprocess.PIPE)
    stdout, stderr = done.communicate(timeout=budget_s)
    assert done.returncode == 0, stdout + stderr
    assert stdout.strip().splitlines()[-1] == str(out)
    assert processes_of_domain(domain) == []
    return out


def _png(path: Path) -> bool:
    return path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
@pytest.mark.timeout(150)
def test_table2_one_draw_per_row_writes_a_complete_report(tmp_path, spawn):
    out = _reproduce(spawn, tmp_path, "table2", TABLE2, 120.0, "--trials", "1")
    results = json.loads((out / "results.json").read_text())
    assert results["failed"] == []
    (with_,), (without,) = results["with"]["overrun_pct"], results["without"]["overrun_pct"]
    assert with_ <= 0.0 < without  # the weight overruns the limit only without τ̂e
    assert results["driven_joint"] == 6 and results["settings"]["trials"] == 1
    assert set(results["acceptance"]) >= {"with_every_trial_at_or_below_limit", "without_avg_above_20_pct"}
    report = (out / "report.md").read_text()
    assert "| with (ours) |" in report and "| without (ours) |" in report and "+46.2 %" in report
    assert _png(out / results["figure"]) and f"]({results['figure']})" in report
    for row in ("with", "without"):  # draw 0 is the example: both bags kept
        assert (out / "trials" / f"{row}_000" / "bag" / "metadata.yaml").is_file()


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_fig5_three_setups_write_a_report_and_meet_the_null_space_acceptance(tmp_path, spawn):
    out = _reproduce(spawn, tmp_path, "fig5", FIG5, 210.0)
    results = json.loads((out / "results.json").read_text())
    assert results["failed"] == [] and [p["name"] for p in results["pushes"]] == ["elbow"]
    elbow = {name: s["pushes"]["elbow"] for name, s in results["setups"].items()}
    assert elbow["stiff"]["tool_displacement_m"] < 0.005 and elbow["stiff"]["joint_displacement_rad"] < 0.02
    assert elbow["null_space"]["tool_displacement_m"] < 0.005 and elbow["null_space"]["joint_displacement_rad"] > 0.1
    assert elbow["full"]["tool_displacement_m"] > 0.005
    assert results["acceptance"]["all"] is True
    report = (out / "report.md").read_text()
    assert "Null-space compliance: the elbow push" in report and "## Elbow push" in report
    assert _png(out / results["figure"]) and f"]({results['figure']})" in report
    assert sorted(p.name for p in (out / "trials").iterdir()) == ["full", "null_space", "stiff"]
