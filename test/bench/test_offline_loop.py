"""The offline loop of issue 8's offline_realtime_factor: what it runs, not how fast (that is scripts/bench_offline)."""

import numpy as np
import pytest

from kinova_safe_compliance.bench import OfflineLoop, offline_realtime_factor


def _run(steps, **kwargs):
    loop = OfflineLoop(**kwargs)
    taus = []
    for _ in range(steps):
        loop.step()
        taus.append(loop.tau.copy())
    return np.array(taus), loop


def test_sharing_the_dynamics_changes_no_bit():
    """Estimator and controller on one Gen3Dynamics (terms computed once a step) command exactly what they
    command with one model each, through the payload attached at 1 s."""
    shared, loop = _run(1100, share_dynamics=True)
    separate, _ = _run(1100, share_dynamics=False)
    assert shared.tobytes() == separate.tobytes()
    assert loop.controller.fallbacks == 0 and loop.sim.kortex_status().counters.faults == 0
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
