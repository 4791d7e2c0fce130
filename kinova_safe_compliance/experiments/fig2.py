"""``fig2``: the paper's Fig. 2 in simulation — a weight dropped onto the sensor, K_I = 0.5 and 10.

Protocol of each run (one per K_I, same driver seed; times in simulation seconds):

* t = 0: the torque offsets are calibrated as in table1 (``calibrate_torque_offsets``); the
  arm holds q0 (tool face up) in Kortex position mode for the whole run; the estimator starts
  from zero with gain K_I;
* t = ``drop_time_s``: a ``weight_mass`` sphere is released ``drop_height_m`` above the tool; it
  hits the plate (an impact of ~10 ms), bounces and comes to rest on it;
* t = ``lift_time_s``: a hand lifts it off: ``lift_force`` (world axes) on the weight for
  ``lift_duration_s``, so it leaves the tool sideways and falls beside the arm;
* t = ``end_time_s``: end.

Plotted, as an end-effector force on the loaded axis of ft_frame (the one whose true force
changes most when the weight rests): the raw F/T reading (``/ft_sensor/wrench``, with its noise
and untared bias), (Jᵀ)⁺r, (Jᵀ)⁺τ_filtered, the fused (Jᵀ)⁺τ̂e (``/torque_estimator/ee_wrench``),
and the true force (``/sim/ft_wrench``) dashed. r and τ_filtered are mapped with the estimator's
own mapping at the measured q (:func:`~kinova_safe_compliance.experiments.signals.ee_wrenches`).
"""

from __future__ import annotations

import datetime
import functools

import numpy as np

from kinova_safe_compliance.experiments import analysis, plots
from kinova_safe_compliance.experiments.context import ExperimentContext, node_parameters
from kinova_safe_compliance.experiments.report import fmt, markdown_table, reality_gap_rows
from kinova_safe_compliance.experiments.signals import ESTIMATOR_TOPICS, ee_wrenches, load_estimator_record
from kinova_safe_compliance.experiments.table1 import calibration
from kinova_safe_compliance.experiments.trial import Trial

__all__ = ["DESCRIPTION", "plan_trial", "run", "score_record", "score_trial"]

DESCRIPTION = "Fig. 2: r, filtered F/T, fused and raw F/T when a weight is dropped on the sensor, K_I = 0.5 and 10"
_REST_S = 1.0      # [s] windows where a level is measured: before the drop, before the lift, at the end
                   #     (at most half of the interval they end, so a short run's windows never overlap)
_IMPACT_S = 0.5    # [s] window after the drop where the impact peak is looked for
_SETTLED = 5.0     # [-] K_I × rest time after which r counts as settled (e^-5 < 1 % of the step)
_AXES = "xyz"


def plan_trial(settings: dict, gain: float) -> Trial:
    """The run with residual gain ``gain`` [1/s] (see the module docstring)."""
    scenario = calibration(settings) + (
        {"t": float(settings["drop_time_s"]), "action": "drop_weight", "mass": float(settings["weight_mass"]),
         "height": float(settings["drop_height_m"])},
        {"t": float(settings["lift_time_s"]), "action": "apply_wrench", "body": "weight",
         "force": [float(x) for x in settings["lift_force"]], "duration": float(settings["lift_duration_s"])},
        {"t": float(settings["end_time_s"]), "action": "end"},
    )
    parameters = node_parameters(
        settings,
        driver={"seed": int(settings["seed"]), "initial_position": [float(x) for x in settings["initial_position"]]},
        estimator={"residual_gain": float(gain)})
    return Trial(f"ki_{gain:g}", scenario, parameters, ESTIMATOR_TOPICS)


def _windows(t, settings) -> dict:
    drop, lift, end = (float(settings[k]) for k in ("drop_time_s", "lift_time_s", "end_time_s"))

    def rest(until, since):
        length = min(_REST_S, (until - since) / 2)
        return analysis.window_mask(t, until - length, length)

    return {"before": rest(drop, 0.0), "loaded": rest(lift, drop), "after": rest(end, lift),
            "impact": analysis.window_mask(t, drop, _IMPACT_S),
            "scored": analysis.window_mask(t, drop, end - drop)}


def score_record(record, settings: dict, gain: float, dynamics) -> tuple[dict, dict]:
    """(numbers, plotted series) of one run."""
    mapped = ee_wrenches(dynamics, record.q, record.v, {"residual": record.r, "filtered": record.tau_filtered})
    forces = {"truth": record.truth[:, :3], "ft_raw": record.sensor[:, :3], "residual": mapped["residual"][:, :3],
              "filtered": mapped["filtered"][:, :3], "fused": record.ee_wrench[:, :3]}
    w = _windows(record.t, settings)
    truth = forces["truth"]
    axis = int(np.argmax(np.abs(truth[w["loaded"]].mean(axis=0) - truth[w["before"]].mean(axis=0))))
    level = {name: {k: float(f[w[k], axis].mean()) for k in ("before", "loaded", "after")} for name, f in forces.items()}
    step = level["truth"]["loaded"] - level["truth"]["before"]
    lift = float(settings["lift_time_s"])
    numbers = {
        "residual_gain": gain, "loaded_axis": _AXES[axis], "true_load_n": step, "levels": level,
        "landing_time_s": _landing(record.t, truth[:, axis], level["truth"]["before"], step, float(settings["drop_time_s"])),
        "impact_peak_n": {name: analysis.peak_deviation(record.t, f[:, axis], level[name]["before"], w["impact"])[1]
                          for name, f in forces.items()},
        # After the lift the true force steps back by -step within a few ms, without the impact's
        # impulse: a clean step on which r's first-order lag (5) shows as a 63.2 % time of 1/K_I —
        # if r had settled on the weight first (5/K_I of rest), else there is no level to start from.
        "residual_lift_time_constant_s": _rise(record.t, forces["residual"][:, axis], lift,
                                               level["residual"]["loaded"], -step)
        if (lift - float(settings["drop_time_s"])) * gain >= _SETTLED else None,
        "fused_lift_time_constant_s": _rise(record.t, forces["fused"][:, axis], lift, level["fused"]["loaded"], -step),
        "time_constant_s": 1.0 / gain,
        "rmse_n": {name: analysis.rmse(forces[name], truth, w["scored"]) for name in ("residual", "fused", "ft_raw")},
        "filtered_extreme_after_lift_n": float(_extreme(forces["filtered"][:, axis], record.t, lift)),
    }
    return numbers, {"t": record.t, "axis": axis, "load": step, **{k: v[:, axis] for k, v in forces.items()}}


def _landing(t, y, before, step, start):
    """First time after ``start`` at which the true force covers half the static load."""
    try:
        return start + analysis.rise_time(t, y, start, before, before + step, fraction=0.5)
    except analysis.AnalysisError:
        return None


def _rise(t, y, start, before, step):
    """Time after ``start`` for y to cover 63.2 % of ``step`` from ``before``; None if never."""
    try:
        return analysis.rise_time(t, y, start, before, before + step)
    except analysis.AnalysisError:
        return None


def _extreme(y, t, start):
    """The value farthest from zero after ``start`` (the filtered F/T's swing at the lift)."""
    after = y[t >= start]
    return after[np.argmax(np.abs(after))]


def score_trial(settings: dict, gains: list, bag, index: int) -> tuple[dict, dict]:
    """(numbers, plotted series) of the run at K_I = ``gains[index]``; a module function, so that a
    worker process can score the run it made."""
    from kinova_safe_compliance.dynamics import Gen3Dynamics  # Pinocchio: a few ms to build

    return score_record(load_estimator_record(bag), settings, gains[index], Gen3Dynamics())


def run(ctx: ExperimentContext) -> tuple[dict, str]:
    """Both runs, the figure and the numbers; (results, report Markdown)."""
    settings = ctx.settings
    gains = [float(g) for g in settings["residual_gains"]]
    score = functools.partial(score_trial, settings, gains)
    outcomes = ctx.run_trials([plan_trial(settings, g) for g in gains], score, keep=set(range(len(gains))))
    failed = [o for o in outcomes if not o.ok]
    if failed:
        raise analysis.AnalysisError("fig2 needs every run; failed: " + "; ".join(f"{o.name}: {o.error}" for o in failed))
    figure = _figure(ctx, gains, {o.index: o.series for o in outcomes})
    results = {"experiment": "fig2", "runs": [o.metrics for o in outcomes],
               "wall_time_s": {"total": sum(o.wall_time_s for o in outcomes),
                               "per_run": [o.wall_time_s for o in outcomes]},
               "settings": settings, "figure": figure,
               "created": datetime.datetime.now().isoformat(timespec="seconds")}
    return results, render_report(ctx, results)


def _figure(ctx, gains, series) -> str:
    import matplotlib.pyplot as plt

    settings = ctx.settings
    drop = float(settings["drop_time_s"])
    fig, axs = plt.subplots(2, len(gains), figsize=(7 * len(gains), 8.5), squeeze=False,
                            gridspec_kw={"height_ratios": [3, 2]}, layout="constrained")
    for col, gain in enumerate(gains):
        s = series[col]
        label = f"f_{_AXES[s['axis']]} [N] (ft_frame)"
        curves = {"ft_raw": (s["ft_raw"], "raw F/T (/ft_sensor/wrench)"), "residual": (s["residual"], "residual (J^T)+ r"),
                  "filtered": (s["filtered"], "filtered F/T (J^T)+ tau_filtered"),
                  "fused": (s["fused"], "our method (J^T)+ tau_hat_e"), "truth": (s["truth"], "true force")}
        shown = s["t"] >= float(settings["plot_from_s"])
        plots.estimator_panel(axs[0, col], s["t"][shown], {k: (y[shown], n) for k, (y, n) in curves.items()},
                              f"K_I = {gain:g} 1/s", label)
        _clip_to_levels(axs[0, col], s, shown)
        zoom = (s["t"] >= drop - 0.05) & (s["t"] < drop + 0.4)
        plots.estimator_panel(axs[1, col], s["t"][zoom], {k: (y[zoom], n) for k, (y, n) in curves.items()},
                              f"K_I = {gain:g} 1/s: the impact (full scale)", label)
    handles, labels = axs[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside upper center", ncol=len(labels), fontsize=9)
    path = plots.save(fig, ctx.out / "fig2_weight_drop.png")
    return path.name


def _clip_to_levels(ax, s, shown):
    """y-limits that hold every curve except during the impact spike — the samples where the true
    force exceeds twice the weight's static load (~10 ms, shown full scale in the panel below) —
    so that the spike does not flatten the slow dynamics the figure is about."""
    keep = shown & (np.abs(s["truth"]) <= 2.0 * abs(s["load"]))
    values = np.concatenate([s[k][keep] for k in ("truth", "ft_raw", "residual", "filtered", "fused")])
    lo, hi = min(values.min(), -0.2), max(values.max(), 0.2)
    margin = 0.08 * (hi - lo)
    ax.set_ylim(lo - margin, hi + margin)


def _error(run: dict, name: str, window: str) -> float:
    """Mean error of one signal against the truth on the loaded axis in a rest window [N]."""
    return run["levels"][name][window] - run["levels"]["truth"][window]


def render_report(ctx, results: dict) -> str:
    """report.md of a fig2 run (numbers only from ``results``)."""
    st, runs = ctx.settings, results["runs"]
    heads = [""] + [f"K_I = {r['residual_gain']:g} 1/s" for r in runs]

    def row(label, get, digits=2):
        return [label] + [fmt(get(r), digits) for r in runs]

    lines = [
        "# fig2 — a weight dropped onto the F/T sensor (simulation)", "",
        f"Run {results['created']}; wall time {results['wall_time_s']['total']:.0f} s for {len(runs)} runs.", "",
        f"![Fig. 2]({results['figure']})", "",
        "Top: the whole run (the y-axis leaves out the ~10 ms impact spike, where the true force exceeds twice "
        "the weight's load; it is in full scale below). "
        "Colours as in the paper: raw F/T yellow, residual green, filtered F/T red, our method blue; the true "
        "force dashed black.", "",
        "## Numbers (loaded axis of ft_frame)", "",
        markdown_table(heads, [
            ["loaded axis"] + [f"f_{r['loaded_axis']}" for r in runs],
            row("true static load of the weight [N]", lambda r: r["true_load_n"]),
            row("true impact peak [N]", lambda r: r["impact_peak_n"]["truth"], 1),
            row("raw F/T impact peak [N]", lambda r: r["impact_peak_n"]["ft_raw"], 1),
            row("fused impact peak [N]", lambda r: r["impact_peak_n"]["fused"], 1),
            row("residual impact peak [N]", lambda r: r["impact_peak_n"]["residual"], 1),
            row("weight lands at t [s]", lambda r: r["landing_time_s"], 3),
            row("1/K_I [s]", lambda r: r["time_constant_s"], 3),
            row("after the lift: residual's 63.2 % time [s]", lambda r: r["residual_lift_time_constant_s"], 3),
            row("after the lift: fused estimate's 63.2 % time [s]", lambda r: r["fused_lift_time_constant_s"], 3),
            row("error before the drop: raw F/T (its untared bias) [N]", lambda r: _error(r, "ft_raw", "before")),
            row("error before the drop: residual [N]", lambda r: _error(r, "residual", "before")),
            row("error before the drop: fused [N]", lambda r: _error(r, "fused", "before")),
            row("error just before the lift (weight at rest): residual [N]", lambda r: _error(r, "residual", "loaded")),
            row("error just before the lift (weight at rest): fused [N]", lambda r: _error(r, "fused", "loaded")),
            row("filtered F/T, largest swing after the lift [N]", lambda r: r["filtered_extreme_after_lift_n"]),
            row("RMSE from the drop to the end, residual [N]", lambda r: r["rmse_n"]["residual"]),
            row("RMSE from the drop to the end, fused [N]", lambda r: r["rmse_n"]["fused"]),
            row("RMSE from the drop to the end, raw F/T [N]", lambda r: r["rmse_n"]["ft_raw"]),
        ]), "",
        "Levels and errors are means over 1 s (at most half the interval) before the drop and before the lift, "
        "on the loaded axis, against the true force. The lift removes the load within a few ms and without an "
        "impulse, so the time each estimate takes to cover 63.2 % of that step measures its dynamics: 1/K_I for "
        "the residual (eq. (5)), the sensor's for the fused estimate (— where r had not settled on the weight, "
        "K_I × rest < 5). RMSEs are on the 3-axis force against the "
        "true wrench (/sim/ft_wrench), from the drop to the end. The errors at rest are the residual's "
        "joint-torque bias and model error seen through (Jᵀ)⁺ (plus, at K_I = 0.5, what is left of the "
        "start-up transient, in which τ̂e starts at the raw F/T reading and trades its DC for r's, and of the "
        "load r has not reached yet); the fusion's high-pass passes no DC, so the fused estimate keeps the static part too "
        "(the paper: 'visible static error in both residual gain values'), while the raw F/T's own untared bias "
        "never enters it.", "",
        "## Protocol", "",
        f"* q0 = {st['initial_position']} rad, held in Kortex position mode; driver seed {st['seed']} in both runs; "
        + ("torque offsets calibrated at t = 0 (Kinova's candle-pose \"Set Offset\")." if st["calibrate_torque_offsets"]
           else "no torque-offset calibration."),
        f"* t = {st['drop_time_s']:g} s: a {st['weight_mass']:g} kg sphere released {st['drop_height_m']:g} m above the tool.",
        f"* t = {st['lift_time_s']:g} s: lifted off by {st['lift_force']} N (world axes) for {st['lift_duration_s']:g} s.",
        f"* t = {st['end_time_s']:g} s: end.", "",
        "## Reality gap used", "",
        markdown_table(["gen3_driver parameter", "value", "unit", "source"], reality_gap_rows(st.get("driver"))), "",
    ]
    return "\n".join(lines) + "\n"
