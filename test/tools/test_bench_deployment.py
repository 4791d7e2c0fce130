"""bench --deployment's arithmetic and its report on known data (the runs themselves are a benchmark)."""

import numpy as np
import pytest

from kinova_safe_compliance.tools.bench import build_parser
from kinova_safe_compliance.tools.bench_deployment import BEGIN, END, _events, render_block, torque_steps, write_docs


def test_torque_steps_per_span_skip_the_gaps_a_recorder_left():
    stamp_ns = (np.arange(10) * 1_000_000 + 5_000_000_000).astype(np.int64)
    stamp_ns[6:] += 3_000_000                           # three states missed before the 7th
    effort = np.zeros((10, 7))
    effort[2, 1] = 0.5                                  # a step of 0.5 in, 0.5 out of the 3rd state
    effort[6:, 3] = 9.0                                 # the gap: not a step of one period
    effort[8, 0] = -2.0
    spans = {"early": (5.0, 5.0045), "late": (5.0075, 5.02), "none": (9.0, 10.0)}
    got = torque_steps(stamp_ns, effort, spans)
    assert got["early"] == pytest.approx(0.5)
    assert got["late"] == pytest.approx(2.0)             # 9.0 across the gap left out
    assert np.isnan(got["none"])


def test_events_are_the_named_nodes_lines_in_seconds_from_the_fault():
    logs = {"control": "\n".join([
        "[wrench_publisher] [WARN] [1000.250000000] [wrench_publisher]: no record from 10.77.0.3:49152 for 0.1 s",
        "[qp_controller] [WARN] [1000.300000000] [qp_controller]: something else",
        "[wrench_publisher] [INFO] [1001.400000000] [wrench_publisher]: records from 10.77.0.3:49152",
        "[wrench_publisher] [INFO] [990.0] [wrench_publisher]: long before",
        "bringup: graph up"])}
    assert _events(logs, 1000.15, ("[wrench_publisher]",)) == [
        (0.1, "wrench_publisher: no record from 10.77.0.3:49152 for 0.1 s"),
        (1.25, "wrench_publisher: records from 10.77.0.3:49152")]


def _window(hits: float, p99: float = 900.0) -> dict:
    return {"deadline_hit_fraction": hits, "rate_hz": 1000.0,
            "latency_us": {"p50": 600.0, "p90": 700.0, "p99": p99, "max": 2000.0}}


def _results() -> dict:
    cut = {"window": _window(0.8), "before": _window(0.995), "during": _window(0.0), "after": _window(0.993, 1100.0),
           "faults": ["fault at t = 9.2 s: WATCHDOG_TRIGGERED on joint_1"], "ft_records": {"records": 100, "lost": 0},
           "torque_step_nm": {"first_torque_mode": 1.1, "quiet": 0.7, "held": 2.9, "return": 2.8,
                              "torque_mode_again": 1.2}}
    loss = {"window": _window(0.88, 1400.0), "faults": [], "ft_records": {"records": 1000, "lost": 50},
            "torque_step_nm": {"quiet": 0.8}}
    return {"created": "20261224-120000", "command": "scripts/bench --deployment x.yaml --faults",
            "deployment": "x.yaml", "transport": "udp", "link": {"delay_ms": 0.1, "jitter_ms": 0.02},
            "machine": {"cpu": "EPYC", "cores": 2}, "host_speed": {"offline_realtime_factor_osqp": 7.43},
            "realtime": {"window": _window(0.9912, 1234.0), "faults": [], "seconds": 30.0,
                         "cpu_percent": {"gen3_driver": 44.0}},
            "lockstep": {"bit_for_bit": True, "digest_across_hosts": "ab", "digest_one_host": "ab",
                         "lockstep_realtime_factor": 0.65},
            "faults": {"loss": loss, "cut": cut, "box_unplugged": {"error": "the recorder did not start"}}}


def test_the_block_states_figures_targets_and_faults():
    block = render_block(_results())
    assert block.startswith(BEGIN) and block.endswith(END)
    assert "| deadline_hit_fraction | 0.9912 | ≥ 0.99 |" in block
    assert "offline_realtime_factor 7.4 at the start" in block
    assert "600 / 1234 / 2000 | p99 ≤ 1500 |" in block
    assert "bit for bit (ab vs ab); lockstep_realtime_factor 0.65" in block
    assert "| loss | 0 | 0.8800 (whole window) | 1400 | 50 / 1000 | – / 0.80 / – / – / – |" in block
    assert "| cut | 1: fault at t = 9.2 s: WATCHDOG_TRIGGERED on joint_1 | 0.995 / 0.000 / 0.993 | 1100 | 0 / 100 | " \
           "1.10 / 0.70 / 2.90 / 2.80 / 1.20 |" in block
    assert "| box_unplugged | run failed: the recorder did not start |" in block
    differs = _results()
    differs["lockstep"] |= {"bit_for_bit": False, "digest_one_host": "cd"}
    assert "DIFFERS (ab vs cd)" in render_block(differs)


def test_write_docs_replaces_only_the_generated_block(tmp_path):
    page = tmp_path / "deployment.md"
    page.write_text(f"# Deployment\n\nprose before\n\n{BEGIN}\nold figures\n{END}\n\nprose after\n")
    write_docs(page, f"{BEGIN}\nnew figures\n{END}")
    assert page.read_text() == f"# Deployment\n\nprose before\n\n{BEGIN}\nnew figures\n{END}\n\nprose after\n"
    page.write_text("# no block\n")
    with pytest.raises(RuntimeError, match="no generated block"):
        write_docs(page, "x")


def test_bench_takes_a_deployment_and_its_link():
    args = build_parser().parse_args(["--deployment", "d.yaml", "--link-delay-ms", "1", "--faults"])
    assert (str(args.deployment), args.link_delay_ms, args.link_jitter_ms, args.faults, args.transport) == (
        "d.yaml", 1.0, 0.02, True, None)
