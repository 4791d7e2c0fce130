"""Regenerate the small example bags in bags/ (run through scripts/record_bags).

Each bag is one lockstep run of the whole graph (gen3_driver, wrench_publisher, torque_estimator,
qp_controller) on a timed scenario, recorded by ``bag_record --compress`` through the
experiments' :class:`~kinova_safe_compliance.experiments.trial.TrialRunner`; only the topics a
reader of the bag needs are kept, so each stays under 2 MB. After recording, the offline replay
must reproduce the recorded τ̂e bit for bit, and the script writes ``bags/manifest.yaml``
(counts, the replay check, RMSEs of τ̂e and r against the simulation's true external torque),
which test/bags/test_committed_bags.py checks against the bags.

``table1_trial`` is trial 0 of the table1 experiment itself: ``experiments.table1.run`` with one
trial and the settings of config/experiments.yaml; what that run reported for the trial (its
scores: RMSE of the residual-only and the fused force, ...) is kept next to the bag in
``bags/table1_trial.results.json``, and the test recomputes it from the bag.

Usage: scripts/record_bags [--only NAME ...] [--out DIR]   (DIR default: bags/; existing bags of
the same name are replaced only once the new one is complete).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import yaml

from kinova_safe_compliance.bags import bag_topics, read_bag
from kinova_safe_compliance.bags.replay import (
    compare_with_recorded,
    estimator_fingerprint,
    estimator_parameters,
    replay_estimator,
)
from kinova_safe_compliance.experiments import table1
from kinova_safe_compliance.experiments.context import ExperimentContext
from kinova_safe_compliance.experiments.processes import RosEnvironment, default_domain_id
from kinova_safe_compliance.experiments.report import write_json
from kinova_safe_compliance.experiments.settings import load_settings
from kinova_safe_compliance.experiments.trial import Trial, TrialRunner

__all__ = ["main"]

ROOT = Path(__file__).resolve().parents[2]  # the source tree: bags/ is committed there
JS, WRENCH, TAU = "/gen3/joint_states", "/ft_sensor/wrench", "/torque_estimator/external_torque"
R, EE, CMD = "/torque_estimator/residual", "/torque_estimator/ee_wrench", "/gen3/joint_command"
TRUTH, FT_TRUTH = "/sim/external_torque", "/sim/ft_wrench"

# A compliant controller (γ = 1, a soft pose task), and the Fig. 2 pose: the tool face up, so a
# dropped weight lands on the F/T sensor.
COMPLIANT = {"tasks.ee_pose.gamma": 1.0, "tasks.posture.gamma": 1.0,
             "tasks.ee_pose.stiffness": [25.0] * 6, "tasks.ee_pose.damping": [10.0] * 6}
FIG2_Q0 = [0.0, 0.0, 3.14159265, -1.6, 0.0, 1.6, 1.57079633]
TABLE1_RESULTS = "table1_trial.results.json"  # next to the bag: what the experiment reported

BAGS = {
    "table1_trial": dict(
        experiment="table1",
        what="Table I trial 0 of the table1 experiment (scripts/reproduce table1, config/experiments.yaml): torque "
             "offsets calibrated and a 1.25 kg payload attached at t = 0, position hold for 1 s (the residual "
             "settles, K_I = 10), then torque mode with the compliant controller of the table1 settings (gamma 1, "
             "pose stiffness 100 1/s^2): the arm falls under the payload; scored over the 1 s fall window. The "
             "experiment's scores of this trial are in table1_trial.results.json."),
    "impact_ki_0.5": dict(
        what="Fig. 2 left: a 1.25 kg weight dropped from 0.1 m onto the tool (sensor) at t = 0.5 s, arm held in "
             "position mode, K_I = 0.5: the residual is far too slow for the impact; the fused estimate follows "
             "the F/T sensor through its high-pass.",
        scenario=[{"t": 0.5, "action": "drop_weight", "mass": 1.25, "height": 0.1},
                  {"t": 2.0, "action": "end"}],
        parameters={"gen3_driver": {"initial_position": FIG2_Q0}, "torque_estimator": {"residual_gain": 0.5}},
        topics=[JS, WRENCH, TAU, R, EE, TRUTH, FT_TRUTH]),
    "impact_ki_10": dict(
        what="Fig. 2 right: the same drop with K_I = 10: the residual catches up within ~0.3 s; fused and raw "
             "F/T agree through the impact.",
        scenario=[{"t": 0.5, "action": "drop_weight", "mass": 1.25, "height": 0.1},
                  {"t": 2.0, "action": "end"}],
        parameters={"gen3_driver": {"initial_position": FIG2_Q0}, "torque_estimator": {"residual_gain": 10.0}},
        topics=[JS, WRENCH, TAU, R, EE, TRUTH, FT_TRUTH]),
    "gamma_switch": dict(
        what="gamma switching: 1.25 kg payload, torque mode at 0.1 s with tasks.posture.gamma = 0 (the posture "
             "task resists tau_hat_e), pose task stiff (gamma 0); a 15 N push on the forearm at 0.8-1.1 s; "
             "tasks.posture.gamma set to 1 through the parameter service (/qp_controller/set_parameters) when the "
             "simulation clock passes 1.3 s (ramped over 0.2 s); the same push at 1.8-2.1 s, now yielded to in "
             "the null space.",
        scenario=[{"t": 0.0, "action": "attach_payload", "mass": 1.25},
                  {"t": 0.1, "action": "start_torque_mode"},
                  {"t": 0.8, "action": "apply_wrench", "body": "forearm_link", "force": [0.0, 15.0, 0.0],
                   "duration": 0.3},
                  {"t": 1.8, "action": "apply_wrench", "body": "forearm_link", "force": [0.0, 15.0, 0.0],
                   "duration": 0.3},
                  {"t": 2.5, "action": "end"}],
        parameters={"qp_controller": {"tasks.posture.gamma": 0.0, "tasks.ee_pose.gamma": 0.0}},
        switch={"t": 1.3, "node": "qp_controller", "name": "tasks.posture.gamma", "value": 1.0},
        topics=[JS, WRENCH, TAU, CMD, TRUTH]),
    "velocity_limit": dict(
        what="Table II-like velocity-limit trial: torque mode at 0.2 s with a compliant pose task (gamma = 1, "
             "stiffness 25), the QP's velocity limit at 30 % of the joint speed limits (24 deg/s joints 1-4, "
             "21 deg/s 5-7), and a 1.25 kg weight dropped from 0.1 m onto the tool at 0.4 s: the impact drives "
             "joints 2, 4 and 6 to the limit, which holds (within a few %) because tau_hat_e is in the QP. "
             "/qp_controller/status shows the active constraints.",
        scenario=[{"t": 0.2, "action": "start_torque_mode"},
                  {"t": 0.4, "action": "drop_weight", "mass": 1.25, "height": 0.1},
                  {"t": 1.6, "action": "end"}],
        parameters={"gen3_driver": {"initial_position": FIG2_Q0},
                    "qp_controller": {**COMPLIANT, "constraints.velocity_limit.fraction": 0.3}},
        topics=[JS, WRENCH, TAU, CMD, TRUTH, "/qp_controller/status"]),
}


class _CompressedRunner(TrialRunner):
    """TrialRunner whose recorder compresses and notes how the bag was made."""

    custom: dict = {}

    def _recorder_args(self, trial, bag):
        args = super()._recorder_args(trial, bag) + ["--compress"]
        return args + ["--custom-data", *(f"{k}={v}" for k, v in self.custom.items())]


def _switch_gamma(domain: int, switch: dict, done: threading.Event, log: dict) -> None:
    """Call the node's set_parameters once the simulation clock passes switch['t']."""
    import rclpy
    from rcl_interfaces.srv import SetParameters
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.qos import qos_profile_sensor_data
    from rosgraph_msgs.msg import Clock

    context = Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node("record_bags_switch", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    now = [0.0]
    node.create_subscription(Clock, "/clock", lambda m: now.__setitem__(0, m.clock.sec + m.clock.nanosec * 1e-9),
                             qos_profile_sensor_data)
    client = node.create_client(SetParameters, f"/{switch['node']}/set_parameters")
    try:
        while not done.is_set() and now[0] < switch["t"]:
            executor.spin_once(timeout_sec=0.001)
        if done.is_set():
            return
        log["requested_at_sim_s"] = now[0]
        parameter = Parameter(switch["name"], value=switch["value"]).to_parameter_msg()
        request = SetParameters.Request(parameters=[parameter])
        future = client.call_async(request)
        while not done.is_set() and not future.done():
            executor.spin_once(timeout_sec=0.001)
        if future.done():
            log["answered_at_sim_s"] = now[0]
            log["successful"] = bool(future.result().results[0].successful)
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)


def _rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((a - b) ** 2)))


def summarize(bag: Path) -> dict:
    """What the manifest records of a bag (and the test recomputes)."""
    counts = {topic: n for topic, (_, n) in bag_topics(bag).items()}
    data = read_bag(bag, [t for t in (TAU, R, TRUTH, JS) if t in counts])
    out = {"counts": counts}
    js = data[JS]
    out["duration_s"] = round(float((js.stamp_ns[-1] - js.stamp_ns[0]) * 1e-9), 3)
    out["max_abs_joint_velocity_rad_s"] = [round(float(x), 6) for x in np.max(np.abs(js.values["velocity"]), axis=0)]
    if TRUTH in data:
        truth = dict(zip(data[TRUTH].stamp_ns.tolist(), data[TRUTH].values["effort"]))
        for name, topic in (("tau_hat_e", TAU), ("residual", R)):
            if topic in data:
                rows = [(e, truth[s]) for s, e in zip(data[topic].stamp_ns.tolist(), data[topic].values["effort"])
                        if s in truth]
                est, ref = np.array([r[0] for r in rows]), np.array([r[1] for r in rows])
                out[f"rmse_{name}_vs_truth_Nm"] = round(_rmse(est, ref), 9)
    return out


def _experiment_trial(name: str, spec: dict, tmp: Path, runner: _CompressedRunner) -> tuple[Path, dict, dict]:
    """Run trial 0 of ``spec['experiment']`` through the experiment's own ``run`` (one trial).

    Returns:
        (its bag, the spec completed with the trial's scenario, parameters and topics, what the
        experiment reported for the trial: its settings and the trial's row of results.json).
    """
    settings, run = load_settings(spec["experiment"], trials=1)
    trial = table1.plan_trial(settings, 0)
    ctx = ExperimentContext(spec["experiment"], settings, {**run, "keep_bags": "all"}, tmp / "run", runner,
                            progress=False)
    results, _ = table1.run(ctx)
    if results["failed"]:
        raise SystemExit(f"record_bags: {name}: the {spec['experiment']} trial failed: {results['failed']}")
    reported = {"experiment": spec["experiment"], "trial": trial.name, "bag": name,
                "made_by": f"scripts/record_bags: kinova_safe_compliance.experiments.{spec['experiment']}.run, "
                           "one trial, settings of config/experiments.yaml",
                "settings": settings, "per_trial": results["per_trial"][0],
                "ratio_fused_to_residual": results["ratio_fused_to_residual"]}
    spec = {**spec, "scenario": list(trial.scenario), "parameters": trial.parameters, "topics": list(trial.topics)}
    # The bag of the attempt that succeeded: the trial's own directory, or attempt_<k>/ after a retry.
    bags = sorted(ctx.trial_dir(trial.name).glob("**/bag/metadata.yaml"), key=lambda p: len(p.parts))
    return bags[-1].parent, spec, reported


def record(name: str, spec: dict, out_dir: Path, runner: _CompressedRunner, domain: int) -> dict:
    if "experiment" in spec:  # the trial's scenario and parameters come from the experiment's settings
        settings, _ = load_settings(spec["experiment"], trials=1)
        planned = table1.plan_trial(settings, 0)
        spec = {**spec, "scenario": list(planned.scenario), "parameters": planned.parameters}
    runner.custom = {"bag": name, "made_by": "scripts/record_bags", "scenario": yaml.safe_dump(spec["scenario"],
                     default_flow_style=True).strip(), "parameters": yaml.safe_dump(spec["parameters"],
                     default_flow_style=True).strip()}
    done, switch_log, reported = threading.Event(), {}, None
    thread = None
    if "switch" in spec:
        thread = threading.Thread(target=_switch_gamma, args=(domain, spec["switch"], done, switch_log), daemon=True)
        thread.start()
    with tempfile.TemporaryDirectory(prefix=f"record_{name}_") as tmp:
        start = time.monotonic()
        try:
            if "experiment" in spec:
                bag, spec, reported = _experiment_trial(name, spec, Path(tmp), runner)
            else:
                trial = Trial(name, tuple(spec["scenario"]), spec["parameters"], tuple(spec["topics"]))
                bag = runner.run(trial, Path(tmp)).bag
        finally:
            done.set()
            if thread is not None:
                thread.join(timeout=10)
        wall = time.monotonic() - start
        params = estimator_parameters(None, {"sync_timeout_s": 0.5, **spec["parameters"].get("torque_estimator", {})})
        report = compare_with_recorded(bag, replay_estimator(bag, params))[TAU]
        if not report["identical"] == report["recorded"] == report["replayed"]:
            raise SystemExit(f"record_bags: {name}: the offline replay does not reproduce the recorded τ̂e: {report}")
        target = out_dir / name
        staged = out_dir / f".{name}.new"
        shutil.rmtree(staged, ignore_errors=True)
        shutil.copytree(bag, staged)
        shutil.rmtree(target, ignore_errors=True)
        staged.rename(target)
    if reported is not None:
        write_json(out_dir / TABLE1_RESULTS, reported)
    entry = {"what": spec["what"], "scenario": spec["scenario"], "parameters": spec["parameters"],
             "topics": spec["topics"], "wall_time_s": round(wall, 1),
             "size_bytes": sum(p.stat().st_size for p in target.iterdir()),
             "replay_bit_for_bit": f"{report['identical']} of {report['recorded']} {TAU} messages",
             "estimator_fingerprint": estimator_fingerprint(),
             **summarize(target)}
    if reported is not None:
        entry["experiment_results"] = TABLE1_RESULTS
    if "switch" in spec:
        entry["switch"] = {**spec["switch"], **switch_log}
        if not switch_log.get("successful"):
            raise SystemExit(f"record_bags: {name}: the parameter switch failed: {switch_log}")
    return entry


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="record_bags", description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", nargs="+", choices=list(BAGS), default=list(BAGS))
    parser.add_argument("--out", type=Path, default=ROOT / "bags")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    domain = default_domain_id()  # the caller's ROS_DOMAIN_ID, else a free one
    os.environ.update(RosEnvironment(domain).variables())  # this process's switch node joins the run
    runner = _CompressedRunner(RosEnvironment(domain), timeout_s=300.0, retries=1)
    manifest_path = args.out / "manifest.yaml"
    manifest = yaml.safe_load(manifest_path.read_text()) if manifest_path.is_file() else {}
    manifest = manifest or {}
    for name in args.only:
        print(f"record_bags: {name} ...", flush=True)
        manifest[name] = record(name, BAGS[name], args.out, runner, domain)
        e = manifest[name]
        print(f"record_bags: {name}: {e['size_bytes'] / 1e6:.2f} MB, {e['duration_s']} s, "
              f"{e['replay_bit_for_bit']} replayed bit for bit, wall {e['wall_time_s']} s", flush=True)
        manifest_path.write_text("# Written by scripts/record_bags: what each bag holds; "
                                 "test/bags/test_committed_bags.py checks it.\n"
                                 + yaml.safe_dump(dict(sorted(manifest.items())), sort_keys=False, width=110,
                                                default_flow_style=None))
    return 0


if __name__ == "__main__":
    sys.exit(main())
