"""The compiled per-step core (issue #17 item 1) against the readable reference, bit for bit.

``Gen3Simulation`` steps through ``_sim_core.SimCore``; ``ReferenceSimulation`` is the same
simulation with the per-step work in numpy. Both get the same commands (a function of the state
they return, so any difference would grow) and the same scenario requests; every step's state
buffer (q, q̇, τ sensor, F/T, τe, q̈, motor/output/friction torque), Kortex status and command
result must be equal, bit for bit. The scenario exercises every branch of the core: the
POSITION loop (start, fault stop with hold torque), TORQUE mode, the payload, pushes below and
beyond the sensor (ending, cleared, overlapping), a weight's contact, SetTorqueOffset, the
watchdog fault and recovery, the noise refills, a joint-limit stop, and the reality gap off.
"""

import math

import mujoco
import numpy as np
import pytest

from kinova_safe_compliance.sim import CommandError, ControlMode, Gen3Simulation, JointCommand
from kinova_safe_compliance.sim.position_loop import PositionLoop
from kinova_safe_compliance.sim.reference import ReferenceSimulation
from kinova_safe_compliance.sim.state import STATE_LAYOUT

FIELDS = {"q": "position", "q̇": "velocity", "τ sensor": "torque", "F/T": "ft_wrench",
          "τe": "external_torque", "q̈": "acceleration", "τ_out": "output_torque"}


def _actions(sim, k):
    """The scenario requests before step k (0 ms = first step)."""
    actions = {300: lambda: sim.start_torque_mode(), 800: lambda: sim.attach_payload(1.25),
               1500: lambda: sim.apply_wrench("forearm_link", (0.0, 15.0, 0.0), duration=0.5),
               1700: lambda: sim.apply_wrench("bracelet_link", (3.0, 0.0, -2.0), (0.0, 0.5, 0.2)),
               1900: lambda: sim.apply_wrench("bracelet_link", (0.0, 0.0, 0.0)),  # cleared
               2100: lambda: sim.apply_wrench("tool", (0.0, 4.0, 0.0), duration=0.2),
               2500: lambda: sim.drop_weight(0.5, 0.05),
               3000: lambda: sim.set_torque_offset(sim.torque_bias),
               3500: lambda: sim.detach_payload(), 4300: lambda: sim.clear_faults(),
               4301: lambda: sim.start_torque_mode(),
               4600: lambda: sim.set_control_mode(3, ControlMode.POSITION),  # mixed modes
               4601: lambda: sim.set_control_mode(6, ControlMode.POSITION),
               4800: lambda: sim.start_torque_mode()}
    if k in actions:
        return actions[k]()
    return None


def _command(dyn, state, k):
    """Gravity compensation, damping and a slow wave; none before torque mode and 4000-4100."""
    if k < 300 or 4000 <= k < 4100:
        return None
    g = dyn.compute(state.position_true, state.velocity).g
    wave = 0.5 * np.sin(2.0 * math.pi * 0.7 * k * 1e-3 + np.arange(7))
    return JointCommand(torque=g - 2.0 * state.velocity + wave, position=state.position.copy(),
                        frame_id=k)


def _run(cls, dyn, steps=5000, config=None, command=_command):
    sim = cls({"seed": 5} if config is None else config)
    buffers, statuses, answers = [], [], []
    for k in range(steps):
        answers.append(_actions(sim, k) if command is _command else None)
        state = sim.step(command(dyn, sim.state, k))
        buffers.append(state.buffer)
        statuses.append((state.kortex, state.command_result, sim.data.nl))
    return sim, np.array(buffers), statuses, answers


def _max_differences(a, b):
    start, slices = 0, {}
    for name, size in STATE_LAYOUT:
        slices[name], start = slice(start, start + size), start + size
    return {label: float(np.abs(a[:, slices[name]] - b[:, slices[name]]).max())
            for label, name in FIELDS.items()}


@pytest.mark.parametrize("config", [{"seed": 5}, {"reality_gap": False}],
                         ids=["reality gap", "exact"])
def test_the_compiled_step_equals_the_reference_bit_for_bit(dyn, config):
    sim, compiled, c_status, c_answers = _run(Gen3Simulation, dyn, config=config)
    ref, reference, r_status, r_answers = _run(ReferenceSimulation, dyn, config=config)
    differences = _max_differences(compiled, reference)
    print(f"{config}: max |compiled − reference| over 5000 steps:",
          ", ".join(f"{k} {v:.3g}" for k, v in differences.items()))
    assert sim._core.exact  # numpy's own OpenBLAS dgemv found: matmul bit for bit
    assert np.array_equal(compiled, reference)
    assert c_status == r_status
    answers = [a.ok for a in c_answers if hasattr(a, "ok")]
    assert answers == [a.ok for a in r_answers if hasattr(a, "ok")] and all(answers)
    # The scenario reached every branch: faults (watchdog), recovery, noise refills.
    kortex = sim.kortex_status()
    assert kortex.counters.faults == 1 and kortex.in_torque_mode
    assert sim._core.noise_next == ref.torque_sensor._next  # 4 refills with noise on
    assert np.any(compiled[:, 28:35] != 0.0)  # τe


def test_a_joint_limit_stop_equals_the_reference(dyn):
    """joint_4 driven into its stop: the limit constraint's torque (Jᵀ f) is in τ_out."""
    config = {"seed": 2, "initial_position": [0.0, 0.0, 0.0, 2.5, 0.0, 0.0, 0.0]}

    def push(dyn, state, k):
        if k < 200:
            return None
        g = dyn.compute(state.position_true, state.velocity).g
        extra = np.array([0.0, 0.0, 0.0, 3.0, 0.0, 0.0, 0.0])
        return JointCommand(torque=g - 5.0 * state.velocity + extra,
                            position=state.position.copy(), frame_id=k)

    def start(cls):
        sim = cls(config)
        for _ in range(200):
            sim.step()
        assert sim.start_torque_mode().ok
        return sim

    runs = []
    for cls in (Gen3Simulation, ReferenceSimulation):
        sim, buffers, nl = start(cls), [], []
        for k in range(200, 1200):
            buffers.append(sim.step(push(dyn, sim.state, k)).buffer)
            nl.append(sim.data.nl)
        runs.append((np.array(buffers), nl))
    assert sum(runs[0][1]) > 100, "joint_4 never rested on its stop"
    assert runs[0][1] == runs[1][1]
    assert np.array_equal(runs[0][0], runs[1][0])


def test_random_states_give_the_reference_read_out():
    """Friction (numpy's tanh), encoder wrap and rounding, τe on random states."""
    config = {"seed": 9, "encoder.resolution": 1e-3}
    sims = [cls(config) for cls in (Gen3Simulation, ReferenceSimulation)]
    rng = np.random.default_rng(0)
    for _ in range(2000):
        qpos, qvel = rng.uniform(-12.0, 12.0, 7), rng.normal(0.0, 0.3, 7)
        qpos[0] = np.round(qpos[0] / 1e-3) * 1e-3 + 0.5e-3  # an exact half step: round to even
        states = []
        for sim in sims:
            sim.data.qpos[:7], sim.data.qvel[:7] = qpos, qvel
            states.append(sim.refresh_state().buffer)
        assert np.array_equal(states[0], states[1])


@pytest.mark.parametrize("command", [
    JointCommand(torque=[0.0] * 7, position=[0.0] * 7),                          # lists
    JointCommand(torque=np.zeros(7, dtype=np.float32), position=np.zeros(7)),     # float32
    JointCommand(torque=np.zeros(14)[::2], position=np.zeros(7)),                 # strided
    JointCommand(torque=np.zeros(7), position=np.zeros(7), frame_id=np.int64(4)),
    JointCommand(torque=np.full(7, np.nan), position=np.zeros(7)),
    JointCommand(torque=np.full(7, np.nan, dtype=">f8"), position=np.zeros(7)),  # byte-swapped
    JointCommand(torque=np.zeros(6), position=np.zeros(7)),
    JointCommand(torque=np.zeros(7), position=np.zeros(7), frame_id=True),
    JointCommand(torque=np.zeros(7), position=np.array([0.0] * 6 + [np.inf])),
    "not a command",
])
def test_commands_are_checked_as_the_reference_checks_them(command):
    results = []
    for cls in (Gen3Simulation, ReferenceSimulation):
        sim = cls({"seed": 1})
        sim.start_torque_mode()
        try:
            state = sim.step(command)
        except CommandError as exc:
            results.append((str(exc), sim.kortex_status()))
        else:
            results.append((state.command_result, state.kortex, state.buffer.tolist()))
    assert results[0] == results[1]


def test_the_compiled_position_loop_equals_the_python_loop_on_random_states():
    """Every branch of PositionLoop.torque: within the limits, scaled into them (with and
    without a hold torque), mixed modes, errors across ±π."""
    import mujoco

    from kinova_safe_compliance.sim.position_loop import PositionLoop

    sim = Gen3Simulation({"seed": 4})
    compiled = sim.kortex.position_loop
    python = PositionLoop(sim.effective_config.position_loop, sim.spec.tau_max)
    assert (compiled.kp, compiled.kd, compiled.tau_max) == (python.kp, python.kd, python.tau_max.tolist())
    rng, M = np.random.default_rng(7), np.zeros((sim.model.nv, sim.model.nv))
    tau_max, scaled = np.asarray(sim.spec.tau_max), 0
    for k in range(3000):
        sim.data.qpos[:7] = rng.uniform(-3.0, 3.0, 7)
        sim.data.qvel[:7] = rng.normal(0.0, 1.0, 7)
        mujoco.mj_forward(sim.model, sim.data)
        mujoco.mj_fullM(sim.model, sim.data, M)
        target = rng.uniform(-4.0, 4.0, 7)
        measured = target - rng.normal(0.0, [1e-3, 0.05, 0.5][k % 3], 7)
        active = rng.random(7) < 0.8
        hold = rng.uniform(-1.0, 1.0, 7) * tau_max if k % 2 else None
        before = rng.normal(0.0, 1.0, 7)  # what the TORQUE joints keep
        outs = before.copy(), before.copy()
        python.torque(target, measured, sim.data.qvel[:7], M[:7, :7], active, outs[0], hold)
        compiled.torque(target, measured, sim.data.qvel[:7], None, active, outs[1], hold)
        assert np.array_equal(outs[0], outs[1]), k
        scaled += bool(np.any(np.isclose(np.abs(outs[0][active]), tau_max[active])))
    assert scaled > 100  # a joint at its limit: the scaling branches were taken
