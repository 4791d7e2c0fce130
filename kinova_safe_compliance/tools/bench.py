"""``bench``: how well the graph holds 1 kHz on this machine (a benchmark, not a test).

Three measurements, each on its own ROS domain:

1. **Realtime** (``bringup --mode realtime``, four processes, or one with ``--composed``): the
   arm in torque mode holding a 1.25 kg payload for ``--seconds`` after ``--warmup``. Torque mode
   starts 5 s into the run, once the graph's own discovery and the live view's have settled: a
   participant or endpoint that joins can stall shared-memory delivery for up to 0.33 s, which
   trips the watchdog in torque mode (docs/timing.md); the figures are the loop's. The driver
   logs, per step, when it published the joint state and when the command answering it arrived
   (``timing_log_file``); the controller logs its dynamics and QP time per tick. From these:
   ``rate_hz`` (joint states per second), ``latency_us`` (state published → the first command
   with its stamp at the driver, late ones included; p50 / p90 / p99 / max over the answered
   steps), ``deadline_hit_fraction`` (steps whose answering command arrived before the next
   step), ``unanswered_fraction`` (steps no command answered within 200 steps), ``qp_us`` and
   ``dynamics_us`` (p50, p99), and the CPU each process used (% of one core, from /proc). After
   that window, with the graph still running, ``probe_rate_hz``: the rates of the joint states
   and commands that a process at the default priority sees (what ``ros2 topic hz`` shows a user,
   :mod:`~kinova_safe_compliance.tools.topic_rate`).
2. **Lockstep** (``bringup --mode lockstep``, four processes, or one with ``--composed``):
   ``lockstep_realtime_factor``, simulated seconds per wall second of a ``--lockstep-seconds``
   scenario.
3. **Offline**: ``offline_realtime_factor``, the cores (simulation, estimator, controller)
   stepped in this process without DDS (:mod:`kinova_safe_compliance.bench.offline`).

Writes the figures as JSON (``--json``, default ``<out>/bench.json``) and a short Markdown summary
with the machine's description (``<out>/bench.md``), and prints both; the nodes' per-step timing
logs (``driver.npz``, ``controller.npz``, ``driver_lockstep.npz``) and the graphs' output
(``*.log``) are copied into ``<out>`` too; ``--docs docs/performance.md`` also renders the JSON
into that page (:mod:`kinova_safe_compliance.tools.performance_doc`). ``--min-rate-hz`` makes the
exit code 1 when the joint-state rate is below it (CI's gross-regression check); otherwise 0
once the figures are written, 1 when a run failed. ``--live-view`` runs both graphs with
``bringup --live-view`` (``live_view --eager``: every channel built, as if a browser watched them
all), so the figures say what the live view costs the graph; its CPU is listed as ``live_view``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path

import numpy as np

from kinova_safe_compliance.experiments.processes import ManagedProcess, default_domain_id, descendants, free_udp_port
from kinova_safe_compliance.tools.deployment import TRANSPORTS
from kinova_safe_compliance.tools.performance_doc import render_performance

__all__ = ["main", "summarise_controller", "summarise_driver"]

_TORQUE_MODE_S = 5.0  # [s] simulation time of start_torque_mode in the realtime scenario (see the docstring)


def summarise_driver(step_s: np.ndarray, latency_us: np.ndarray, on_time: np.ndarray) -> dict:
    """The driver's figures over the steps given.

    Args:
        step_s: when each state was published [s, monotonic].
        latency_us: per step, state published → the first command answering it (its stamp) at
            the driver, whenever it came [µs]; NaN where none came.
        on_time: per step, 1 where that command arrived before the next step, else 0.
    """
    answered = latency_us[np.isfinite(latency_us)]
    span = float(step_s[-1] - step_s[0]) if len(step_s) > 1 else float("nan")
    periods = np.diff(step_s) * 1e3
    return {
        "steps": int(len(step_s)),
        "rate_hz": (len(step_s) - 1) / span if span > 0 else float("nan"),
        "period_ms": _percentiles(periods, (50, 99)) | {"max": float(periods.max()) if len(periods) else float("nan")},
        "deadline_hit_fraction": float(np.mean(on_time)) if len(on_time) else float("nan"),
        "unanswered_fraction": float(1.0 - len(answered) / len(latency_us)) if len(latency_us) else float("nan"),
        "latency_us": _percentiles(answered, (50, 90, 99)) | {"max": float(answered.max()) if len(answered) else float("nan")},
    }


def summarise_controller(dynamics_us: np.ndarray, qp_us: np.ndarray, tick_us: np.ndarray) -> dict:
    """The controller's per-tick figures [µs] (p50, p99) over the ticks given."""
    return {"dynamics_us": _percentiles(dynamics_us, (50, 99)), "qp_us": _percentiles(qp_us, (50, 99)),
            "tick_us": _percentiles(tick_us, (50, 99))}


def _percentiles(values: np.ndarray, which) -> dict:
    values = values[np.isfinite(values)]
    return {f"p{p}": float(np.percentile(values, p)) if len(values) else float("nan") for p in which}


# --- processes ---------------------------------------------------------------------------------

def _cpu_ticks(pid: int) -> int | None:
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return int(fields[11]) + int(fields[12])  # utime + stime [clock ticks]


def _node_processes(pid: int) -> dict[int, str]:
    """The node processes under bringup ``pid`` → the node module each runs."""
    found = {}
    for child in descendants(pid):
        try:
            words = [a.decode(errors="replace") for a in Path(f"/proc/{child}/cmdline").read_bytes().split(b"\0") if a]
        except OSError:
            continue  # ended meanwhile
        module = next((w.rsplit(".", 1)[1] for w in words if w.startswith(
            ("kinova_safe_compliance.nodes.", "kinova_safe_compliance.tools.live_view"))), None)
        found[child] = module or " ".join(words[:2])
    return found


class _Graph(ManagedProcess):
    """A bringup subprocess on its own domain, with its log in ``log_path``. Stopped like every child of
    an experiment: SIGINT, then SIGKILL for bringup and every node under it (its nodes run in
    sessions of their own: killing bringup alone left a realtime graph running at SCHED_FIFO, which
    starved the machine for minutes)."""

    def __init__(self, args: list[str], env: dict, log: Path):
        super().__init__([sys.executable, "-m", "kinova_safe_compliance.tools.bringup", *args], log, env)

    def wait_up(self, timeout_s: float) -> bool:
        return self.wait_for_output("graph up", timeout_s)

    def stop(self, grace_s: float = 30.0) -> int:
        return super().stop(grace_s)


def _env(domain: int) -> dict:
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                PYTHONUNBUFFERED="1")


def _scenario(tmp: Path, end_s: float | None) -> Path:
    lines = ["- {t: 0.0, action: attach_payload, mass: 1.25}",
             f"- {{t: {_TORQUE_MODE_S}, action: start_torque_mode}}"]
    if end_s is not None:
        lines.append(f"- {{t: {end_s}, action: end}}")
    path = tmp / "scenario.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


#: bringup's arguments for ``--live-view``: any free port, every channel built (no browser here).
LIVE_VIEW = ["--live-view", "--live-view-port", "0", "--live-view-eager"]


def _start_graph(mode: str, log: str, transport: str, tmp: Path, domain: int, params, extra: list[str],
                 live_view: bool = False) -> _Graph:
    """bringup in ``mode`` on a free F/T port (RDT's 49152 may be taken by another graph) with
    ``extra`` and the user's ``params`` (``node:name:=value``), once its graph is up."""
    port = free_udp_port()
    args = ["--mode", mode, "--transport", transport, *(LIVE_VIEW if live_view else []),
            "-p", f"gen3_driver:ft_box.port:={port}", "-p", f"wrench_publisher:sensor_port:={port}", *extra]
    for item in params:
        args += ["-p", item]
    graph = _Graph(args, _env(domain), tmp / log)
    if not graph.wait_up(90.0):
        graph.stop()
        raise RuntimeError(f"the {mode} graph did not come up; log: {graph.log_path}")
    return graph


def run_realtime(seconds: float, warmup: float, composed: bool, transport: str, tmp: Path, domain: int,
                 params: list[str] = (), live_view: bool = False, probe: bool = True) -> dict:
    """The realtime figures; see the module docstring. ``params``: extra ``node:name:=value``;
    ``probe``: measure what ``ros2 topic hz`` sees after the window."""
    driver_log, controller_log = tmp / "driver.npz", tmp / "controller.npz"
    graph = _start_graph("realtime", "realtime.log", transport, tmp, domain, params,
                         ["-p", f"gen3_driver:scenario_file:={_scenario(tmp, None)}",
                          "-p", f"gen3_driver:timing_log_file:={driver_log}",
                          "-p", f"qp_controller:timing_log_file:={controller_log}"] + (["--composed"] if composed else []),
                         live_view)
    try:
        time.sleep(warmup)
        pids = _node_processes(graph.proc.pid)
        if composed:  # the nodes are bringup itself; live_view (--live-view) its one child
            pids = {graph.proc.pid: "composed graph", **{pid: name for pid, name in pids.items() if name == "live_view"}}
        before, start = {pid: _cpu_ticks(pid) for pid in pids}, time.monotonic()
        time.sleep(seconds)
        after, end = {pid: _cpu_ticks(pid) for pid in pids}, time.monotonic()
        rates = _probe_rates(tmp, domain) if probe else None  # after the window: a look does not enter its figures
    finally:
        code = graph.stop()
    hz = os.sysconf("SC_CLK_TCK")
    cpu = {name: 100.0 * (after[pid] - before[pid]) / hz / (end - start)
           for pid, name in pids.items() if before.get(pid) is not None and after.get(pid) is not None}
    if not driver_log.is_file():
        raise RuntimeError(f"the driver wrote no timing log (bringup exit code {code}); log: {graph.log_path}")
    d = np.load(driver_log)
    window = (d["step_s"] >= start) & (d["step_s"] <= end)
    result = summarise_driver(d["step_s"][window], d["latency_us"][window], d["on_time"][window])
    if controller_log.is_file():
        c = np.load(controller_log)
        ticks = len(c["qp_us"])
        keep = slice(max(ticks - result["steps"], 0), None)  # the last ticks: the measured window
        result |= summarise_controller(c["dynamics_us"][keep], c["qp_us"][keep], c["tick_us"][keep])
    result["cpu_percent"] = {k: round(v, 1) for k, v in sorted(cpu.items())}
    result["probe_rate_hz"] = rates
    # A fault (the watchdog after a stalled stream) holds the arm and idles the controller: the
    # run's deadlines then measure the fault, not the loop, and say so.
    result["faults"] = Path(graph.log_path).read_text(errors="replace").count("[gen3_driver]: fault at t =")
    result["seconds"] = end - start
    return result


#: What a user looks at first with ``ros2 topic hz`` (issue #18: ≥ 990 Hz next to the realtime graph).
PROBED_TOPICS = ("/gen3/joint_states", "/gen3/joint_command")
PROBE_SECONDS = 8.0


def _probe_rates(tmp: Path, domain: int) -> dict | None:
    """Rates [Hz] of :data:`PROBED_TOPICS` seen by a default-priority process
    (:mod:`~kinova_safe_compliance.tools.topic_rate`) over :data:`PROBE_SECONDS`; None if it failed."""
    out = tmp / "probe.json"
    probe = ManagedProcess([sys.executable, "-m", "kinova_safe_compliance.tools.topic_rate", "--seconds",
                            repr(PROBE_SECONDS), "--out", str(out), *PROBED_TOPICS], tmp / "probe.log", _env(domain))
    try:
        code = probe.wait(PROBE_SECONDS + 60.0)
    finally:
        probe.stop()
    return json.loads(out.read_text())["rate_hz"] if code == 0 and out.is_file() else None


def run_live_view_ab(pairs: int, seconds: float, warmup: float, transport: str, tmp: Path, domain: int,
                     params: list[str] = ()) -> dict:
    """Realtime runs without and with ``live_view --eager``, interleaved (without, with, without,
    ...), so that both see the same machine: what the live view costs the graph's deadlines."""
    runs = []
    for k in range(2 * pairs):
        live_view = k % 2 == 1
        print(f"bench: live view A/B, run {k + 1} of {2 * pairs} ({'with' if live_view else 'without'}) ...",
              file=sys.stderr, flush=True)
        r = run_realtime(seconds, warmup, False, transport, tmp, domain, params, live_view, probe=False)
        runs.append({"live_view": live_view, "deadline_hit_fraction": r["deadline_hit_fraction"],
                     "latency_us_p99": r["latency_us"]["p99"], "rate_hz": r["rate_hz"],
                     "live_view_cpu_percent": r["cpu_percent"].get("live_view"), "faults": r["faults"]})
    # A run in which the arm faulted measures the fault (see run_realtime): left out of the medians.
    median = {side: float(np.median([r["deadline_hit_fraction"] for r in runs if r["live_view"] == side
                                     and not r["faults"]] or [math.nan])) for side in (False, True)}
    return {"seconds": seconds, "runs": runs, "deadline_hit_fraction_without": median[False],
            "deadline_hit_fraction_with": median[True], "difference": median[True] - median[False],
            "faulted_runs": sum(bool(r["faults"]) for r in runs)}


def run_lockstep(sim_seconds: float, tmp: Path, domain: int, transport: str, params: list[str] = (),
                 composed: bool = False, live_view: bool = False) -> dict:
    """Simulated seconds per wall second in lockstep, from the driver's step times."""
    driver_log = tmp / "driver_lockstep.npz"
    graph = _start_graph("lockstep", "lockstep.log", transport, tmp, domain, params,
                         ["-p", f"gen3_driver:scenario_file:={_scenario(tmp, sim_seconds)}",
                          "-p", f"gen3_driver:timing_log_file:={driver_log}"] + (["--composed"] if composed else []),
                         live_view)
    try:
        graph.proc.wait(timeout=60.0 + 20.0 * sim_seconds)  # the scenario's end stops it
    except subprocess.TimeoutExpired:
        raise RuntimeError(f"the lockstep run did not end; log: {graph.log_path}") from None
    finally:
        graph.stop()
    d = np.load(driver_log)
    steps = d["step_s"][int(0.1 * len(d["step_s"])):]  # after the start-up
    wall = float(steps[-1] - steps[0])
    return {"lockstep_realtime_factor": (len(steps) - 1) * 1e-3 / wall, "sim_seconds": sim_seconds,
            "wall_seconds": wall,
            "latency_us": _percentiles(d["latency_us"][np.isfinite(d["latency_us"])], (50, 99))}


def run_offline(seconds: float) -> dict:
    from kinova_safe_compliance.bench.offline import offline_realtime_factor
    return {solver: offline_realtime_factor(seconds, solver=solver) for solver in ("osqp", "daqp")}


# --- the report --------------------------------------------------------------------------------

def machine() -> dict:
    """What the figures were measured on."""
    model = next((line.split(":", 1)[1].strip() for line in _read("/proc/cpuinfo").splitlines()
                  if line.startswith("model name")), platform.processor())
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
        fifo = True
    except (OSError, AttributeError):
        fifo = False
    from importlib import metadata
    versions = {}
    for dist in ("ros-jazzy-rclpy", "osqp", "daqp", "pin", "mujoco"):
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            pass
    return {"cpu": model, "cores": os.cpu_count(), "kernel": platform.release(),
            "python": platform.python_version(), "packages": versions,
            "rmw": os.environ.get("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp (default)"),
            "sched_fifo_allowed": fifo, "load_average_at_start": list(os.getloadavg())}


def _read(path: str) -> str:
    try:
        return Path(path).read_text()
    except OSError:
        return ""


def markdown(results: dict) -> str:
    """The short summary."""
    m, rt = results["machine"], results.get("realtime", {})
    lines = [f"# scripts/bench — {results['created']}", "",
             f"Machine: {m['cpu']}, {m['cores']} cores, Linux {m['kernel']}, Python {m['python']}, "
             f"rclpy {m['packages'].get('ros-jazzy-rclpy', '?')}, {m['rmw']}, SCHED_FIFO "
             f"{'allowed' if m['sched_fifo_allowed'] else 'not allowed'}; load average at start "
             f"{', '.join(f'{x:.2f}' for x in m['load_average_at_start'])}.", "",
             f"Command: `{results['command']}`", ""]
    if results.get("live_view"):
        lines += ["With `live_view --eager` next to the graph (every channel built at 100 Hz).", ""]
    if rt:
        lat = rt["latency_us"]
        lines += [f"## Realtime, {'composed (one process)' if results['composed'] else 'four processes'}, "
                  f"{rt['seconds']:.0f} s, transport {results['transport']}", "",
                  "| figure | value | target |", "|---|---|---|",
                  f"| rate_hz (joint states) | {rt['rate_hz']:.1f} | 1000 |",
                  f"| deadline_hit_fraction | {rt['deadline_hit_fraction']:.4f} | "
                  f"≥ {0.999 if results['composed'] else 0.995} |",
                  f"| latency_us p50 / p90 / p99 / max | {lat['p50']:.0f} / {lat['p90']:.0f} / {lat['p99']:.0f} / "
                  f"{lat['max']:.0f} | p99 < 1000 |",
                  f"| unanswered_fraction (no command with the state's stamp within 200 steps) | "
                  f"{rt['unanswered_fraction']:.4f} | |"]
        if "qp_us" in rt:
            lines += [f"| qp_us p50 / p99 | {rt['qp_us']['p50']:.0f} / {rt['qp_us']['p99']:.0f} | |",
                      f"| dynamics_us p50 / p99 | {rt['dynamics_us']['p50']:.0f} / {rt['dynamics_us']['p99']:.0f} | |",
                      f"| controller tick_us p50 / p99 (arrival → command sent) | {rt['tick_us']['p50']:.0f} / "
                      f"{rt['tick_us']['p99']:.0f} | |"]
        lines += ["", "CPU [% of one core]: " + ", ".join(f"{k} {v:.0f}" for k, v in rt["cpu_percent"].items()), ""]
    if "live_view_ab" in results:
        ab = results["live_view_ab"]
        lines += [f"Live view A/B ({len(ab['runs'])} interleaved runs of {ab['seconds']:g} s): deadline_hit_fraction "
                  f"median {ab['deadline_hit_fraction_without']:.4f} without, {ab['deadline_hit_fraction_with']:.4f} "
                  f"with (difference {ab['difference']:+.4f}; target within ±0.005).", ""]
    if "lockstep" in results:
        ls = results["lockstep"]
        lines += [f"Lockstep{' (composed)' if results['composed'] else ''}: lockstep_realtime_factor "
                  f"{ls['lockstep_realtime_factor']:.2f} (target ≥ 1; "
                  f"{ls['sim_seconds']:g} simulated s in {ls['wall_seconds']:.1f} s).", ""]
    if "offline" in results:
        parts = [f"{solver} {r['offline_realtime_factor']:.1f} (thread CPU time: {r['cpu_time_factor']:.1f}; "
                 f"µs per step sim / estimator / controller {r['step_us']['sim']['median']:.0f} / "
                 f"{r['step_us']['estimator']['median']:.0f} / {r['step_us']['controller']['median']:.0f})"
                 for solver, r in results["offline"].items()]
        lines += [f"Offline (cores without DDS): offline_realtime_factor {'; '.join(parts)} (target ≥ 20).", ""]
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="bench", description=__doc__.split("\n\n")[0])
    parser.add_argument("--seconds", type=float, default=30.0, help="[s] measured realtime window")
    parser.add_argument("--warmup", type=float, default=7.0,
                        help="[s] realtime run before measuring (torque mode starts at 5 s)")
    parser.add_argument("--composed", action="store_true", help="the four nodes in one process")
    parser.add_argument("--transport", choices=TRANSPORTS, default=None,
                        help="see bringup --transport (default: shm on one host, the deployment's with --deployment)")
    parser.add_argument("--deployment", type=Path, default=None, metavar="FILE",
                        help="the graph split over the test bed's hosts as FILE says (root; "
                             "kinova_safe_compliance/tools/bench_deployment.py)")
    parser.add_argument("--link-delay-ms", type=float, default=0.1, help="[ms] --deployment: one-way delay of the links")
    parser.add_argument("--link-jitter-ms", type=float, default=0.02, help="[ms] --deployment: ± spread of the delay")
    parser.add_argument("--link-fabric", choices=("relay", "veth"), default="relay",
                        help="--deployment: the relay's emulated links, or a kernel bridge (no delay: the baseline)")
    parser.add_argument("--faults", action="store_true",
                        help="--deployment: also 5 %% loss, a 0.2 s cut and the F/T box unplugged for 1 s")
    parser.add_argument("--lockstep-seconds", type=float, default=5.0, help="[s] simulated; 0 skips the lockstep run")
    parser.add_argument("--offline-seconds", type=float, default=5.0, help="[s] simulated; 0 skips the offline run")
    parser.add_argument("--json", type=Path, default=None, help="default: <out>/bench.json")
    parser.add_argument("--out", type=Path, default=None, help="default: runs/bench-<time>/")
    parser.add_argument("--docs", type=Path, default=None, metavar="PAGE",
                        help="also write this run's figures to PAGE (docs/performance.md) from its JSON")
    parser.add_argument("-p", "--param", action="append", default=[], metavar="NODE:NAME:=VALUE",
                        help="a parameter for bringup (repeatable), e.g. qp_controller:qp_solver:=daqp")
    parser.add_argument("--live-view", action="store_true",
                        help="run the graphs with live_view (every channel built): what it costs the graph")
    parser.add_argument("--live-view-ab", type=int, default=0, metavar="PAIRS",
                        help="then PAIRS interleaved realtime runs without and with live_view (its cost)")
    parser.add_argument("--min-rate-hz", type=float, default=0.0,
                        help="exit 1 when the joint-state rate is below this (CI: a gross regression)")
    return parser


def headline(results: dict) -> dict:
    """The figures a reader looks for first, at the JSON's top level."""
    flat = {"rate_hz": results["realtime"]["rate_hz"],
            "deadline_hit_fraction": results["realtime"]["deadline_hit_fraction"],
            "latency_us": results["realtime"]["latency_us"]}
    if "lockstep" in results:
        flat["lockstep_realtime_factor"] = results["lockstep"]["lockstep_realtime_factor"]
    if "offline" in results:
        flat["offline_realtime_factor"] = {s: r["offline_realtime_factor"] for s, r in results["offline"].items()}
    return flat


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.deployment is not None:
        from kinova_safe_compliance.tools.bench_deployment import main as bench_deployment

        return bench_deployment(args, argv)
    args.transport = args.transport or "shm"
    created = datetime.now().strftime("%Y%m%d-%H%M%S")
    out = args.out or Path("runs") / f"bench-{created}"
    out.mkdir(parents=True, exist_ok=True)
    results = {"created": created, "command": "scripts/bench " + " ".join(argv if argv is not None else sys.argv[1:]),
               "composed": args.composed, "transport": args.transport, "live_view": args.live_view,
               "machine": machine()}
    domain = default_domain_id()  # the caller's ROS_DOMAIN_ID, else a free one
    try:
        with tempfile.TemporaryDirectory(prefix="bench_") as tmp:
            tmp = Path(tmp)
            try:
                print(f"bench: realtime, {args.seconds:g} s ...", file=sys.stderr, flush=True)
                results["realtime"] = run_realtime(args.seconds, args.warmup, args.composed, args.transport, tmp,
                                                   domain, args.param, args.live_view)
                if args.live_view_ab > 0:
                    results["live_view_ab"] = run_live_view_ab(args.live_view_ab, args.seconds, args.warmup,
                                                               args.transport, tmp, domain, args.param)
                if args.lockstep_seconds > 0:
                    print(f"bench: lockstep, {args.lockstep_seconds:g} simulated s ...", file=sys.stderr, flush=True)
                    results["lockstep"] = run_lockstep(args.lockstep_seconds, tmp, domain, args.transport, args.param,
                                                       args.composed, args.live_view)
                if args.offline_seconds > 0:
                    print(f"bench: offline, {args.offline_seconds:g} simulated s per solver ...", file=sys.stderr,
                          flush=True)
                    results["offline"] = run_offline(args.offline_seconds)
            finally:  # the per-step logs and the graphs' output, for a closer look (or a failure's)
                for path in [*tmp.glob("*.npz"), *tmp.glob("*.log")]:
                    shutil.copy(path, out / path.name)
    except (RuntimeError, OSError) as error:
        print(f"bench: failed: {error}", file=sys.stderr)
        return 1
    results = {**headline(results), **results}
    json_path = args.json or out / "bench.json"
    json_path.parent.mkdir(parents=True, exist_ok=True)
    json_path.write_text(json.dumps(results, indent=2) + "\n")
    summary = markdown(results)
    (out / "bench.md").write_text(summary + "\n")
    print(summary)
    print(f"bench: wrote {json_path} and {out / 'bench.md'}", file=sys.stderr)
    if args.docs:
        args.docs.parent.mkdir(parents=True, exist_ok=True)
        args.docs.write_text(render_performance(results, str(json_path)), encoding="utf-8")
        print(f"bench: wrote {args.docs}", file=sys.stderr)
    if args.min_rate_hz and not results["rate_hz"] >= args.min_rate_hz:
        print(f"bench: FAIL: rate {results['rate_hz']:.1f} Hz < {args.min_rate_hz:g} Hz", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
