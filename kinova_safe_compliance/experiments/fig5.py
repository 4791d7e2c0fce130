"""``fig5``: the paper's Fig. 5 in simulation — three compliance set-ups under a weight and pushes.

Set-ups (paper §IV-C), one trial each, their γ set from the start so that every set-up meets the
same pushes from the same state:

* ``stiff``: γ_pose = γ_posture = 0 — τ̂e compensated in both tasks: the arm resists;
* ``null_space``: γ_posture = 1 — the posture (null-space) task yields, the pose task holds the
  tool: the joints move, the tool stays;
* ``full``: γ_pose = γ_posture = 1 — both yield: the tool follows the push too.

Protocol (simulation seconds; settings in ``config/experiments.yaml``): t = 0 torque offsets
calibrated, then the weight (a point mass) attached at the tool — except in ``full``, where the
paper removed it ("it was making the robot fall"); Kortex position mode holds q0 while r
settles; t_s ``start_torque_mode``; a push on the elbow (forearm_link, sideways: the swivel
direction of the elbow at q0, the null space of the tool pose), later a push on the tool; end.

Per set-up and push, over the push window [start, start + duration + settle_s): mean and max of
the 6D task's linear and angular speed ‖v‖, ‖ω‖ (tool twist J q̇, base_link axes) and of ‖q̇‖;
the tool displacement max_t ‖p(t) − p(start)‖ and the joint displacement max_j,t |Δq_j| (the
continuous joints wrapped). The issue's acceptance is checked on the elbow push: stiff < 5 mm
and < 0.02 rad; null-space < 5 mm and > 0.1 rad; full: the tool follows (> 5 mm).
"""

from __future__ import annotations

import dataclasses
import datetime
import functools

import numpy as np

from kinova_safe_compliance.experiments import analysis, motion
from kinova_safe_compliance.experiments.context import ExperimentContext, node_parameters
from kinova_safe_compliance.experiments.signals import frame_positions
from kinova_safe_compliance.experiments.table1 import calibration
from kinova_safe_compliance.experiments.trial import Trial

__all__ = ["DESCRIPTION", "SETUPS", "Push", "acceptance", "plan_trial", "pushes", "run", "score_record",
           "score_trial"]

DESCRIPTION = "Fig. 5: 6D-task and joint velocity norms under a weight and pushes, for three compliance set-ups"
_END_MARGIN_S = 0.01


@dataclasses.dataclass(frozen=True)
class Setup:
    """One compliance set-up: γ of the pose and posture tasks, and a title for the figure."""

    name: str
    gamma_pose: float
    gamma_posture: float
    title: str


SETUPS = (Setup("stiff", 0.0, 0.0, "stiff (γ_pose = γ_posture = 0)"),
          Setup("null_space", 0.0, 1.0, "null-space compliance (γ_posture = 1)"),
          Setup("full", 1.0, 1.0, "full compliance (γ_pose = γ_posture = 1)"))


@dataclasses.dataclass(frozen=True)
class Push:
    """A push of the protocol: ``force`` [N] (world axes) on ``body`` from ``start`` for ``duration`` [s]."""

    name: str
    body: str
    force: tuple
    start: float
    duration: float

    def window(self, settle: float) -> tuple[float, float]:
        """(start, length) [s] of the scored window: the push and the settling after it."""
        return self.start, self.duration + settle


def pushes(settings: dict) -> list[Push]:
    """The elbow and the tool push; a push whose window does not end before ``end_s`` is left out."""
    s, out = settings, []
    for name, body in (("elbow", s["elbow_push_body"]), ("tool", "tool")):
        push = Push(name, body, tuple(float(f) for f in s[f"{name}_push_force"]), float(s[f"{name}_push_s"]),
                    float(s[f"{name}_push_duration_s"]))
        if push.start + push.duration + float(s["settle_s"]) <= float(s["end_s"]):
            out.append(push)
    return out


def has_payload(settings: dict, setup: Setup) -> bool:
    return setup.name != "full" or bool(settings["payload_in_full_compliance"])


def plan_trial(settings: dict, setup: Setup) -> Trial:
    """The trial of one set-up (see the module docstring)."""
    s = settings
    scenario = list(calibration(s))
    if has_payload(s, setup):
        scenario.append({"t": 0.0, "action": "attach_payload", "mass": float(s["payload_mass"])})
    scenario.append({"t": float(s["torque_mode_s"]), "action": "start_torque_mode"})
    scenario += [motion.push(p.start, p.body, p.force, p.duration) for p in pushes(s)]
    scenario.append({"t": round(float(s["end_s"]) + _END_MARGIN_S, 6), "action": "end"})
    controller = {"tasks.ee_pose.gamma": setup.gamma_pose, "tasks.posture.gamma": setup.gamma_posture}
    parameters = node_parameters(s, driver={"seed": int(s["seed"]), "initial_position": list(s["initial_position"])},
                                 estimator={"residual_gain": float(s["residual_gain"])}, controller=controller)
    return Trial(setup.name, tuple(scenario), parameters, motion.MOTION_TOPICS)


def score_record(record, settings: dict, dynamics) -> tuple[dict, dict]:
    """(metrics, series) of one set-up's trial: per push the speeds and displacements."""
    from kinova_safe_compliance.description import load_spec

    continuous = load_spec().continuous
    lin, ang = motion.tool_twist_norms(dynamics, record.q, record.v)
    speed = np.linalg.norm(record.v, axis=1)
    tool = frame_positions(dynamics, record.q)
    out = {}
    for p in pushes(settings):
        m = analysis.window_mask(record.t, *p.window(float(settings["settle_s"])))
        direction = np.asarray(p.force) / np.linalg.norm(p.force)
        along = (tool[m] - tool[m][0]) @ direction
        out[p.name] = {"linear_speed_m_s": motion.window_stats(lin, m), "angular_speed_rad_s": motion.window_stats(ang, m),
                       "joint_speed_norm_rad_s": motion.window_stats(speed, m),
                       "tool_displacement_m": motion.tool_displacement(tool, m),
                       "tool_displacement_along_push_m": float(along.max()),
                       "joint_displacement_rad": motion.joint_displacement(record.q, m, continuous)}
    torque_mode = analysis.window_mask(record.t, float(settings["torque_mode_s"]),
                                       min(p.start for p in pushes(settings)) - float(settings["torque_mode_s"]))
    metrics = {"pushes": out, "tool_drift_before_pushes_m": motion.tool_displacement(tool, torque_mode),
               "estimator_missing_samples": record.estimator_missing}
    return metrics, {"t": record.t, "lin": lin, "ang": ang, "speed": speed}


def acceptance(setups: dict, settings: dict) -> dict:
    """The issue's null-space-compliance criteria on the elbow push (None: a set-up is missing)."""
    elbow = {name: (s or {}).get("pushes", {}).get("elbow") for name, s in setups.items()}
    if any(e is None for e in elbow.values()):
        return {"checked": False}
    bound, out = float(settings["tool_bound_m"]), {"checked": True}
    stiff, null, full = elbow["stiff"], elbow["null_space"], elbow["full"]
    out["stiff"] = bool(stiff["tool_displacement_m"] < bound
                        and stiff["joint_displacement_rad"] < float(settings["stiff_joint_max_rad"]))
    out["null_space"] = bool(null["tool_displacement_m"] < bound
                             and null["joint_displacement_rad"] > float(settings["null_space_joint_min_rad"]))
    out["full_tool_follows"] = bool(full["tool_displacement_m"] > bound and full["tool_displacement_along_push_m"] > 0.0)
    out["all"] = out["stiff"] and out["null_space"] and out["full_tool_follows"]
    return out


def score_trial(settings: dict, bag, index: int) -> tuple[dict, dict]:
    """(metrics, plotted series) of one set-up's bag; a module function, so that a worker process
    can score the trial it ran."""
    from kinova_safe_compliance.dynamics import Gen3Dynamics  # Pinocchio: a few ms to build

    return score_record(motion.load_motion_record(bag), settings, Gen3Dynamics())


def run(ctx: ExperimentContext) -> tuple[dict, str]:
    """Run the three set-ups, score, plot; (results, report Markdown)."""
    from kinova_safe_compliance.experiments.fig5_report import figure, render_report

    settings = ctx.settings
    if not pushes(settings):
        raise analysis.AnalysisError("fig5: no push ends before end_s: nothing to score")
    trials = [plan_trial(settings, setup) for setup in SETUPS]
    outcomes = ctx.run_trials(trials, functools.partial(score_trial, settings), keep=set(range(len(trials))))
    series = {SETUPS[o.index].name: o.series for o in outcomes if o.ok}
    setups = {setup.name: {"gamma_pose": setup.gamma_pose, "gamma_posture": setup.gamma_posture,
                           "payload_kg": float(settings["payload_mass"]) if has_payload(settings, setup) else 0.0,
                           "wall_time_s": o.wall_time_s, **(o.metrics or {})} if o.ok else None
              for setup, o in zip(SETUPS, outcomes)}
    if all(v is None for v in setups.values()):
        raise analysis.AnalysisError(f"fig5: no set-up completed; {outcomes[0].name}: {outcomes[0].error}")
    results = {"experiment": "fig5", "setups": setups, "acceptance": acceptance(setups, settings),
               "pushes": [dataclasses.asdict(p) for p in pushes(settings)],
               "failed": [{"trial": o.name, "error": o.error} for o in outcomes if not o.ok],
               "settings": settings, "wall_time_s": {"total": sum(o.wall_time_s for o in outcomes)},
               "created": datetime.datetime.now().isoformat(timespec="seconds")}
    results["figure"] = figure(ctx, results, series)
    return results, render_report(ctx, results)
