"""The fault stop (issue #15 item 2) on the simulation core: every fault ends in a gentle stop.

Each case runs the reality gap on (seed 0), the arm in torque mode under the nominal model's
gravity compensation plus a little damping, then injects one fault and measures the reaction
from the faulted state on:

* the largest joint speed after the fault against the speed at the fault (≤ + 5 deg/s);
* the time until the arm rests (every |q̇| < 0.5 deg/s from then on, for 0.5 s), ≤ 0.5 s;
* the torque step from the faulted step to the next, against what the fault stop may apply:
  |Δτ_j| ≤ 2ζω |(M q̇)_j| + |τ_j| if joint j's torque was dropped (it drove the joint the way it
  moved faster than 1 deg/s), else 2ζω |(M q̇)_j|: the damper at the fault speed, no position
  error (the hold target is the faulted state's measured angles), the applied torque kept;
* how far each joint moves from the faulted state until it rests (printed, bounded).

Then clear_faults and start_torque_mode recover on the core, the arm held where it stopped.
"""

import math

import mujoco
import numpy as np
import pytest

from kinova_safe_compliance.sim import ArmState, Fault, Gen3Simulation, JointCommand

REST = math.radians(0.5)       # [rad/s] "at rest"
MARGIN = math.radians(5.0)     # [rad/s] allowed above the speed at the fault
KD = 2.0 * 1.0 * 2.0 * math.pi * 20.0  # 2ζω of the position loop (defaults: ζ = 1, 20 Hz)
STILL = math.radians(1.0)      # [rad/s] a joint slower than this keeps its torque (kortex.py)
SETTLE, TORQUE_STEPS, WINDOW = 300, 200, 1500


def controller(dyn):
    """τ = g(q) − q̇ on the nominal model, the measured position echoed (Kortex §6)."""
    def command(state, extra=0.0, position=None):
        g = dyn.compute(state.position_true, state.velocity).g
        return JointCommand(torque=g - state.velocity + extra,
                            position=state.position.copy() if position is None else position)
    return command


def inject(case, command, state, k, stale):
    """The command of step k of the fault window (None: nothing arrives)."""
    if case == "killed":
        return None
    if case == "frozen":
        return None if k < 500 else command(state)
    if case == "huge":
        return JointCommand(torque=np.full(7, 1e6), position=state.position.copy())
    return command(state, np.array([0, 0, 0, 0, 0, 0, 0.5]), position=stale)  # following error


def run(case, dyn):
    sim = Gen3Simulation({"reality_gap": True, "seed": 0})
    command = controller(dyn)
    for _ in range(SETTLE):
        sim.step()
    assert sim.start_torque_mode().ok
    for _ in range(TORQUE_STEPS):
        sim.step(command(sim.state))
    stale, states, fault = sim.state.position.copy(), [], None
    for k in range(WINDOW):
        states.append(sim.step(inject(case, command, sim.state, k, stale)))
        if fault is None and states[-1].kortex.in_fault:
            fault = k
            M = np.zeros((sim.model.nv, sim.model.nv))
            mujoco.mj_fullM(sim.model, sim.data, M)  # what the loop uses at the next step
            mass = M[:7, :7]
    assert fault is not None, f"{case}: no fault"
    return sim, states, fault, mass, command


def reaction(states, fault, mass):
    """Figures of the reaction (see the module docstring)."""
    q = np.array([s.position_true for s in states])
    v = np.array([s.velocity for s in states])
    tau = np.array([s.motor_torque for s in states])
    v_f, tau_f = v[fault], tau[fault]
    moving = np.abs(v) >= REST
    last_moving = fault + int(np.flatnonzero(moving[fault:].any(axis=1))[-1]) \
        if moving[fault:].any() else fault
    rest = last_moving + 1
    dropped = (np.abs(v_f) >= STILL) & (tau_f * v_f > 0.0)
    bound = KD * np.abs(mass @ v_f) + np.where(dropped, np.abs(tau_f), 0.0)
    return {"speed_at_fault": np.abs(v_f), "peak_after": np.abs(v[fault + 1:]).max(axis=0),
            "rest_s": (rest - fault) * 1e-3, "rest": rest,
            "moved": np.abs(q[rest] - q[fault]), "excursion": np.abs(q[fault:] - q[fault]).max(axis=0),
            "step": np.abs(tau[fault + 1] - tau_f), "bound": bound}


@pytest.mark.parametrize("case, bits", [
    ("killed", (Fault.WATCHDOG_TRIGGERED,) * 7),
    ("frozen", (Fault.WATCHDOG_TRIGGERED,) * 7),
    ("huge", None),  # MAXIMUM_VELOCITY on whichever joint gets there first
    ("following_error", (0, 0, 0, 0, 0, 0, Fault.FOLLOWING_ERROR)),
])
def test_every_fault_ends_in_a_gentle_stop_and_recovers(dyn, case, bits):
    sim, states, fault, mass, command = run(case, dyn)
    status = states[fault].kortex
    if bits is not None:
        assert status.fault_bank_a == bits
    else:  # 1e6 N.m is clipped to the motor limits (Kortex has no command range check, §4, §7),
        # and the arm runs away until the velocity safety trips, not the torque reading's
        np.testing.assert_array_equal(np.abs(states[0].motor_torque), sim.spec.tau_max)
        assert set(status.fault_bank_a) <= {0, Fault.MAXIMUM_VELOCITY}
        assert Fault.MAXIMUM_VELOCITY in status.fault_bank_a
    if case in ("killed", "frozen"):
        assert fault == 19  # the 20th silent step: watchdog_timeout 20 ms
    r = reaction(states, fault, mass)
    print(f"\n{case}: fault at +{fault} ms {[hex(b) for b in status.fault_bank_a]}; speed at fault "
          f"{np.degrees(r['speed_at_fault'].max()):.2f} deg/s, after {np.degrees(r['peak_after'].max()):.2f}; "
          f"rest in {r['rest_s'] * 1e3:.0f} ms; moved {np.degrees(r['moved'].max()):.3f} deg "
          f"(excursion {np.degrees(r['excursion'].max()):.3f}); torque step {r['step'].max():.2f} N.m "
          f"(bound {r['bound'][np.argmax(r['step'])]:.2f})")
    assert np.all(r["peak_after"] <= r["speed_at_fault"] + MARGIN)
    assert r["peak_after"].max() <= r["speed_at_fault"].max() + MARGIN
    assert r["rest_s"] <= 0.5
    assert np.all(r["step"] <= r["bound"] + 1e-6), (r["step"], r["bound"])
    assert np.degrees(r["excursion"].max()) < 1.0  # it stops within a degree, on every joint
    if case != "huge":  # a held arm: the step is the damper at a speed below 5 deg/s
        assert r["step"].max() < 2.0
    for s in states[fault:]:
        assert s.kortex.arm_state == ArmState.IN_FAULT  # commands (frozen: resumed) refused
    assert sum(s.command_result.error == "WRONG_SERVOING_MODE" for s in states[fault + 1:]) == \
        (WINDOW - 500 if case == "frozen" else WINDOW - fault - 1 if case != "killed" else 0)

    # Recovery on the core: SERVOING_READY holding where it stopped, torque mode again.
    held = sim.state.position_true.copy()
    assert sim.clear_faults().ok
    for _ in range(100):
        state = sim.step(command(sim.state))  # refused (SINGLE_LEVEL), the arm still held
    assert state.kortex.arm_state == ArmState.SERVOING_READY and not state.kortex.in_fault
    assert np.degrees(np.abs(state.position_true - held).max()) < 0.05
    result = sim.start_torque_mode()
    assert result.ok, result.message
    for _ in range(500):
        state = sim.step(command(sim.state))
    assert state.kortex.in_torque_mode and not state.kortex.in_fault
    assert state.command_result.ok and state.kortex.counters.faults == 1
    assert np.degrees(np.abs(state.position_true - held).max()) < 0.5  # compensated, compliant


def test_low_level_servoing_begun_before_the_stream_keeps_the_torque_the_arm_holds():
    """``start_torque_mode(at_first_command=True)`` enters LOW_LEVEL at once, its position target
    the measured angles, while the actuators stay in POSITION until the controller's first
    command, in realtime a few hundred steps later. The torque the loop applied goes on as hold
    torque: without it, the shoulder's torque falls by 17 N.m in one step (the loop's spring
    loses its deflection) and takes 5 steps to come back."""
    sim = Gen3Simulation({"reality_gap": True, "seed": 0})
    sim.attach_payload(1.25)
    for _ in range(600):  # the POSITION hold settles under the payload
        sim.step()
    held = np.array([sim.step().motor_torque for _ in range(401)])
    chatter = np.abs(np.diff(held, axis=0)).max()  # the hold's own steps (encoder quantisation)
    assert abs(held[-1, 1]) > 10.0 and chatter < 3.0  # the shoulder carries arm and payload
    assert sim.start_torque_mode(at_first_command=True).ok
    tau = np.array([held[-1], *(sim.step().motor_torque for _ in range(400))])  # no command yet
    steps = np.abs(np.diff(tau, axis=0)).max(axis=1)
    assert steps[0] < 1.0, steps[:5]  # the step that entered LOW_LEVEL: continuous
    assert steps.max() <= chatter + 0.1, (steps.max(), chatter)  # the fade hides in the hold's own steps
    assert np.abs(tau[-1] - held[-1]).max() < 2.0  # and ends where it began: the same load, carried
