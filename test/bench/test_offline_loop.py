"""The loop of issue 8's offline_realtime_factor, the in-process lockstep engine: what it runs, not how
fast (that is scripts/bench_offline)."""

import numpy as np
import pytest

from kinova_safe_compliance.bags import read_bag
from kinova_safe_compliance.bench import offline_realtime_factor
from kinova_safe_compliance.bench.offline import SCENARIO
from kinova_safe_compliance.engine import LockstepEngine, Recording, lockstep_parameters
from kinova_safe_compliance.wire.topics import TOPICS

pytestmark = pytest.mark.integration  # the engine's F/T path: loopback UDP

COMMAND = TOPICS.gen3.joint_command


def _commands(tmp_path, name: str, share_dynamics: bool):
    recording = Recording(tmp_path / name, [COMMAND])
    engine = LockstepEngine(lockstep_parameters(), recording, scenario=[*SCENARIO, {"t": 1.1, "action": "end"}],
                            share_dynamics=share_dynamics)
    assert engine.run() == 1100
    return read_bag(recording.close())[COMMAND].values["effort"], engine


def test_sharing_the_dynamics_changes_no_bit(tmp_path):
    """Estimator and controller on one Gen3Dynamics (terms computed once a step) command exactly what they
    command with one model each, through the payload attached at 1 s."""
    shared, engine = _commands(tmp_path, "shared", True)
    separate, _ = _commands(tmp_path, "separate", False)
    assert shared.tobytes() == separate.tobytes()
    assert engine.controller.counters.fallbacks == 0 and engine.driver.sim.kortex_status().counters.faults == 0
    assert np.abs(shared[-1] - shared[900]).max() > 1.0  # the payload changed the command


@pytest.mark.parametrize("solver", ["osqp", "daqp"])
def test_the_figure_comes_with_its_breakdown(solver):
    pytest.importorskip(solver)
    result = offline_realtime_factor(0.2, solver=solver)
    assert result["seconds"] == pytest.approx(0.2) and result["solver"] == solver and result["share_dynamics"]
    assert result["offline_realtime_factor"] > 0 and result["cpu_time_factor"] > 0
    for part in ("sim", "estimator", "controller", "cpu"):
        assert 0 < result["step_us"][part]["median"] <= result["step_us"][part]["p99"]
    assert result["fallbacks"] == 0 and result["faults"] == 0 and result["arm_state"] == "SERVOING_LOW_LEVEL"
