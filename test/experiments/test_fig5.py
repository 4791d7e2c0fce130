"""fig5 without ROS: the set-ups' trials, which pushes are scored, scoring a record, the acceptance."""

import numpy as np
import pytest

from kinova_safe_compliance.dynamics import Gen3Dynamics
from kinova_safe_compliance.experiments import fig5
from kinova_safe_compliance.experiments.motion import MotionRecord
from kinova_safe_compliance.experiments.settings import load_settings

SETTINGS, _ = load_settings("fig5")


def test_each_setup_sets_its_gammas_and_full_compliance_runs_without_the_weight():
    trials = {s.name: fig5.plan_trial(SETTINGS, s) for s in fig5.SETUPS}
    gammas = {name: (t.parameters["qp_controller"]["tasks.ee_pose.gamma"],
                     t.parameters["qp_controller"]["tasks.posture.gamma"]) for name, t in trials.items()}
    assert gammas == {"stiff": (0.0, 0.0), "null_space": (0.0, 1.0), "full": (1.0, 1.0)}
    actions = {name: [a["action"] for a in t.scenario] for name, t in trials.items()}
    assert "attach_payload" in actions["stiff"] and "attach_payload" in actions["null_space"]
    assert "attach_payload" not in actions["full"]
    assert trials["stiff"].scenario[1:] == tuple(a for a in trials["null_space"].scenario[1:])  # same pushes
    pushes = [a for a in trials["full"].scenario if a["action"] == "apply_wrench"]
    assert [(p["body"], p["t"]) for p in pushes] == [("forearm_link", 1.5), ("tool", 4.5)]


def test_a_push_whose_window_outlasts_the_run_is_left_out():
    assert [p.name for p in fig5.pushes(SETTINGS)] == ["elbow", "tool"]
    short = {**SETTINGS, "end_s": 4.0}  # the elbow window ends at 1.5 + 2.0 + 0.5 s
    assert [p.name for p in fig5.pushes(short)] == ["elbow"]
    assert fig5.pushes({**SETTINGS, "end_s": 3.9}) == []


def test_score_record_measures_speeds_and_displacements_per_push():
    t = np.arange(0, 6000) * 1e-3
    q = np.tile(SETTINGS["initial_position"], (len(t), 1))
    v = np.zeros((len(t), 7))
    turning = (t >= 1.5) & (t < 2.5)  # joint 1 turns 0.2 rad at 0.2 rad/s during the elbow push
    v[turning, 0] = 0.2
    q[:, 0] += np.cumsum(v[:, 0]) * 1e-3
    record = MotionRecord(t=t, q=q, v=v, tau_e=np.zeros((len(t), 7)), tau_hat=np.zeros((len(t), 7)),
                          ee_wrench=np.zeros((len(t), 6)), estimator_missing=0)
    metrics, series = fig5.score_record(record, SETTINGS, Gen3Dynamics())
    elbow, tool = metrics["pushes"]["elbow"], metrics["pushes"]["tool"]
    assert elbow["joint_displacement_rad"] == pytest.approx(0.2, abs=1e-3)
    assert elbow["joint_speed_norm_rad_s"] == {"mean": pytest.approx(0.2 * 1.0 / 2.5), "max": pytest.approx(0.2)}
    # The tool turns about the base's z axis at its radius r: chord 2 r sin(0.1), speed 0.2 r.
    radius = elbow["linear_speed_m_s"]["max"] / 0.2
    assert elbow["tool_displacement_m"] == pytest.approx(2 * radius * np.sin(0.1), rel=1e-2)
    assert elbow["angular_speed_rad_s"]["max"] == pytest.approx(0.2)
    assert tool["tool_displacement_m"] == 0.0 and tool["joint_displacement_rad"] == 0.0
    assert metrics["tool_drift_before_pushes_m"] == 0.0 and len(series["lin"]) == len(t)


def _elbow(tool_mm, joint_rad, along_mm=None):
    along = tool_mm if along_mm is None else along_mm
    return {"pushes": {"elbow": {"tool_displacement_m": tool_mm / 1000, "joint_displacement_rad": joint_rad,
                                 "tool_displacement_along_push_m": along / 1000}}}


def test_acceptance_is_the_issues_null_space_compliance_criteria():
    ok = {"stiff": _elbow(2.0, 0.01), "null_space": _elbow(4.0, 0.13), "full": _elbow(6.0, 0.15)}
    assert fig5.acceptance(ok, SETTINGS) == {"checked": True, "stiff": True, "null_space": True,
                                             "full_tool_follows": True, "all": True}
    for name, bad in (("stiff", _elbow(2.0, 0.03)), ("null_space", _elbow(5.5, 0.13)),
                      ("null_space", _elbow(4.0, 0.09)), ("full", _elbow(6.0, 0.15, along_mm=-1.0))):
        result = fig5.acceptance({**ok, name: bad}, SETTINGS)
        assert result[name if name != "full" else "full_tool_follows"] is False and result["all"] is False
    assert fig5.acceptance({**ok, "full": None}, SETTINGS) == {"checked": False}
