"""table2 without ROS: the overrun score, the row statistics, the paired plan, scoring a record."""

import math

import numpy as np
import pytest

from kinova_safe_compliance.dynamics import Gen3Dynamics
from kinova_safe_compliance.experiments import table2
from kinova_safe_compliance.experiments.analysis import AnalysisError
from kinova_safe_compliance.experiments.motion import MotionRecord
from kinova_safe_compliance.experiments.settings import load_settings

SETTINGS, _ = load_settings("table2")


def test_overrun_is_the_peak_speed_over_the_limit_in_percent():
    assert table2.overrun_pct([0.0, -0.5, 1.1, -1.2], 1.0) == pytest.approx(20.0)  # |−1.2| counts
    assert table2.overrun_pct(np.array([0.3, -0.9, 0.85]), 1.0) == pytest.approx(-10.0)
    assert table2.overrun_pct([0.977], 0.977) == pytest.approx(0.0)
    for speeds, limit in (([], 1.0), ([0.1, math.nan], 1.0), ([0.1], 0.0)):
        with pytest.raises(AnalysisError, match="overrun needs finite speeds and a limit > 0"):
            table2.overrun_pct(speeds, limit)


def test_a_rows_statistics_count_the_trials_above_the_limit():
    s = table2.row_summary([-5.0, -2.0, 3.0])
    assert (s["avg"], s["max"], s["min"], s["n"], s["above_limit"]) == (pytest.approx(-4.0 / 3.0), 3.0, -5.0, 3, 1)
    assert table2.row_summary([-0.0, -1.0])["above_limit"] == 0  # at the limit is not above it


def test_both_rows_of_a_draw_share_q0_seed_and_mass_and_differ_only_in_the_external_torque():
    with_, without = (table2.plan_trial(SETTINGS, row, 3, 100.0, row) for row in ("with", "without"))
    assert with_.scenario == without.scenario
    assert with_.parameters["gen3_driver"] == without.parameters["gen3_driver"]
    assert with_.parameters["gen3_driver"]["seed"] == SETTINGS["seed"] + 3
    assert with_.parameters["qp_controller"]["use_external_torque"] is True
    assert without.parameters["qp_controller"]["use_external_torque"] is False
    for trial in (with_, without):
        assert trial.parameters["qp_controller"]["constraints.velocity_limit.gain"] == 100.0
        assert trial.parameters["qp_controller"]["tasks.ee_pose.gamma"] == 1.0  # compliant mode
    d = table2.draw(SETTINGS, 3)
    assert abs(d["mass"] - SETTINGS["weight_mass"]) <= SETTINGS["weight_mass_spread"]
    assert np.abs(np.subtract(d["initial_position"], SETTINGS["initial_position"])).max() <= 0.1
    weight = [a for a in with_.scenario if a["action"] == "attach_payload"]
    assert weight == [{"t": SETTINGS["weight_s"], "action": "attach_payload", "mass": d["mass"]}]
    assert with_.sim_duration_s == pytest.approx(SETTINGS["weight_s"] + SETTINGS["window_s"] + 0.01)


def test_the_plan_pairs_rows_then_repeats_the_first_draws_at_one_over_tc():
    plan = table2._plan({**SETTINGS, "trials": 3, "check_trials": 2})
    assert [name for *_, trial in plan for name in [trial.name]] == [
        "with_000", "without_000", "with_001", "without_001", "with_002", "without_002",
        "with_1_over_Tc_000", "without_1_over_Tc_000", "with_1_over_Tc_001", "without_1_over_Tc_001"]
    assert {gain for row, _, gain, _ in plan if "Tc" in row} == {0.0}
    assert table2.effective_gain(0.0) == pytest.approx(1000.0) and table2.effective_gain(100.0) == 100.0


def test_score_record_scores_the_driven_joint_inside_the_window_only():
    t = np.arange(0, 2500) * 1e-3
    q = np.tile(SETTINGS["initial_position"], (len(t), 1))
    v = np.zeros((len(t), 7))
    limit = table2.motion.qp_velocity_limit(SETTINGS["controller"])
    v[1000, 5] = 5.0  # before the catch at 1.5 s: not scored
    v[1800, 5] = -1.1 * limit[5]  # the peak: +10 %
    v[1900, 3] = 0.5 * limit[3]
    record = MotionRecord(t=t, q=q, v=v, tau_e=np.zeros((len(t), 7)), tau_hat=np.full((len(t), 7), np.nan),
                          ee_wrench=np.zeros((len(t), 6)), estimator_missing=len(t))
    metrics, series = table2.score_record(record, SETTINGS, limit, 100.0, Gen3Dynamics())
    assert metrics["overrun_pct"] == pytest.approx(10.0)
    assert metrics["peak_time_after_catch_s"] == pytest.approx(0.3)
    assert metrics["largest_ratio_joint"] == 6 and metrics["estimate_error_at_peak_nm"] is None
    assert metrics["uncompensated_acceleration_rad_s2"] == 0.0 and metrics["tool_drop_m"] == 0.0
    assert series["t"][0] == pytest.approx(-0.1) and series["ratio"].max() == pytest.approx(1.1)


def test_acceptance_needs_every_with_trial_at_or_below_and_the_without_average_above_20():
    rows = {"with": {"summary": table2.row_summary([-3.0, 0.0])}, "without": {"summary": table2.row_summary([25.0, 16.0])}}
    acc = table2._acceptance(rows)
    assert acc["with_every_trial_at_or_below_limit"] and acc["without_avg_above_20_pct"]
    rows["with"]["summary"] = table2.row_summary([-3.0, 0.2])
    rows["without"]["summary"] = table2.row_summary([21.0, 18.0])
    acc = table2._acceptance(rows)
    assert not acc["with_every_trial_at_or_below_limit"] and not acc["without_avg_above_20_pct"]
