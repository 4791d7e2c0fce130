"""The in-process engine's order and pairing, with numbers: state k meets wrench k in the estimator,
the controller answers state k with τ̂e k (or k−1 with ``previous``), command k moves the
simulation from k to k+1; a step the graph could only finish on a timeout fails.

The F/T path is a stand-in here (the true wrench, stamped like the step), so that these tests are
pure; the real box and RDT client are test_ft_link.py's, the whole against the graph
test_engine_vs_graph.py's. Each check replays the engine's bag through code that pairs on its own
(``bags.replay``: the estimator's and the controller's pipelines fed in stamp order; a fresh
driver core fed the recorded commands), so a step fed in the wrong order or paired with the wrong
sample shows as a difference in the bits.
"""

import numpy as np
import pytest

from kinova_safe_compliance.bags import read_bag
from kinova_safe_compliance.bags.replay import replay_controller, replay_estimator
from kinova_safe_compliance.engine import PUBLISHED, EngineError, LockstepEngine, Recording, lockstep_parameters
from kinova_safe_compliance.errors import KinovaSafeComplianceError
from kinova_safe_compliance.sim.driver_core import DriverCore
from kinova_safe_compliance.sim.schedule import ScenarioSchedule
from kinova_safe_compliance.wire.topics import TOPICS

MS = 1_000_000
STEPS = 300
SCENARIO = [{"t": 0.0, "action": "calibrate_torque_offsets"},
            {"t": 0.0, "action": "attach_payload", "mass": 1.25},
            {"t": 0.05, "action": "start_torque_mode"},
            {"t": 0.1, "action": "apply_wrench", "body": "forearm_link", "force": [0.0, 15.0, 0.0], "duration": 0.05},
            {"t": STEPS / 1000, "action": "end"}]
JS, WRENCH, COMMAND = TOPICS.gen3.joint_states, TOPICS.ft_sensor.wrench, TOPICS.gen3.joint_command
TAU = TOPICS.torque_estimator.external_torque


class TrueWrench:
    """The F/T path's stand-in: step k's true wrench, stamped k ms, except at the steps in ``lose``."""

    def __init__(self, lose=()):
        self.lose, self.k, self.withheld, self.closed = set(lose), 0, {"fault_withheld": 0}, False

    def publish(self, ft_wrench):
        k, self.k = self.k, self.k + 1
        return [] if k in self.lose else [(k * MS, np.array(ft_wrench))]

    def close(self):
        self.closed = True


def run(tmp_path, name="bag", controller=None, lose=()):
    params = lockstep_parameters({"qp_controller": controller or {}})
    recording, link = Recording(tmp_path / name, PUBLISHED), TrueWrench(lose)
    engine = LockstepEngine(params, recording, scenario=SCENARIO, ft_link=link)
    try:
        steps = engine.run()
    except BaseException:
        recording.abort()
        raise
    assert link.closed and steps == STEPS
    return read_bag(recording.close()), params, tmp_path / name


def bits(data, topic, field):
    return np.asarray(data[topic].values[field]).tobytes()


def test_every_topic_has_each_step_once_in_publication_order(tmp_path):
    data, _, _ = run(tmp_path)
    for topic in PUBLISHED:
        assert data[topic].stamp_ns.tolist() == [k * MS for k in range(STEPS)], topic
    recv = {topic: data[topic].recv_ns for topic in PUBLISHED}
    # the driver's state, its F/T record, the estimator's τ̂e, then the command it made possible
    assert (recv[JS] < recv[WRENCH]).all() and (recv[WRENCH] < recv[TAU]).all() and (recv[TAU] < recv[COMMAND]).all()
    assert (recv[COMMAND][:-1] < recv[JS][1:]).all() and (recv[COMMAND] - recv[JS] < MS).all()


def test_state_k_is_fused_with_wrench_k_and_answered_with_tau_k(tmp_path):
    data, params, bag = run(tmp_path)
    estimated = replay_estimator(bag, params["torque_estimator"])  # paired by stamp, fed in stamp order
    assert estimated.matched.all() and estimated.sensor_used.all()
    assert estimated.tau_ext.tobytes() == bits(data, TAU, "effort")
    commands = replay_controller(bag, params["qp_controller"])  # the recorded τ̂e, paired by stamp
    assert commands.stamp_ns.tolist() == data[COMMAND].stamp_ns.tolist()
    assert commands.effort.tobytes() == bits(data, COMMAND, "effort")
    assert bits(data, COMMAND, "position") == bits(data, JS, "position")  # q echoed (Kortex's following error)


def test_command_k_moves_the_simulation_from_state_k_to_k_plus_1(tmp_path):
    data, params, _ = run(tmp_path)
    driver = DriverCore(params["gen3_driver"])
    driver.schedule = ScenarioSchedule(SCENARIO)
    states = [driver.first_state()]
    for q, tau in zip(data[COMMAND].values["position"], data[COMMAND].values["effort"]):
        states.append(driver.step(driver.command(q, tau)))
    assert states[-1] is None  # the end, after the last command
    for field in ("position", "velocity", "effort"):
        replayed = np.array([getattr(s, "torque" if field == "effort" else field) for s in states[:-1]])
        assert replayed.tobytes() == bits(data, JS, field), field
    assert np.abs(np.diff(data[JS].values["velocity"][100:150], axis=0)).max() > 0.0  # the push moved the arm


def test_previous_pairing_answers_state_k_with_tau_k_minus_1(tmp_path):
    same, _, _ = run(tmp_path, "same")
    data, params, bag = run(tmp_path, "previous", {"external_torque_pairing": "previous"})
    assert (data[COMMAND].recv_ns < data[TAU].recv_ns).all()  # answered before its own τ̂e came
    commands = replay_controller(bag, params["qp_controller"])
    assert commands.effort.tobytes() == bits(data, COMMAND, "effort")
    # Up to torque mode the arm holds in position mode: the same states, the same τ̂e.
    assert bits(same, TAU, "effort")[:50 * 56] == bits(data, TAU, "effort")[:50 * 56]
    assert np.abs(same[COMMAND].values["effort"][51:] - data[COMMAND].values["effort"][51:]).max() > 1e-6


def test_a_step_whose_wrench_never_comes_fails_instead_of_waiting(tmp_path):
    with pytest.raises(EngineError, match=r"state 0\.010 s got no command: torque_estimator, qp_controller still"):
        run(tmp_path, lose={10})
    assert not (tmp_path / "bag").exists() and not (tmp_path / "bag.partial").exists()


@pytest.mark.parametrize("overrides, says", [
    ({"wrench_publisher": {"stamp_mode": "receive_time"}}, "stamp_mode 'receive_time' stamps on the wall clock"),
    ({"torque_estimator": {"sync_timeout_s": 0.0}}, "torque_estimator: sync_timeout_s = 0 pairs by arrival"),
    ({"wrench_publisher": {"tool_mass_kg": 0.4}}, "tool_mass_kg > 0"),
    ({"gen3_driver": {"ft_box.enabled": False}}, "ft_box.enabled false"),
])
def test_what_the_engine_does_not_model_is_refused(overrides, says):
    with pytest.raises(EngineError, match=says):
        LockstepEngine(lockstep_parameters(overrides), scenario=SCENARIO, ft_link=TrueWrench())


def test_a_topic_the_engine_does_not_publish_is_refused(tmp_path):
    recording = Recording(tmp_path / "bag", [JS, TOPICS.diagnostics])
    with pytest.raises(EngineError, match="does not publish \\['/diagnostics'\\]"):
        LockstepEngine(lockstep_parameters(), recording, scenario=SCENARIO, ft_link=TrueWrench())
    recording.abort()


def test_parameters_are_config_then_lockstep_mode_then_overrides():
    params = lockstep_parameters({"torque_estimator": {"residual_gain": 2.5},
                                  "qp_controller": {"sync_timeout_s": 0.25}})
    assert params["torque_estimator"]["residual_gain"] == 2.5  # the override
    assert params["torque_estimator"]["sync_timeout_s"] == 0.5  # the lockstep mode's, over the config's 0
    assert params["qp_controller"]["sync_timeout_s"] == 0.25  # an override over the mode
    assert params["gen3_driver"]["clock_mode"] == "lockstep" and params["wrench_publisher"]["stamp_mode"] == "sequence"
    assert params["gen3_driver"]["publish_ground_truth"] is True  # config/gen3_driver.yaml
    assert all("use_sim_time" not in values for values in params.values())
    with pytest.raises(KinovaSafeComplianceError, match="unknown nodes \\['bag_record'\\]"):
        lockstep_parameters({"bag_record": {}})
    with pytest.raises(KinovaSafeComplianceError, match="'no_such' is not a qp_controller parameter"):
        lockstep_parameters({"qp_controller": {"no_such": 1.0}})
