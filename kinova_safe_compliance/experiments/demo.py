"""The main job (``scripts/demo``): one scenario through the whole graph, recorded, then reported.

Timeline (simulation time, settings in ``config/experiments.yaml`` section ``demo``): the 1.25 kg
payload hangs at the tool while the arm holds in position mode; torque mode starts with both
tasks stiff (γ = 0); a push on the elbow; ``tasks.posture.gamma`` → 1 through the parameter
service (null-space compliance) and the same push; the payload is taken off and
``tasks.ee_pose.gamma`` → 1 (full compliance) with a push at the tool; finally a weight dropped
hooked onto the tool (the paper's Table II: a dropped weight caught by the sensor) pulls the fully
compliant arm down toward its velocity limits. Pushes, the payload and the drop are
timed actions of the driver (exact steps); the γ switches are live parameter changes, as a user
makes them.

The report shows the estimate against the truth (fused and residual-only end-effector force),
the joint velocities against the QP's velocity limits, and the task velocities per mode.
"""

from __future__ import annotations

import numpy as np

from kinova_safe_compliance.description import load_spec
from kinova_safe_compliance.dynamics import Gen3Dynamics
from kinova_safe_compliance.experiments import plots
from kinova_safe_compliance.experiments.analysis import rmse, window_mask
from kinova_safe_compliance.experiments.context import node_parameters
from kinova_safe_compliance.experiments.live_parameters import LiveChange, ParameterScheduler
from kinova_safe_compliance.experiments.motion import push, tool_twist_norms
from kinova_safe_compliance.experiments.report import fmt, markdown_table, reality_gap_rows
from kinova_safe_compliance.experiments.signals import ESTIMATOR_TOPICS, load_estimator_record
from kinova_safe_compliance.experiments.trial import Trial, TrialError
from kinova_safe_compliance.wire.topics import TOPICS

__all__ = ["DESCRIPTION", "ENGINE", "plan", "run"]

DESCRIPTION = "payload, torque mode, gamma stiff -> null-space -> full compliance, pushes, a weight drop"
#: The demo shows the graph: its γ changes go through the controller's parameter service live.
ENGINE = "graph"


def plan(settings: dict) -> tuple[Trial, list[LiveChange], list[tuple]]:
    """The trial, its live γ changes and its modes ((name, start, end) [s])."""
    s = settings
    scenario = [
        {"t": 0.0, "action": "calibrate_torque_offsets"},  # Kinova's "Set Offset", before the payload
        {"t": 0.0, "action": "attach_payload", "mass": s["payload_mass"]},
        {"t": s["torque_mode_s"], "action": "start_torque_mode"},
        push(s["push_stiff_s"], s["push_body"], s["push_force"], s["push_duration_s"]),
        push(s["push_null_space_s"], s["push_body"], s["push_force"], s["push_duration_s"]),
        {"t": s["detach_s"], "action": "detach_payload"},
        push(s["push_full_s"], "tool", s["tool_push_force"], s["push_duration_s"]),
        {"t": s["drop_s"], "action": "attach_payload", "mass": s["drop_mass"]},
        {"t": s["end_s"], "action": "end"},
    ]
    changes = [LiveChange(s["null_space_s"], "qp_controller", "tasks.posture.gamma", 1.0),
               LiveChange(s["full_compliance_s"], "qp_controller", "tasks.ee_pose.gamma", 1.0)]
    modes = [("position hold", 0.0, s["torque_mode_s"]), ("stiff (γ = 0, 0)", s["torque_mode_s"], s["null_space_s"]),
             ("null-space (γ_posture = 1)", s["null_space_s"], s["full_compliance_s"]),
             ("full compliance (γ = 1, 1)", s["full_compliance_s"], s["end_s"])]
    controller = {"tasks.ee_pose.gamma": 0.0, "tasks.posture.gamma": 0.0, **(s.get("controller") or {})}
    parameters = node_parameters(s, driver={"initial_position": list(s["initial_position"])},
                                 controller=controller)
    topics = tuple(ESTIMATOR_TOPICS) + (TOPICS.gen3.joint_command, TOPICS.qp_controller.status, TOPICS.gen3.status)
    return Trial("demo", tuple(scenario), parameters, topics), changes, modes


def run(ctx) -> tuple[dict, str]:
    trial, changes, modes = plan(ctx.settings)
    scheduler = ParameterScheduler(ctx.runner.ros.domain_id, changes)
    scheduler.start()
    try:
        result = ctx.runner.run(trial, ctx.trial_dir(trial.name))
    finally:
        scheduler.stop()
    if any(c.accepted is not True for c in changes):
        raise TrialError("live γ changes failed: " + "; ".join(
            f"{c.name} at {c.t} s: sent at {c.sent_at}, accepted {c.accepted} {c.reason}" for c in changes)
            + (f" ({scheduler.error})" if scheduler.error else ""))
    record = load_estimator_record(result.bag)
    results, series = _analyse(record, ctx.settings, modes)
    results["gamma_changes"] = [{"t": c.t, "name": c.name, "value": c.value, "sent_at": c.sent_at,
                                 "accepted": c.accepted} for c in changes]
    results["wall_time_s"] = result.wall_time_s
    figures = _figures(ctx, record, series, modes, results)
    return results, _report(ctx, results, figures, modes)


def _analyse(record, settings: dict, modes) -> tuple[dict, dict]:
    dyn = Gen3Dynamics()
    spec = load_spec()
    t, q, v = record.t, record.q, record.v
    torque_mode = window_mask(t, settings["torque_mode_s"], settings["end_s"] - settings["torque_mode_s"])
    # Pushes on the elbow do not pass through the F/T sensor: compare joint torques with the true
    # τe (every external force), the norm over the seven joints.
    rmse_fused = rmse(record.tau_hat, record.tau_e, torque_mode)
    rmse_residual = rmse(record.r, record.tau_e, torque_mode)
    limit = settings["velocity_limit_fraction"] * spec.v_max
    ratio = np.abs(v) / limit
    lin, ang = tool_twist_norms(dyn, q, v)
    per_mode = []  # means over each mode's push: how much the tool and the joints yield to it
    starts = (settings["push_stiff_s"], settings["push_null_space_s"], settings["push_full_s"])
    speed = np.linalg.norm(v, axis=1)
    for (name, _, _), start in zip(modes[1:], starts):
        m = window_mask(t, start, settings["push_duration_s"])
        per_mode.append({"mode": name, "push_start_s": start, "mean_tool_speed_m_s": float(lin[m].mean()),
                         "mean_tool_angular_speed_rad_s": float(ang[m].mean()),
                         "mean_joint_speed_norm_rad_s": float(speed[m].mean())})
    results = {"rmse_fused_Nm": rmse_fused, "rmse_residual_Nm": rmse_residual,
               "fused_beats_residual": bool(rmse_fused < rmse_residual),
               "max_velocity_over_qp_limit": float(ratio[torque_mode].max()),
               "max_velocity_joint": int(np.unravel_index(np.argmax(ratio * torque_mode[:, None]), ratio.shape)[1]) + 1,
               "velocity_limit_holds": bool(ratio[torque_mode].max() <= 1.0 + settings["velocity_tolerance"]),
               "modes": per_mode, "samples": int(len(t)), "missing_samples": record.missing}
    series = {"lin": lin, "ang": ang, "ratio": ratio}
    return results, series


def _shade(ax, modes) -> None:
    for i, (name, start, end) in enumerate(modes):
        ax.axvspan(start, end, color=f"C{i}", alpha=0.08, lw=0)


def _figures(ctx, record, series, modes, results) -> dict:
    import matplotlib.pyplot as plt

    t = record.t
    out = {}
    fig, axs = plt.subplots(4, 1, figsize=(10, 10), sharex=True)
    for ax, j in zip(axs, range(4)):  # the large actuators carry the loads
        ax.plot(t, record.tau_e[:, j], color="k", lw=1.0, ls="--", label="true τe (/sim/external_torque)")
        ax.plot(t, record.r[:, j], color=plots.COLORS["residual"], lw=1.0, label="residual r")
        ax.plot(t, record.tau_hat[:, j], color=plots.COLORS["fused"], lw=1.0, label="fused τ̂e")
        _shade(ax, modes)
        ax.set_ylabel(f"joint {j + 1} [N.m]")
        ax.grid(alpha=0.3)
    axs[0].legend(fontsize=8, ncol=3)
    axs[0].set_title(f"Estimate against truth: RMSE fused {results['rmse_fused_Nm']:.3f} N.m, "
                     f"residual {results['rmse_residual_Nm']:.3f} N.m (all joints, torque mode)")
    axs[-1].set_xlabel("simulation time [s]")
    out["estimate"] = plots.save(fig, ctx.out / "estimate_vs_truth.png").name
    fig, ax = plt.subplots(figsize=(10, 4))
    for j in range(7):
        ax.plot(t, series["ratio"][:, j], lw=0.9, label=f"joint {j + 1}")
    ax.axhline(1.0, color="r", lw=1.2, label="QP velocity limit")
    _shade(ax, modes)
    ax.set_ylabel("|q̇_j| / QP limit")
    ax.set_xlabel("simulation time [s]")
    ax.set_title(f"Joint velocities against the QP's limits (max {results['max_velocity_over_qp_limit']:.3f})")
    ax.legend(fontsize=7, ncol=4)
    ax.grid(alpha=0.3)
    out["velocity"] = plots.save(fig, ctx.out / "velocities_vs_limits.png").name
    fig, axs = plt.subplots(3, 1, figsize=(10, 7), sharex=True)
    for ax, y, label in zip(axs, (series["lin"], series["ang"], np.linalg.norm(record.v, axis=1)),
                            ("tool speed [m/s]", "tool angular speed [rad/s]", "‖q̇‖ [rad/s]")):
        ax.plot(t, y, lw=1.0)
        _shade(ax, modes)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    for name, start, _ in modes:
        axs[0].annotate(name, (start, axs[0].get_ylim()[1]), fontsize=7, va="top")
    axs[-1].set_xlabel("simulation time [s]")
    axs[0].set_title("Task velocities per compliance mode (shaded)")
    out["tasks"] = plots.save(fig, ctx.out / "task_velocities.png").name
    return out


def _report(ctx, results: dict, figures: dict, modes) -> str:
    s = ctx.settings
    timeline = markdown_table(["t [s]", "event"], [
        ["0", f"torque offsets calibrated (Kinova's candle-pose procedure); payload {s['payload_mass']} kg "
              "at the tool, position hold"],
        [fmt(s["torque_mode_s"]), "start_torque_mode; γ_pose = 0, γ_posture = 0 (stiff)"],
        [fmt(s["push_stiff_s"]), f"push {s['push_force']} N on {s['push_body']} for {s['push_duration_s']} s"],
        [fmt(s["null_space_s"]), "ros2-param-set style: tasks.posture.gamma → 1 (null-space compliance)"],
        [fmt(s["push_null_space_s"]), f"the same push on {s['push_body']}"],
        [fmt(s["detach_s"]), "payload taken off (it falls)"],
        [fmt(s["full_compliance_s"]), "tasks.ee_pose.gamma → 1 (full compliance)"],
        [fmt(s["push_full_s"]), f"push {s['tool_push_force']} N on the tool"],
        [fmt(s["drop_s"]), f"a {s['drop_mass']} kg weight hooked onto the tool: the compliant arm falls"],
        [fmt(s["end_s"]), "end"]])
    mode_rows = [[m["mode"], fmt(m["push_start_s"]), fmt(m["mean_tool_speed_m_s"], 4),
                  fmt(m["mean_tool_angular_speed_rad_s"], 4), fmt(m["mean_joint_speed_norm_rad_s"], 4)]
                 for m in results["modes"]]
    changes = markdown_table(["requested t [s]", "parameter", "value", "sent at t [s]", "accepted"],
                             [[fmt(c["t"]), c["name"], c["value"], fmt(c["sent_at"], 3), c["accepted"]]
                              for c in results["gamma_changes"]])
    verdict = lambda ok: "yes" if ok else "**no**"  # noqa: E731
    return "\n".join([
        "# Demo: safety and compliance of the simulated Gen3", "",
        "The whole graph (gen3_driver, wrench_publisher, torque_estimator, qp_controller) in lockstep,",
        "recorded with bag_record; γ switched live through the parameter service.", "",
        "## Timeline", "", timeline, "", "## Live γ changes", "", changes, "",
        "## Results", "",
        markdown_table(["quantity", "value"], [
            ["RMSE of the external joint torque, fused τ̂e [N.m]", fmt(results["rmse_fused_Nm"], 3)],
            ["RMSE of the external joint torque, residual r only [N.m]", fmt(results["rmse_residual_Nm"], 3)],
            ["fused beats residual", verdict(results["fused_beats_residual"])],
            ["max abs(q̇_j) / QP velocity limit in torque mode", f"{results['max_velocity_over_qp_limit']:.4f} "
                                                              f"(joint {results['max_velocity_joint']})"],
            ["velocity limit holds (external torque in the QP)", verdict(results["velocity_limit_holds"])],
            ["wall time of the run [s]", fmt(results["wall_time_s"], 1)]]), "",
        "Task velocities per mode, means over each mode's push (stiff: the arm resists; null-space: the",
        "joints yield while the tool stays; full compliance: the tool follows):", "",
        markdown_table(["mode", "push at [s]", "tool speed [m/s]", "tool angular speed [rad/s]", "‖q̇‖ [rad/s]"],
                       mode_rows), "",
        f"![estimate]({figures['estimate']})", "", f"![velocities]({figures['velocity']})", "",
        f"![tasks]({figures['tasks']})", "",
        "## Reality gap used", "",
        markdown_table(["parameter", "value", "unit", "source"], reality_gap_rows(s.get("driver"))), ""])
