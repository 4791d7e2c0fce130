"""A lockstep trial in which a wall-clock timeout decided something is reported, not scored."""

from __future__ import annotations

import pytest

from kinova_safe_compliance.bags import TYPESTORE, BagWriter, qos_profile
from kinova_safe_compliance.experiments.exactness import final_counters, lockstep_problems
from kinova_safe_compliance.experiments.trial import Trial, TrialError, TrialRunner

from ..conftest import session_ros_environment

SCENARIO = ({"t": 0.0, "action": "attach_payload", "mass": 1.25},
            {"t": 0.1, "action": "start_torque_mode"},
            {"t": 0.5, "action": "end"})


def _diagnostics_bag(path, statuses: list[list[tuple[str, dict]]]):
    t = TYPESTORE.types
    writer = BagWriter(path)
    writer.add_topic("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray", qos_profile("reliable", depth=10))
    for k, array in enumerate(statuses):
        msg = t["diagnostic_msgs/msg/DiagnosticArray"](
            header=t["std_msgs/msg/Header"](stamp=t["builtin_interfaces/msg/Time"](sec=k, nanosec=0), frame_id=""),
            status=[t["diagnostic_msgs/msg/DiagnosticStatus"](
                level=0, name=name, message="", hardware_id="",
                values=[t["diagnostic_msgs/msg/KeyValue"](key=key, value=value) for key, value in values.items()])
                for name, values in array])
        writer.write("/diagnostics", k * 1_000_000_000,
                     bytes(TYPESTORE.serialize_cdr(msg, "diagnostic_msgs/msg/DiagnosticArray")))
    return writer.close()


def test_the_last_status_of_each_node_decides(tmp_path):
    clean = {"gen3_driver": {"missed_ticks": "0"}, "torque_estimator": {"sync_missed": "0"},
             "qp_controller": {"sync_missed": "0", "external_torque_stale": "0"}}
    early_miss = [[("qp_controller", {"sync_missed": "3", "external_torque_stale": "0"})],
                  [(name, values) for name, values in clean.items()]]
    bag = _diagnostics_bag(tmp_path / "clean", early_miss)
    assert final_counters(bag)["qp_controller"]["sync_missed"] == "0"
    assert lockstep_problems(bag) == []
    late_miss = [list(clean.items()), [("torque_estimator", {"sync_missed": "2"}),
                                       ("qp_controller", {"sync_missed": "0", "external_torque_stale": "7"})]]
    assert lockstep_problems(_diagnostics_bag(tmp_path / "late", late_miss)) == [
        "torque_estimator: sync_missed = 2", "qp_controller: external_torque_stale = 7"]
    missing = [[("gen3_driver", {"missed_ticks": "0"})]]
    assert lockstep_problems(_diagnostics_bag(tmp_path / "missing", missing)) == [
        "torque_estimator: no diagnostics recorded", "qp_controller: no diagnostics recorded"]


@pytest.mark.integration  # starts a process
@pytest.mark.slow
@pytest.mark.timeout(240)
def test_a_trial_whose_controller_timed_out_fails_and_a_clean_one_passes(tmp_path):
    runner = TrialRunner(session_ros_environment(), timeout_s=100.0, retries=0)
    clean = runner.run(Trial("clean", SCENARIO, {}, ("/gen3/joint_states",)), tmp_path / "clean")
    counters = final_counters(clean.bag)
    assert int(counters["qp_controller"]["sync_matched"]) >= 400  # every tick paired, and counted
    # A wait of 1 µs for the matching τ̂e: the controller goes on without it whenever its flush
    # timer runs (an executor turn, every 20 ms) while a joint state waits. With the compiled
    # cores τ̂e comes within tens of µs, so few turns find one waiting: the trial runs 5 s, not
    # 0.5, so that it holds hundreds of turns.
    longer = (*SCENARIO[:-1], {"t": 5.0, "action": "end"})
    forced = Trial("forced", longer, {"qp_controller": {"sync_timeout_s": 1e-6}}, ("/gen3/joint_states",))
    with pytest.raises(TrialError, match=r"lockstep not exact .*qp_controller: sync_missed = [1-9]"):
        runner.run(forced, tmp_path / "forced")
