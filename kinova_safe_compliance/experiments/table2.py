"""``table2``: the paper's Table II / Fig. 4 in simulation — velocity-limit overrun with and without τ̂e.

Protocol of one trial (paper §IV-B; simulation seconds; settings in ``config/experiments.yaml``):

* t = 0: torque offsets calibrated (Kinova's candle-pose "Set Offset"); the arm holds q0 in
  Kortex position mode; the residual r and the fusion settle (K_I = 10).
* t = t_s: ``start_torque_mode``; the QP controller in compliant mode (γ = 1 on the pose and the
  posture task) holds the unloaded arm still.
* t = t_w: a weight of mass m is caught by the tool (``attach_payload``: a point mass at the tool,
  at rest, as a weight hanging from the F/T sensor is once its string goes taut). Nothing
  compensates it but τ̂e: with τ̂e in the QP the velocity limit (12) acts on the real q̈ = q̈ʳ;
  without it (``use_external_torque`` false) q̈ = q̈ʳ + M⁻¹τe and the constraint, on q̈ʳ, only
  bounds the velocity excess at (M⁻¹τe)_j / λ_v.
* t = t_w + ``window_s``: ``end``.

The driven joint is joint 6, the wrist: at q0 the tool points 38° above the horizontal in front of
joint 6's horizontal axis, so the weight's torque there, through the controller's own model,
gives (M⁻¹τe)_6 ≈ −41 rad/s² per kg, four times any other joint's acceleration relative to its
limit; the wrist's small inertia makes it the joint that reaches its limit.

Rows: ``with`` (use_external_torque true) and ``without`` (false); trial i of both rows shares
q0 (nominal + U(±spread) per joint), the driver's seed (noise, bias, model error) and m, all
drawn from seed + i. Both rows run with the same λ_v (``velocity_limit_gain``); the first
``check_trials`` draws are repeated at λ_v = 1/T_c, the qp_controller default (see the report's
"Why λ_v").

Score, per trial, over W = [t_w, t_w + window_s): overrun = (max_W |q̇_j| / q̇⁺_j − 1) · 100 %
of the driven joint j, q̇⁺_j = fraction · v_max,j the QP's limit (eq. (12)).
"""

from __future__ import annotations

import datetime
import functools

import numpy as np

from kinova_safe_compliance.experiments import analysis, motion
from kinova_safe_compliance.experiments.context import ExperimentContext, node_parameters
from kinova_safe_compliance.experiments.signals import frame_positions
from kinova_safe_compliance.experiments.table1 import calibration
from kinova_safe_compliance.experiments.trial import Trial

__all__ = ["DESCRIPTION", "PAPER", "draw", "overrun_pct", "plan_trial", "row_summary", "run", "score_record",
           "score_trial"]

DESCRIPTION = "Table II / Fig. 4: overrun of the QP velocity limit after a weight is caught, with and without tau_hat_e"
#: The paper's Table II [%] and the issue's acceptance.
PAPER = {"with": {"avg": -7.3, "max": -4.1}, "without": {"avg": 46.2, "max": 49.7}}
ACCEPTANCE = {"with_max_pct": 0.0, "without_avg_pct": 20.0}
ROWS = {"with": True, "without": False}  # row → use_external_torque
_END_MARGIN_S = 0.01
_PLOT_BEFORE_S = 0.1  # [s] of the plotted series before the catch


def overrun_pct(speed, limit: float) -> float:
    """(max |q̇_j| / q̇⁺_j − 1) · 100 [%] of one joint's velocity samples [rad/s].

    Raises:
        AnalysisError: on no sample, a non-finite one, or a limit that is not > 0.
    """
    speed = np.asarray(speed, dtype=float).ravel()
    if speed.size == 0 or not np.all(np.isfinite(speed)) or not (np.isfinite(limit) and limit > 0.0):
        raise analysis.AnalysisError(f"overrun needs finite speeds and a limit > 0; got {speed.size} "
                                     f"samples, limit {limit!r}")
    return float((np.abs(speed).max() / limit - 1.0) * 100.0)


def row_summary(overruns) -> dict:
    """Table II statistics of one row: min/max/avg/std [%] and how many trials passed the limit."""
    out = analysis.summary(overruns)
    out["above_limit"] = int(np.sum(np.asarray(overruns, dtype=float) > 0.0))
    return out


def draw(settings: dict, index: int) -> dict:
    """q0 [rad], weight mass [kg] and driver seed of draw ``index`` (shared by both rows)."""
    rng = np.random.default_rng(settings["seed"] + index)
    spread, mass_spread = float(settings["initial_position_spread"]), float(settings["weight_mass_spread"])
    q0 = np.asarray(settings["initial_position"], dtype=float) + rng.uniform(-spread, spread, 7)
    mass = float(settings["weight_mass"]) + float(rng.uniform(-mass_spread, mass_spread))
    return {"initial_position": [float(x) for x in q0], "mass": mass, "seed": int(settings["seed"]) + index}


def plan_trial(settings: dict, row: str, index: int, gain: float, name: str) -> Trial:
    """Trial of draw ``index`` in ``row`` with λ_v = ``gain`` [1/s] (0: 1/T_c)."""
    d = draw(settings, index)
    end = round(float(settings["weight_s"]) + float(settings["window_s"]) + _END_MARGIN_S, 6)
    scenario = calibration(settings) + ({"t": float(settings["torque_mode_s"]), "action": "start_torque_mode"},
                                        {"t": float(settings["weight_s"]), "action": "attach_payload", "mass": d["mass"]},
                                        {"t": end, "action": "end"})
    parameters = node_parameters(
        settings, driver={"seed": d["seed"], "initial_position": d["initial_position"]},
        estimator={"residual_gain": float(settings["residual_gain"])},
        controller={"use_external_torque": ROWS[row], "constraints.velocity_limit.gain": float(gain)})
    return Trial(name, scenario, parameters, motion.MOTION_TOPICS)


def effective_gain(gain: float, controller: dict | None = None) -> float:
    """λ_v [1/s] as the controller applies it: ``gain``, or 1/T_c for 0."""
    return float(gain) if gain > 0.0 else 1.0 / float(motion.controller_setting("dt", controller))


def score_record(record, settings: dict, limit: np.ndarray, gain: float, dynamics) -> tuple[dict, dict]:
    """(metrics, series) of one trial; ``limit`` is q̇⁺ [rad/s], ``gain`` the applied λ_v [1/s]."""
    j = int(settings["driven_joint"]) - 1
    t_w = float(settings["weight_s"])
    window = analysis.window_mask(record.t, t_w, float(settings["window_s"]))
    ratio = np.abs(record.v) / limit
    peak = np.flatnonzero(window)[np.argmax(ratio[window, j])]
    terms = dynamics.compute(record.q[peak], record.v[peak])
    accel = np.linalg.solve(terms.M_motor, record.tau_e[peak])[j]  # (M⁻¹τe)_j, the controller's M
    tool_z = frame_positions(dynamics, record.q[window])[:, 2]
    largest = int(np.argmax(ratio[window].max(axis=0)))
    metrics = {
        "overrun_pct": overrun_pct(record.v[window, j], limit[j]),
        "peak_time_after_catch_s": float(record.t[peak] - t_w),
        "peak_speed_rad_s": float(abs(record.v[peak, j])),
        "uncompensated_acceleration_rad_s2": float(accel),
        "excess_bound_without_pct": float(abs(accel) / gain / limit[j] * 100.0),
        "external_torque_at_peak_nm": float(record.tau_e[peak, j]),
        # None where the estimator skipped the state (it may when the controller does not wait for it)
        "estimate_error_at_peak_nm": _finite_or_none(record.tau_e[peak, j] - record.tau_hat[peak, j]),
        "largest_ratio_joint": largest + 1,
        "largest_ratio_overrun_pct": overrun_pct(record.v[window, largest], limit[largest]),
        "tool_drop_m": float(tool_z[0] - tool_z.min()), "tool_min_height_m": float(tool_z.min()),
        "estimator_missing_samples": record.estimator_missing,
    }
    shown = record.t >= t_w - _PLOT_BEFORE_S
    return metrics, {"t": record.t[shown] - t_w, "ratio": ratio[shown, j]}


def _finite_or_none(x) -> float | None:
    return float(x) if np.isfinite(x) else None


def _plan(settings: dict) -> list[tuple[str, int, float, Trial]]:
    """(row, draw, λ_v setting, trial) in run order: with/without pairs, then the check rows."""
    gain, plan = float(settings["velocity_limit_gain"]), []
    for i in range(int(settings["trials"])):
        plan += [(row, i, gain, plan_trial(settings, row, i, gain, f"{row}_{i:03d}")) for row in ROWS]
    for i in range(min(int(settings["check_trials"]), int(settings["trials"]))):
        plan += [(f"{row}_1_over_Tc", i, 0.0, plan_trial(settings, row, i, 0.0, f"{row}_1_over_Tc_{i:03d}"))
                 for row in ROWS]
    return plan


def score_trial(settings: dict, limit: np.ndarray, gains: list, bag, index: int) -> tuple[dict, dict]:
    """(metrics, plotted series) of trial ``index``'s bag, run at λ_v setting ``gains[index]``; a
    module function, so that a worker process can score the trial it ran."""
    from kinova_safe_compliance.dynamics import Gen3Dynamics  # Pinocchio: a few ms to build

    return score_record(motion.load_motion_record(bag), settings, limit,
                        effective_gain(gains[index], settings.get("controller")), Gen3Dynamics())


def run(ctx: ExperimentContext) -> tuple[dict, str]:
    """Run every trial, score, plot; (results, report Markdown)."""
    from kinova_safe_compliance.experiments.table2_report import figures, render_report

    settings = ctx.settings
    limit = motion.qp_velocity_limit(settings.get("controller"))
    plan = _plan(settings)
    example = int(settings["example_trial"])
    keep = {k for k, (_, i, _, _) in enumerate(plan) if i == example}
    score = functools.partial(score_trial, settings, limit, [gain for _, _, gain, _ in plan])
    outcomes = ctx.run_trials([p[3] for p in plan], score, keep=keep)
    series = {}
    for (row, _, _, _), outcome in zip(plan, outcomes):
        if outcome.ok:
            series.setdefault(row, []).append(outcome.series)
    results = summarise(plan, outcomes, settings, limit)
    results["figure"] = figures(ctx, results, series)
    return results, render_report(ctx, results)


def summarise(plan, outcomes, settings: dict, limit) -> dict:
    """Per row: overruns [%] in draw order, statistics, the per-trial records; the acceptance."""
    rows = {}
    for (row, i, gain, trial), o in zip(plan, outcomes):
        entry = rows.setdefault(row, {"overrun_pct": [], "trials": [], "velocity_limit_gain_1_s": None, "per_trial": []})
        entry["velocity_limit_gain_1_s"] = effective_gain(gain, settings.get("controller"))
        entry["per_trial"].append({"trial": o.name, "draw": i, **draw(settings, i), "wall_time_s": o.wall_time_s,
                                   "attempts": o.attempts, **(o.metrics or {})})
        if o.ok:
            entry["overrun_pct"].append(o.metrics["overrun_pct"])
            entry["trials"].append(o.name)
    for entry in rows.values():
        entry["summary"] = row_summary(entry["overrun_pct"]) if entry["overrun_pct"] else None
    if not rows.get("with", {}).get("overrun_pct") or not rows.get("without", {}).get("overrun_pct"):
        first = next((o for o in outcomes if not o.ok), None)
        raise analysis.AnalysisError("no trial of the with or the without row completed: nothing to compare"
                                     + (f"; {first.name}: {first.error}" if first else ""))
    j = int(settings["driven_joint"])
    results = {"experiment": "table2", **rows, "driven_joint": j, "qp_velocity_limit_rad_s": float(limit[j - 1]),
               "trials_requested": len(plan),
               "failed": [{"trial": o.name, "error": o.error} for o in outcomes if not o.ok],
               "acceptance": _acceptance(rows), "paper": PAPER, "settings": settings,
               "wall_time_s": {"total": sum(o.wall_time_s for o in outcomes),
                               "per_trial_mean": float(np.mean([o.wall_time_s for o in outcomes]))},
               "created": datetime.datetime.now().isoformat(timespec="seconds")}
    return results


def _acceptance(rows: dict) -> dict:
    with_max, without_avg = rows["with"]["summary"]["max"], rows["without"]["summary"]["avg"]
    return {"with_max_pct": with_max, "with_every_trial_at_or_below_limit": bool(with_max <= ACCEPTANCE["with_max_pct"]),
            "without_avg_pct": without_avg, "without_avg_above_20_pct": bool(without_avg > ACCEPTANCE["without_avg_pct"])}
