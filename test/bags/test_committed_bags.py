"""The example bags in bags/: the offline replay reproduces their τ̂e bit for bit, and they hold what
bags/manifest.yaml (written by scripts/record_bags) says, RMSEs included.

Bit for bit holds for the estimator code that recorded a bag; the manifest keeps that code's
fingerprint (its exact outputs on a fixed input). After a change of the core's arithmetic the
replay must still agree to rounding (1e-9 N.m), and re-recording (scripts/record_bags) restores
the bit-for-bit check.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from kinova_safe_compliance.bags import bag_topics, read_bag
from kinova_safe_compliance.bags.replay import (
    compare_with_recorded,
    estimator_fingerprint,
    estimator_parameters,
    is_lockstep,
    replay_estimator,
)

BAGS = Path(__file__).resolve().parents[2] / "bags"
MANIFEST = yaml.safe_load((BAGS / "manifest.yaml").read_text()) if (BAGS / "manifest.yaml").is_file() else {}
TAU, R, TRUTH = "/torque_estimator/external_torque", "/torque_estimator/residual", "/sim/external_torque"


def test_every_bag_is_described_and_small():
    on_disk = sorted(p.name for p in BAGS.iterdir() if (p / "metadata.yaml").is_file())
    assert on_disk and on_disk == sorted(MANIFEST)
    readme = (BAGS / "README.md").read_text()
    for name in on_disk:
        assert f"`{name}`" in readme, name
        size = sum(p.stat().st_size for p in (BAGS / name).iterdir())
        assert size < 2_000_000, (name, size)


@pytest.mark.parametrize("name", sorted(MANIFEST))
def test_replay_reproduces_the_recorded_estimate_bit_for_bit(name):
    bag = BAGS / name
    entry = MANIFEST[name]
    assert {t: n for t, (_, n) in bag_topics(bag).items()} == entry["counts"]
    assert is_lockstep(bag)
    params = estimator_parameters(None, {"sync_timeout_s": 0.5, **entry["parameters"].get("torque_estimator", {})})
    result = replay_estimator(bag, params)
    report = compare_with_recorded(bag, result)
    same_code = estimator_fingerprint() == entry["estimator_fingerprint"]
    for topic, r in report.items():
        assert r["recorded"] == r["replayed"] == entry["counts"][topic] and r["missing"] == 0, (topic, r)
        if same_code:  # the estimator that recorded the bag: every message bit for bit
            assert r["identical"] == r["recorded"], (topic, r)
        else:  # its arithmetic changed since (the fingerprint says): equal to rounding; re-record
            print(f"{name}: estimator changed since recording (scripts/record_bags to re-record); "
                  f"{topic}: {r['identical']} of {r['recorded']} bit for bit, max |difference| {r['max_abs_diff']:.2g}")
            assert r["max_abs_diff"] < 1e-9, (topic, r)
    assert result.counters["sync_missed"] == 0


@pytest.mark.parametrize("name", sorted(MANIFEST))
def test_numbers_recomputed_from_the_bag_match_the_manifest(name):
    entry = MANIFEST[name]
    bag = BAGS / name
    topics = [t for t in (TAU, R, TRUTH, "/gen3/joint_states") if t in entry["counts"]]
    data = read_bag(bag, topics)
    velocity = np.max(np.abs(data["/gen3/joint_states"].values["velocity"]), axis=0)
    np.testing.assert_allclose(velocity, entry["max_abs_joint_velocity_rad_s"], rtol=0, atol=1e-6)
    truth = dict(zip(data[TRUTH].stamp_ns.tolist(), data[TRUTH].values["effort"]))
    for key, topic in (("rmse_tau_hat_e_vs_truth_Nm", TAU), ("rmse_residual_vs_truth_Nm", R)):
        if topic not in data:
            continue
        est = data[topic].values["effort"]
        ref = np.array([truth[s] for s in data[topic].stamp_ns.tolist()])
        assert np.sqrt(np.mean((est - ref) ** 2)) == pytest.approx(entry[key], abs=1e-8)


def test_what_the_bags_show():
    """The claims of bags/README.md, checked on the bags."""
    if "table1_trial" in MANIFEST:  # the fused estimate beats the residual while the arm falls
        t1 = MANIFEST["table1_trial"]
        assert t1["rmse_tau_hat_e_vs_truth_Nm"] < t1["rmse_residual_vs_truth_Nm"]
        q = read_bag(BAGS / "table1_trial", ["/gen3/joint_states"])["/gen3/joint_states"].values["position"]
        moved = np.abs(q[-1] - q[999])  # since the switch to torque mode at 1 s: the arm fell
        assert moved[5] > 0.3 and moved[3] > 0.05, moved  # mostly about the wrist (joint 6) and elbow (joint 4)
    if "velocity_limit" in MANIFEST:  # the QP velocity limit (30 % of 80 / 70 deg/s) holds
        limit = np.radians([24.0] * 4 + [21.0] * 3)
        v = np.array(MANIFEST["velocity_limit"]["max_abs_joint_velocity_rad_s"])
        assert np.all(v <= limit * 1.1), v / limit
        assert np.max(v / limit) > 0.5  # and the drop drove a joint toward it
    if "gamma_switch" in MANIFEST:
        assert MANIFEST["gamma_switch"]["switch"]["successful"] is True


def test_table1_scores_recomputed_from_the_bag_match_what_the_experiment_reported():
    """table1_trial is trial 0 of the table1 experiment; scripts/record_bags kept what the experiment reported
    for it (results.json's row) next to the bag. The experiment's own loading and scoring, run on the
    committed bag with the stored settings, give those numbers again."""
    from kinova_safe_compliance.dynamics import Gen3Dynamics
    from kinova_safe_compliance.experiments.signals import load_estimator_record
    from kinova_safe_compliance.experiments.table1 import score_record

    path = BAGS / MANIFEST["table1_trial"]["experiment_results"]
    stored = json.loads(path.read_text())
    reported = stored["per_trial"]
    metrics, _ = score_record(load_estimator_record(BAGS / stored["bag"]), stored["settings"], Gen3Dynamics())
    for key in ("rmse_residual", "rmse_fused"):  # Table I's two columns [N]
        assert metrics[key] == pytest.approx(reported[key], rel=1e-9, abs=1e-12), key
    shared = [key for key in metrics if key in reported]
    assert len(shared) >= 10, shared
    for key in shared:
        assert metrics[key] == pytest.approx(reported[key], rel=1e-9, abs=1e-12), key
    assert reported["rmse_fused"] < reported["rmse_residual"]  # the trial shows what Table I shows
