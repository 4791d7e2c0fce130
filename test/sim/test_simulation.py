"""Gen3Simulation end to end, stepped directly (lockstep style, no wall clock)."""

import math

import numpy as np
import pytest

from kinova_safe_compliance.sim import (
    ArmState, CommandError, ControlMode, Fault, FrictionConfig, Gen3Simulation, JointCommand,
    ServoingMode, SimConfig, SimulationError)

G = np.array([0.0, 0.0, -9.81])
MASS = 1.25  # [kg] the paper's payload


def run_scenario(seed, gravity_command):
    """2 s with the reality gap on: payload, torque mode, a push and a weight drop."""
    sim = Gen3Simulation({"seed": seed})
    sim.attach_payload(MASS)
    records = []
    for k in range(2000):
        if k == 300:
            assert sim.start_torque_mode().ok
        if k == 800:
            sim.apply_wrench("forearm_link", [5.0, 0.0, -5.0], duration=0.2)
        if k == 1200:
            sim.detach_payload()
            sim.drop_weight(0.4, 0.1)
        command = gravity_command(sim.state, 0.5 * math.sin(k / 100.0)) if k >= 300 else None
        state = sim.step(command)
        records.append(state.buffer.copy())
    return np.array(records), state


def test_same_seed_and_commands_give_bit_identical_states(gravity_command):
    first, last = run_scenario(3, gravity_command)
    second, _ = run_scenario(3, gravity_command)
    assert np.array_equal(first, second)
    assert np.ptp(first[:, 7:14], axis=0).max() > 1e-3  # the arm did move
    other, _ = run_scenario(4, gravity_command)
    assert not np.array_equal(first, other)
    assert last.step == 2000 and last.time == pytest.approx(2.0)


def test_gravity_compensation_holds_the_flange_within_1_mm(exact_sim, dyn, gravity_command,
                                                          residual):
    state = exact_sim.state
    dyn.compute(state.position_true, state.velocity)
    start = dyn.frame_pose("flange")[:3, 3]
    assert exact_sim.start_torque_mode().ok
    for _ in range(2000):
        state = exact_sim.step(gravity_command(state))
        assert residual(state) < 1e-6
    dyn.compute(state.position_true, state.velocity)
    assert np.linalg.norm(dyn.frame_pose("flange")[:3, 3] - start) < 1e-3
    assert state.kortex.in_torque_mode and not state.kortex.in_fault
    assert state.kortex.counters.accepted == 2000


def test_ignored_payload_makes_the_arm_fall_and_tau_e_is_its_point_mass_wrench(
        exact_sim, dyn, gravity_command):
    exact_sim.attach_payload(MASS)
    for _ in range(500):
        state = exact_sim.step()
    dyn.compute(state.position_true, state.velocity)  # static: held in position mode
    np.testing.assert_allclose(state.external_torque,
                               dyn.frame_jacobian("tool")[:3].T @ (MASS * G), atol=1e-6)
    assert exact_sim.start_torque_mode().ok
    for _ in range(100):
        state = exact_sim.step(gravity_command(state))  # g(q) of the bare arm only
        dyn.compute(state.position_true, state.velocity)
        jacobian = dyn.frame_jacobian("tool")
        a_tool = jacobian[:3] @ state.acceleration + dyn.frame_jacobian_dot_v("tool")[:3]
        np.testing.assert_allclose(state.external_torque,
                                   jacobian[:3].T @ (MASS * (G - a_tool)), atol=1e-6)
    assert np.linalg.norm(a_tool) > 1.0 and np.max(np.abs(state.velocity)) > 0.5  # it falls


def test_link_side_identity_holds_through_contacts_pushes_and_payload_changes(hold_command,
                                                                             residual):
    start = np.array([0.0, 0.4, 0.0, 1.2, 0.0, 1.0, 0.0])  # the tool looks down at the floor
    sim = Gen3Simulation({"reality_gap": False, "initial_position": list(start)})
    for _ in range(300):
        sim.step()
    assert sim.start_torque_mode().ok
    worst, touched = 0.0, 0
    for k in range(1500):
        if k == 100:
            sim.drop_weight(0.5, 0.02)  # lands on the wrist and the tool plate
        if k == 300:
            sim.apply_wrench("half_arm_2_link", [0.0, 20.0, 0.0], [0.0, 0.0, 2.0], duration=0.3)
        if k == 700:
            sim.attach_payload(MASS)
        if k == 1000:
            sim.detach_payload()
        target = start + 0.1 * np.sin(2 * np.pi * k / 1000.0 + np.arange(7))
        state = sim.step(hold_command(sim.state, target))
        worst = max(worst, residual(state))
        touched += sim.data.ncon > 0
    assert worst < 1e-6
    assert touched > 500 and not state.kortex.in_fault


def test_gap_on_the_nominal_model_is_wrong_by_the_mass_error(residual):
    sim = Gen3Simulation({"model_error.mass_scale": 0.1})
    for _ in range(300):
        state = sim.step()
    assert residual(state) > 1e-2  # model error, not an accident: M, g differ from nominal


def test_torques_are_clipped_to_the_actuator_limits(exact_sim):
    assert exact_sim.start_torque_mode().ok
    big = np.array([100.0, -100.0, 50.0, -50.0, 20.0, -20.0, 10.0])
    state = exact_sim.step(JointCommand(big, exact_sim.state.position.copy()))
    np.testing.assert_array_equal(state.motor_torque, [39, -39, 39, -39, 9, -9, 9])


def test_position_hold_is_stiff(exact_sim):
    state = exact_sim.state
    sag = state.position_true - exact_sim.kortex.commanded_position
    assert np.max(np.abs(np.degrees(sag))) < 0.1
    assert np.max(np.abs(state.velocity)) < 1e-9


# ------------------------------------------------------------------------ faults
def assert_latched_in_position_hold(sim, bits, hold_target):
    """1.5 s after the fault: latched, POSITION, at rest at ``hold_target`` (the measured angles
    of the faulted state: the fault stop), commands refused until clear_faults."""
    for _ in range(1500):
        state = sim.step()
    status = state.kortex
    assert status.arm_state == ArmState.IN_FAULT
    assert status.servoing_mode == ServoingMode.SINGLE_LEVEL
    assert status.control_modes == (ControlMode.POSITION,) * 7
    assert status.fault_bank_a == bits
    assert np.max(np.abs(np.degrees(state.position_true - hold_target))) < 0.2  # holding
    assert np.max(np.abs(state.velocity)) < 1e-3
    rejected = sim.step(JointCommand(np.zeros(7), state.position.copy()))
    assert rejected.command_result.error == "WRONG_SERVOING_MODE"
    assert sim.start_torque_mode().error == "ROBOT_IN_FAULT"
    assert sim.clear_faults().ok
    assert sim.kortex_status().arm_state == ArmState.SERVOING_READY
    assert sim.start_torque_mode().ok
    assert sim.kortex_status().in_torque_mode


def test_following_error_when_the_commanded_position_is_stale(exact_sim):
    assert exact_sim.start_torque_mode().ok
    stale = exact_sim.state.position.copy()
    for k in range(500):
        state = exact_sim.step(JointCommand(np.zeros(7), stale))  # no torque: the arm falls
        if state.kortex.in_fault:
            break
    error = np.degrees(np.abs(state.position - stale))
    assert error.max() > 5.0 and 50 < k < 200
    assert state.kortex.fault_bank_a == (0, Fault.FOLLOWING_ERROR, 0, 0, 0, 0, 0)
    np.testing.assert_array_equal(exact_sim.kortex.commanded_position, state.position)
    # the arm stops where it fell to, > 5 deg from the stale command: it does not go back
    assert_latched_in_position_hold(exact_sim, state.kortex.fault_bank_a, state.position)


def test_maximum_velocity_under_a_large_torque(exact_sim, gravity_command):
    assert exact_sim.start_torque_mode().ok
    state = exact_sim.state
    for k in range(100):
        state = exact_sim.step(gravity_command(state, np.array([39.0, 0, 0, 0, 0, 0, 0])))
        if state.kortex.in_fault:
            break
    bits = state.kortex.fault_bank_a
    assert bits[0] == Fault.MAXIMUM_VELOCITY and set(bits) <= {0, Fault.MAXIMUM_VELOCITY}
    assert abs(np.degrees(state.velocity[0])) > 120.0
    assert_latched_in_position_hold(exact_sim, bits, state.position)  # stopped near there


def test_maximum_torque_reading_under_a_big_wrench(exact_sim, dyn, gravity_command):
    assert exact_sim.start_torque_mode().ok
    state = exact_sim.state
    dyn.compute(state.position_true, state.velocity)
    axis_7 = dyn.frame_jacobian("tool")[3:, 6]
    brace = np.zeros(7)
    brace[6] = -9.0 - dyn.compute(state.position_true, state.velocity).g[6]  # joint_7 at -9 N.m
    exact_sim.apply_wrench("tool", [0.0, 0.0, 0.0], 56.0 * axis_7, duration=0.005)
    state = exact_sim.step(gravity_command(state, brace))
    assert abs(state.torque[6]) > 51.3 and abs(np.degrees(state.velocity[6])) < 200.0
    assert state.kortex.fault_bank_a == (0, 0, 0, 0, 0, 0, Fault.MAXIMUM_TORQUE)
    assert_latched_in_position_hold(exact_sim, state.kortex.fault_bank_a, state.position)


def test_watchdog_holds_the_last_torque_then_trips_at_the_timeout(dyn, gravity_command):
    sim = Gen3Simulation({"reality_gap": False, "kortex.watchdog_timeout": 0.05})
    for _ in range(300):
        sim.step()
    assert sim.start_torque_mode().ok
    state = sim.step(gravity_command(sim.state))
    last = state.motor_torque.copy()
    for k in range(1, 51):
        state = sim.step()  # the command stream is silent
        if k < 50:
            assert not state.kortex.in_fault
            np.testing.assert_array_equal(state.motor_torque, last)  # last torque held
    assert state.kortex.fault_bank_a == (Fault.WATCHDOG_TRIGGERED,) * 7  # 50th silent step
    assert state.kortex.counters.missed == 50
    hold = sim.kortex.commanded_position.copy()
    state = sim.step()
    assert state.kortex.control_modes == (ControlMode.POSITION,) * 7
    assert not np.array_equal(state.motor_torque, last)  # the position loop took over
    for _ in range(500):
        state = sim.step()
    assert np.max(np.abs(np.degrees(state.position_true - hold))) < 0.1


# ------------------------------------------------------------------ bad commands
@pytest.mark.parametrize("command, message", [
    (JointCommand(np.array([0, 0, 0, math.nan, 0, 0, 0.0]), np.zeros(7)),
     "command torque must be finite"),
    (JointCommand(np.zeros(7), np.array([0, 0, 0, 0, 0, math.inf, 0.0])),
     "command position must be finite"),
    (JointCommand(np.zeros(6), np.zeros(7)), "command torque must be 7 values, got shape (6,)"),
    (JointCommand(np.zeros(7), np.zeros((7, 1))), "command position must be 7 values"),
    (JointCommand(np.zeros(7), np.zeros(7), frame_id=1.5), "frame_id must be an integer"),
    (JointCommand(["a"] * 7, np.zeros(7)), "malformed command"),
    (object(), "malformed command"),
])
def test_bad_commands_are_rejected_counted_and_change_nothing(exact_sim, command, message):
    assert exact_sim.start_torque_mode().ok
    before, qpos = exact_sim.state, exact_sim.data.qpos.copy()
    with pytest.raises(CommandError) as info:
        exact_sim.step(command)
    assert message in str(info.value) and isinstance(info.value, SimulationError)
    assert exact_sim.state is before and exact_sim.time == before.time
    assert np.array_equal(exact_sim.data.qpos, qpos)
    status = exact_sim.kortex_status()
    assert status.counters.rejected == 1 and status.last_error.startswith("INVALID_PARAM")
    assert status.in_torque_mode


def test_cyclic_commands_outside_low_level_are_rejected_but_time_goes_on(exact_sim):
    state = exact_sim.step(JointCommand(np.full(7, 5.0), exact_sim.state.position + 0.1))
    assert state.command_result.error == "WRONG_SERVOING_MODE"
    assert state.kortex.counters.rejected == 1 and state.kortex.counters.accepted == 0
    assert np.max(np.abs(state.motor_torque)) < 20.0  # the position loop, not the command


def test_start_torque_mode_needs_the_command_to_equal_the_measured_position(exact_sim):
    assert exact_sim.set_servoing_mode(ServoingMode.LOW_LEVEL).ok
    off = exact_sim.state.position.copy()
    off[3] += math.radians(2.0)
    exact_sim.step(JointCommand(np.zeros(7), off))
    result = exact_sim.start_torque_mode()
    assert result.error == "CONTROL_WRONG_STARTING_POINT" and "joint_4" in result.message
    assert exact_sim.kortex_status().control_modes == (ControlMode.POSITION,) * 7
    state = exact_sim.step(JointCommand(np.zeros(7), exact_sim.state.position.copy()))
    assert exact_sim.start_torque_mode().ok
    assert exact_sim.set_control_mode(2, ControlMode.POSITION).ok
    assert exact_sim.kortex_status().control_modes[1] == ControlMode.POSITION
    exact_sim.step()  # a silent tick: no current position command any more
    assert exact_sim.stop_torque_mode().error == "CONTROL_WRONG_STARTING_POINT"
    exact_sim.step(JointCommand(np.zeros(7), exact_sim.state.position.copy()))
    assert exact_sim.stop_torque_mode().ok
    assert exact_sim.kortex_status().servoing_mode == ServoingMode.SINGLE_LEVEL
    assert state.kortex.frame_id == 0


# ------------------------------------------------------------------- reality gap
def test_measured_torque_has_the_configured_noise_and_bias():
    bias = [0.8, -0.6, 0.4, -0.2, 0.1, -0.3, 0.05]
    sim = Gen3Simulation({"torque_sensor.bias": bias, "seed": 11})
    errors = np.array([(lambda s: s.torque - s.output_torque)(sim.step()) for _ in range(4000)])
    np.testing.assert_allclose(errors.mean(axis=0), bias, atol=4 * 0.1 / math.sqrt(4000))
    np.testing.assert_allclose(errors.std(axis=0), [0.1] * 4 + [0.05] * 3, rtol=0.05)
    np.testing.assert_array_equal(sim.torque_bias, bias)
    sim.set_torque_offset(sim.torque_bias)  # SetTorqueOffset: perfect zeroing
    np.testing.assert_array_equal(sim.torque_offset, bias)
    zeroed = np.array([(lambda s: s.torque - s.output_torque)(sim.step()) for _ in range(4000)])
    np.testing.assert_allclose(zeroed.mean(axis=0), 0.0, atol=4 * 0.1 / math.sqrt(4000))


def test_feedback_sign_flips_the_reading():
    sim = Gen3Simulation({"torque_sensor.feedback_sign": -1, "torque_sensor.noise_std_large": 0.0,
                          "torque_sensor.noise_std_small": 0.0, "torque_sensor.bias": [0.0] * 7})
    state = sim.step()
    np.testing.assert_array_equal(state.torque, -state.output_torque)


def test_friction_opposes_motion_before_the_output_sensor(hold_command):
    sim = Gen3Simulation()
    for _ in range(300):
        sim.step()
    assert sim.start_torque_mode().ok
    start = sim.state.position_true.copy()
    for k in range(600):
        target = start + 0.2 * np.sin(2 * np.pi * k / 600.0 + np.arange(7))
        state = sim.step(hold_command(sim.state, target))
        moving = np.abs(state.velocity) > 0.01
        assert np.all(state.friction_torque[moving] * state.velocity[moving] > 0.0)
        armature = np.where(sim.spec.large, 0.0193, 0.015)
        expected = state.motor_torque - armature * state.acceleration - state.friction_torque
        np.testing.assert_allclose(state.output_torque, expected, atol=1e-12)
    assert np.max(np.abs(state.friction_torque)) > 0.3 and not state.kortex.in_fault


def test_encoder_quantisation_step_equals_the_resolution():
    resolution = 1e-4
    sim = Gen3Simulation({"encoder.resolution": resolution})
    positions = np.array([sim.step().position for _ in range(300)])
    counts = positions[:, 1::2] / resolution  # limited joints: no wrapping
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-7)
    steps = np.diff(np.unique(positions[:, 1]))
    np.testing.assert_allclose(steps, resolution, rtol=1e-6)
    true = np.array(sim.state.position_true)
    assert np.all(np.abs(sim.state.position - true)[1::2] <= resolution / 2 + 1e-12)


def test_armature_override_changes_the_simulated_rotor_inertia():
    sim = Gen3Simulation({"armature.large": 0.03})
    np.testing.assert_array_equal(sim.model.dof_armature[:7], [0.03] * 4 + [0.015] * 3)


# ------------------------------------------------------------------------ misc
def test_state_vectors_are_read_only_copies(exact_sim):
    state = exact_sim.state
    with pytest.raises(ValueError):
        state.position[0] = 1.0
    nxt = exact_sim.step()
    assert nxt.buffer is not state.buffer and nxt.step == state.step + 1
    assert "SERVOING_READY" in repr(state) and "reality_gap=False" in repr(exact_sim)


def test_invalid_configuration_is_refused():
    with pytest.raises(SimulationError, match="unknown configuration key 'bogus'"):
        Gen3Simulation({"bogus": 1})
    by_hand = SimConfig(friction=FrictionConfig(coulomb_large=-1.0))
    with pytest.raises(SimulationError, match="friction.coulomb_large = -1.0 is out of range"):
        Gen3Simulation(by_hand)


def test_calibrate_torque_offsets_leaves_only_the_calibration_error():
    """Kinova's candle-pose offset procedure removes the bias up to the averaged noise."""
    import numpy as np

    from kinova_safe_compliance.sim import Gen3Simulation

    sim = Gen3Simulation({"seed": 0, "initial_position": [0.0] * 7})  # at rest in the candle pose
    assert np.max(np.abs(sim.torque_bias)) > 0.5  # seed 0 draws a large bias (joint 3: -1.75 N.m)
    offset = sim.calibrate_torque_offsets(samples=1000)
    np.testing.assert_allclose(sim.torque_offset, offset)
    readings = np.array([sim.step(None).torque for _ in range(500)])
    # At rest in the candle pose the readings now average to the calibration error: the mean
    # of 1000 noise draws (0.1/sqrt(1000) = 3 mN.m std) plus the position loop's small holding torque.
    assert np.max(np.abs(readings.mean(axis=0))) < 0.05
    twin = Gen3Simulation({"seed": 0, "initial_position": [0.0] * 7})  # not calibrated
    untared = np.array([twin.step(None).torque for _ in range(500)]).mean(axis=0)
    # There the bias stays (plus the holding torque of the perturbed arm, ~0.14 N.m on joint 2).
    np.testing.assert_allclose(untared, twin.torque_bias, atol=0.2)
    assert np.max(np.abs(untared)) > 1.5
