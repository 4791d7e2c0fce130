"""report.md and the PNG of a ``table2`` run (every number from its results)."""

from __future__ import annotations

import numpy as np

from kinova_safe_compliance.experiments import motion, plots
from kinova_safe_compliance.experiments.report import markdown_table, reality_gap_rows
from kinova_safe_compliance.experiments.table2 import ACCEPTANCE, PAPER

__all__ = ["figures", "render_report"]

# The paper's Fig. 4: with τ̂e blue, without yellow.
_ROW_STYLE = {"with": ("#1f77b4", "with τ̂e in the QP"), "without": ("#e0a000", "without τ̂e")}


def figures(ctx, results: dict, series: dict) -> str:
    """One PNG: the driven joint's |q̇_j|/q̇⁺_j over time per row (every trial thin, mean bold; the
    paper's Fig. 4), and every trial's overrun per row."""
    import matplotlib.pyplot as plt

    j = results["driven_joint"]
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13, 4.6), gridspec_kw={"width_ratios": [2.2, 1]}, layout="constrained")
    for row, (colour, label) in _ROW_STYLE.items():
        runs = series.get(row, [])
        for s in runs:
            ax.plot(s["t"], s["ratio"], color=colour, lw=0.6, alpha=0.25)
        if runs:
            n = min(len(s["t"]) for s in runs)
            ax.plot(runs[0]["t"][:n], np.mean([s["ratio"][:n] for s in runs], axis=0), color=colour, lw=2.0,
                    label=f"{label}: mean of {len(runs)} trials (thin: each trial)")
    ax.axhline(1.0, color="#2ca02c", lw=1.4, label="QP velocity limit q̇⁺ (eq. (12))")
    hardware = 1.0 / _fraction(results)
    top = max(ax.get_ylim()[1], 1.1 * hardware)
    ax.axhline(hardware, color="#d62728", lw=1.4, label="joint speed limit v_max")
    ax.axhspan(hardware, top, color="0.85", zorder=0)
    ax.set_ylim(0.0, top)
    ax.set_xlabel("time after the weight is caught [s]")
    ax.set_ylabel(f"|q̇_{j}| / q̇⁺_{j}")
    ax.set_title(f"Joint {j} under the caught weight, λ_v = {results['with']['velocity_limit_gain_1_s']:g} 1/s")
    ax.legend(fontsize=8, loc="lower right")
    ax.grid(alpha=0.3)
    names = [r for r in ("with", "without", "with_1_over_Tc", "without_1_over_Tc") if results.get(r)]
    for k, row in enumerate(names):
        values = results[row]["overrun_pct"]
        colour = _ROW_STYLE["with" if row.startswith("with_") or row == "with" else "without"][0]
        jitter = np.linspace(-0.15, 0.15, len(values)) if len(values) > 1 else np.zeros(1)
        bx.scatter(k + jitter, values, s=14, color=colour, alpha=0.8)
    bx.axhline(0.0, color="#2ca02c", lw=1.2)
    bx.set_xticks(range(len(names)), [_row_label(r, results) for r in names], fontsize=8)
    bx.set_ylabel(f"overrun of joint {j} [%]")
    bx.set_title("Per-trial overrun")
    bx.grid(alpha=0.3, axis="y")
    return plots.save(fig, ctx.out / "table2_velocity_overrun.png").name


def _fraction(results) -> float:
    from kinova_safe_compliance.description import load_spec

    return results["qp_velocity_limit_rad_s"] / float(load_spec().v_max[results["driven_joint"] - 1])


def _row_label(row: str, results: dict) -> str:
    base = "with" if row.startswith("with_") or row == "with" else "without"
    return f"{base}\nλ_v = {results[row]['velocity_limit_gain_1_s']:g} 1/s"


def _row(label, s) -> list:
    return [label, f"{s['avg']:+.1f} %", f"{s['max']:+.1f} %", f"{s['min']:+.1f} %", f"{s['std']:.1f} %",
            f"{s['above_limit']} of {s['n']}"]


def render_report(ctx, results: dict) -> str:
    st, j = ctx.settings, results["driven_joint"]
    sections = (_table_section, _check_section, _why_section, _protocol_section)
    lines = [line for section in sections for line in section(results, st, j)]
    lines += ["## Figure", "", f"![Table II / Fig. 4]({results['figure']})", "",
              "Left: the driven joint's speed over its QP limit for every trial of the main rows (thin) and their "
              "mean (bold); grey: beyond the joint's speed limit v_max. Right: every trial's overrun.", "",
              "## Reality gap used", "",
              markdown_table(["gen3_driver parameter", "value", "unit", "source"], reality_gap_rows(st.get("driver"))), ""]
    if results["failed"]:
        lines += ["## Failed trials", ""] + [f"* {f['trial']}: {f['error'].splitlines()[0]}" for f in results["failed"]]
    return "\n".join(lines) + "\n"


def _table_section(results, st, j):
    w, wo, acc = results["with"]["summary"], results["without"]["summary"], results["acceptance"]
    ok = lambda flag: "**met**" if flag else "**missed**"  # noqa: E731
    return [
        "# table2 — overrun of the QP velocity limit under a caught weight (simulation)", "",
        f"Run {results['created']}: {len(results['with']['trials']) + len(results['without']['trials'])} main trials "
        f"of {2 * st['trials']} completed; wall time {results['wall_time_s']['total']:.0f} s, "
        f"{results['wall_time_s']['per_trial_mean']:.1f} s per trial for {st['weight_s'] + st['window_s']:g} s of "
        "simulation each.", "",
        f"## Table II (joint {j}, λ_v = {results['with']['velocity_limit_gain_1_s']:g} 1/s in both rows)", "",
        markdown_table(["External forces", "Avg. overrun", "Max. overrun", "Min.", "Std.", "trials above the limit"],
                       [_row("with (ours)", w), _row("without (ours)", wo)]), "",
        markdown_table(["Paper", "Avg. overrun", "Max. overrun"],
                       [["with", f"{PAPER['with']['avg']:+.1f} %", f"{PAPER['with']['max']:+.1f} %"],
                        ["without", f"{PAPER['without']['avg']:+.1f} %", f"{PAPER['without']['max']:+.1f} %"]]), "",
        f"Acceptance: with τ̂e every trial ≤ {ACCEPTANCE['with_max_pct']:g} % (largest {w['max']:+.1f} %): "
        f"{ok(acc['with_every_trial_at_or_below_limit'])}; without τ̂e the average above "
        f"{ACCEPTANCE['without_avg_pct']:g} % ({wo['avg']:+.1f} %): {ok(acc['without_avg_above_20_pct'])}.", ""]


def _check_section(results, st, j):
    if not results.get("with_1_over_Tc"):
        return []
    w, wo = results["with_1_over_Tc"]["summary"], results["without_1_over_Tc"]["summary"]
    bound = np.mean([t["excess_bound_without_pct"] for t in results["without_1_over_Tc"]["per_trial"]
                     if "excess_bound_without_pct" in t])
    return [
        f"## The same draws at λ_v = 1/T_c = {results['with_1_over_Tc']['velocity_limit_gain_1_s']:g} 1/s "
        "(the qp_controller default)", "",
        markdown_table(["External forces", "Avg. overrun", "Max. overrun", "Min.", "Std.", "trials above the limit"],
                       [_row("with", w), _row("without", wo)]), "",
        f"Without τ̂e the excess is bounded by (M⁻¹τe)_{j} T_c / q̇⁺_{j}: {bound:.1f} % on average at the peak "
        "of these trials.", ""]


def _why_section(results, st, j):
    done = [t for t in results["without"]["per_trial"] if "overrun_pct" in t]
    accel = np.mean([abs(t["uncompensated_acceleration_rad_s2"]) for t in done])
    per_kg = np.mean([abs(t["uncompensated_acceleration_rad_s2"]) / t["mass"] for t in done])
    torque_per_kg = np.mean([abs(t["external_torque_at_peak_nm"]) / t["mass"] for t in done])
    lam, limit = results["with"]["velocity_limit_gain_1_s"], results["qp_velocity_limit_rad_s"]
    deadbeat = 1.0 / float(motion.controller_setting("dt", st.get("controller")))
    mass_20 = 0.2 * limit * deadbeat / per_kg  # [kg] for a 20 % excess at λ_v = 1/T_c
    return [
        "## Why λ_v, and what sets each row", "",
        "Without τ̂e the torque (10) leaves the weight out, so the real acceleration is q̈ = q̈ʳ + M⁻¹τe while (12) "
        "bounds q̈ʳ ≤ λ_v (q̇⁺ − q̇): past the limit the QP brakes with λ_v (q̇ − q̇⁺), and the velocity stops "
        f"growing where that equals the weight's share: q̇ − q̇⁺ ≤ (M⁻¹τe)_j / λ_v. Here (M⁻¹τe)_{j} at the peak "
        f"averages {accel:.0f} rad/s² ({per_kg:.0f} rad/s² per kg; M is the controller's model, without the weight). "
        f"At λ_v = 1/T_c = {deadbeat:g} 1/s the constraint is a dead-beat velocity loop on the measured q̇, and the "
        f"excess cannot pass ≈ {accel / deadbeat / limit * 100:.0f} % of q̇⁺_{j} = {limit:.3f} rad/s whatever the "
        f"fall does; 20 % would take a {mass_20:.1f} kg weight ({mass_20 * torque_per_kg:.1f} N·m on joint {j} from "
        "the weight alone, against the small actuator's 9 N·m), so at 1/T_c the issue's 20 % is out of reach "
        "for the paper's weight and for any the wrist can hold (measured below). λ_v is a free parameter of (12) "
        "(§II-C-1: 1/T_c is the common "
        f"choice, not a requirement); the main rows use λ_v = {lam:g} 1/s ({deadbeat / lam:.0f} control periods) in "
        "both rows. The overrun without τ̂e is then set by the fall itself — how far the weight drives the wrist "
        "before the compliant tasks' damping stops it — and with τ̂e the joint approaches q̇⁺ from below at the "
        "rate λ_v, kept under it by the joint friction the QP does not model, less the error of τ̂e, both "
        "divided by λ_v.", ""]


def _protocol_section(results, st, j):
    controller = ", ".join(f"{k} = {v}" for k, v in (st.get("controller") or {}).items())
    lo, hi = st["weight_mass"] - st["weight_mass_spread"], st["weight_mass"] + st["weight_mass_spread"]
    w = results["with"]["per_trial"]
    return [
        "## Protocol", "",
        "* t = 0 s: torque offsets calibrated (Kinova's candle-pose procedure); Kortex position mode holds q0; "
        f"the estimator (K_I = {st['residual_gain']:g} 1/s, F/T fused) starts from zero.",
        f"* t = {st['torque_mode_s']:g} s: start_torque_mode; qp_controller with {controller}; each row sets "
        "use_external_torque (with: true, without: false) and constraints.velocity_limit.gain.",
        f"* t = t_w = {st['weight_s']:g} s: a weight of U({lo:g}, {hi:g}) kg is caught by the tool (attach_payload); "
        f"the score window is [t_w, t_w + {st['window_s']:g} s).",
        f"* q0 = {st['initial_position']} rad + U(±{st['initial_position_spread']:g} rad) per joint, driver seed "
        f"{st['seed']} + i: trial i of both rows share q0, seed and mass.",
        f"* Joint {j}: the wrist, which the weight accelerates most relative to its limit at q0; the joint with the "
        "largest |q̇|/q̇⁺ in each trial of the with row: joint "
        f"{', '.join(str(x) for x in sorted({t['largest_ratio_joint'] for t in w if 'largest_ratio_joint' in t}))}.",
        "* Tool: lowest height above the floor in the window "
        f"{min(t['tool_min_height_m'] for t in w if 'tool_min_height_m' in t):.2f} m (no contact).", ""]
