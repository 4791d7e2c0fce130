"""bench's arithmetic on known logs (the benchmark itself measures timing: a script, not a test)."""

import numpy as np
import pytest

from kinova_safe_compliance.tools.bench import markdown, summarise_controller, summarise_driver


def test_driver_figures_from_a_known_log():
    step_s = np.arange(1001) * 1e-3            # 1001 steps, 1 ms apart: 1000 Hz
    latency, on_time = np.full(1001, 400.0), np.ones(1001)
    latency[::100] = np.nan                    # 11 steps never answered
    on_time[::100] = 0.0
    latency[5], on_time[5] = 1500.0, 0.0       # answered after the next step: late, but counted
    s = summarise_driver(step_s, latency, on_time)
    assert s["steps"] == 1001 and s["rate_hz"] == pytest.approx(1000.0)
    assert s["deadline_hit_fraction"] == pytest.approx(989 / 1001)
    assert s["unanswered_fraction"] == pytest.approx(11 / 1001)
    assert s["latency_us"]["p50"] == 400.0 and s["latency_us"]["max"] == 1500.0
    assert s["period_ms"]["p50"] == pytest.approx(1.0)


def test_controller_percentiles_ignore_nan_ticks():
    dyn = np.array([10.0, 20.0, np.nan, 30.0])  # a fallback tick has no QP time
    s = summarise_controller(dyn, dyn * 2, dyn * 3)
    assert s["dynamics_us"]["p50"] == 20.0 and s["qp_us"]["p50"] == 40.0 and s["tick_us"]["p50"] == 60.0


def test_markdown_states_the_targets_and_the_machine():
    rt = summarise_driver(np.arange(11) * 1e-3, np.full(11, 500.0), np.ones(11)) | summarise_controller(
        np.ones(3), np.ones(3), np.ones(3)) | {"cpu_percent": {"gen3_driver": 40.0}, "seconds": 10.0}
    results = {"created": "x", "command": "scripts/bench", "composed": True, "transport": "shm",
               "machine": {"cpu": "cpu", "cores": 2, "kernel": "k", "python": "3", "packages": {},
                           "rmw": "r", "sched_fifo_allowed": True, "load_average_at_start": [0, 0, 0]},
               "realtime": rt, "lockstep": {"lockstep_realtime_factor": 1.5, "sim_seconds": 5, "wall_seconds": 3.3}}
    text = markdown(results)
    assert "composed (one process)" in text and "≥ 0.999" in text and "lockstep_realtime_factor 1.50" in text
    assert "2 cores" in text and "gen3_driver 40" in text
