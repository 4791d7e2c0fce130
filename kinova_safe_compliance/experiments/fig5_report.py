"""report.md and the PNG of a ``fig5`` run (every number from its results)."""

from __future__ import annotations

import numpy as np

from kinova_safe_compliance.experiments import plots
from kinova_safe_compliance.experiments.fig5 import SETUPS, Push
from kinova_safe_compliance.experiments.report import fmt, markdown_table, reality_gap_rows

__all__ = ["figure", "render_report"]

_ROWS = (("lin", "6D task ‖v‖ [m/s]"), ("ang", "6D task ‖ω‖ [rad/s]"), ("speed", "‖q̇‖ [rad/s]"))
_FORCE = "#ff7f0e"  # the paper's Fig. 5: velocities blue, external forces orange


def figure(ctx, results: dict, series: dict) -> str:
    """Paper's Fig. 5: per set-up (columns) the tool's linear and angular speed and ‖q̇‖ (rows),
    with the applied push force (orange, right axis) and the push windows shaded."""
    import matplotlib.pyplot as plt

    pushes = [Push(**p) for p in results["pushes"]]
    shown = [s for s in SETUPS if s.name in series]
    fig, axs = plt.subplots(len(_ROWS), len(shown), figsize=(5.2 * len(shown), 8), sharex=True, sharey="row",
                            squeeze=False, layout="constrained")
    t0 = float(ctx.settings["torque_mode_s"]) - 0.2
    for col, setup in enumerate(shown):
        s = series[setup.name]
        keep = s["t"] >= t0
        force = _push_force(s["t"], pushes)
        for row, (key, label) in enumerate(_ROWS):
            ax = axs[row, col]
            ax.plot(s["t"][keep], s[key][keep], color=plots.COLORS["fused"], lw=1.0)
            for p in pushes:
                ax.axvspan(p.start, p.start + p.duration, color=_FORCE, alpha=0.08, lw=0)
            twin = ax.twinx()
            twin.plot(s["t"][keep], force[keep], color=_FORCE, lw=1.0)
            twin.set_ylim(0.0, 1.6 * max(np.linalg.norm(p.force) for p in pushes))
            if col == len(shown) - 1:
                twin.set_ylabel("push force [N]", color=_FORCE)
            else:
                twin.set_yticklabels([])
            if col == 0:
                ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        axs[0, col].set_title(setup.title + ("" if results["setups"][setup.name]["payload_kg"] else ", no weight"),
                              fontsize=10)
        axs[-1, col].set_xlabel("simulation time [s]")
    fig.suptitle(" then ".join(f"{p.name} push {np.linalg.norm(p.force):g} N at {p.start:g} s" for p in pushes))
    return plots.save(fig, ctx.out / "fig5_task_velocities.png").name


def _push_force(t, pushes) -> np.ndarray:
    force = np.zeros(len(t))
    for p in pushes:
        force[(t >= p.start - 1e-9) & (t < p.start + p.duration - 1e-9)] += np.linalg.norm(p.force)
    return force


def render_report(ctx, results: dict) -> str:
    st = ctx.settings
    lines = ["# fig5 — compliance set-ups under a weight and pushes (simulation)", "",
             f"Run {results['created']}; wall time {results['wall_time_s']['total']:.0f} s for "
             f"{len(SETUPS)} set-ups of {st['end_s']:g} s of simulation each.", "",
             f"![Fig. 5]({results['figure']})", "",
             "Blue: the 6D task's linear and angular speed (tool twist J q̇, base_link axes) and the joint-velocity "
             "norm; orange: the applied push force; shaded: the pushes.", ""]
    lines += _acceptance_section(results, st) + _push_sections(results, st) + _protocol_section(results, st)
    lines += ["## Reality gap used", "",
              markdown_table(["gen3_driver parameter", "value", "unit", "source"], reality_gap_rows(st.get("driver"))), ""]
    if results["failed"]:
        lines += ["## Failed set-ups", ""] + [f"* {f['trial']}: {f['error'].splitlines()[0]}" for f in results["failed"]]
    return "\n".join(lines) + "\n"


def _acceptance_section(results, st):
    acc = results["acceptance"]
    if not acc.get("checked"):
        return ["Acceptance not checked: a set-up or the elbow push is missing from this run.", ""]
    e = {name: results["setups"][name]["pushes"]["elbow"] for name in ("stiff", "null_space", "full")}
    mm, verdict = (lambda x: f"{x * 1000:.1f} mm"), (lambda ok: "yes" if ok else "**no**")  # noqa: E731
    bound = f"{st['tool_bound_m'] * 1000:g} mm"
    return ["## Null-space compliance: the elbow push (issue 6 acceptance)", "",
            markdown_table(["set-up", "tool displacement", "joint displacement", "criterion", "met"], [
                ["stiff", mm(e["stiff"]["tool_displacement_m"]), f"{e['stiff']['joint_displacement_rad']:.3f} rad",
                 f"< {bound} and < {st['stiff_joint_max_rad']:g} rad", verdict(acc["stiff"])],
                ["null-space", mm(e["null_space"]["tool_displacement_m"]),
                 f"{e['null_space']['joint_displacement_rad']:.3f} rad",
                 f"< {bound} and > {st['null_space_joint_min_rad']:g} rad", verdict(acc["null_space"])],
                ["full", mm(e["full"]["tool_displacement_m"]), f"{e['full']['joint_displacement_rad']:.3f} rad",
                 f"the tool follows: > {bound}, along the push", verdict(acc["full_tool_follows"])]]), "",
            "Displacements are the largest over the push and the settling after it, from the pose at its start; "
            "the joint displacement is the largest of any joint (continuous joints wrapped).", ""]


def _push_sections(results, st):
    lines = []
    for p in results["pushes"]:
        rows = []
        for setup in SETUPS:
            r = results["setups"].get(setup.name)
            if r is None:
                continue
            m = r["pushes"][p["name"]]
            rows.append([setup.title, *(f"{m[k]['mean']:.4f} / {m[k]['max']:.4f}" for k in
                                        ("linear_speed_m_s", "angular_speed_rad_s", "joint_speed_norm_rad_s")),
                         f"{m['tool_displacement_m'] * 1000:.1f}", f"{m['joint_displacement_rad']:.3f}"])
        lines += [f"## {p['name'].capitalize()} push: {np.linalg.norm(p['force']):g} N on {p['body']} "
                  f"(world {list(p['force'])}) at {p['start']:g} s for {p['duration']:g} s", "",
                  f"Mean / max over the push and {st['settle_s']:g} s after it.", "",
                  markdown_table(["set-up", "‖v‖ [m/s]", "‖ω‖ [rad/s]", "‖q̇‖ [rad/s]", "tool displacement [mm]",
                                  "joint displacement [rad]"], rows), ""]
    return lines


def _protocol_section(results, st):
    drift = ", ".join(f"{name} {fmt(r['tool_drift_before_pushes_m'] * 1000, 1)} mm"
                      for name, r in results["setups"].items() if r is not None)
    return ["## Protocol", "",
            f"* t = 0 s: torque offsets calibrated; {st['payload_mass']:g} kg weight at the tool "
            f"({'in every set-up' if st['payload_in_full_compliance'] else 'not in full compliance, as in the paper'}); "
            f"position hold at q0 = {st['initial_position']} rad; estimator K_I = {st['residual_gain']:g} 1/s.",
            f"* t = {st['torque_mode_s']:g} s: start_torque_mode with the set-up's γ (qp_controller "
            f"{st.get('controller') or 'config/qp_controller.yaml'} otherwise).",
            f"* Tool drift between the switch and the first push: {drift}.", ""]
