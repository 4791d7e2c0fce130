"""``bench --deployment FILE``: the graph split over hosts as the file says, measured in the test bed
(:mod:`kinova_safe_compliance.tools.netbed`, root): each host a network namespace, the links the
user-space relay's (``--link-delay-ms``, ``--link-jitter-ms``; 0.1 ± 0.02 ms by default).

1. **Realtime across hosts**: each host runs ``bringup --deployment FILE --host H``; the arm in
   torque mode (from 5 s) holds a 1.25 kg payload; after ``--warmup``, ``--seconds`` are measured
   from the driver's per-step log as ``scripts/bench`` measures one host (rate, latency from
   the joint state's publication to the answering command's arrival, deadline hits), with the
   CPU of each node process.
2. **Lockstep across hosts**: a ``--lockstep-seconds`` scenario across the hosts and the same
   on one host: ``lockstep_realtime_factor`` and whether the final state digests agree
   (``bit_for_bit``).
3. **Faults** (``--faults``), each a realtime run with a bag recorded on the driver's host
   (joint states, the driver's status, ``/diagnostics``):

   * ``loss``: 5 % of the frames lost both ways on the driver's link, from the graph's start;
   * ``cut``: the link down for 0.2 s, 2 s into the window; the driver's watchdog stops the arm
     (Kortex), and the scenario clears the fault 1.5 s later and starts torque mode again, no
     node restarted;
   * ``box_unplugged``: the F/T box's host off its link for 1 s (its own host: the deployment's,
     or ``config/deployments/ft_box_host.yaml``).

   Figures per fault: the arm's faults, the deadline hits and latency before, during and after,
   the F/T records the wrench publisher counted lost, the relay's lost frames, the largest step
   of any joint's measured torque around the fault and the return (against the quiet window's),
   and the time from the return to the first wrench record again.

Writes ``<out>/deployment.json`` and ``<out>/deployment.md``; ``--docs docs/deployment.md``
replaces that page's generated block (between its ``bench --deployment`` markers).
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

import numpy as np

from kinova_safe_compliance.experiments.processes import default_domain_id, free_udp_port
from kinova_safe_compliance.resources import share_dir
from kinova_safe_compliance.tools.bench import (_cpu_ticks, _node_processes, _percentiles, machine, summarise_driver)
from kinova_safe_compliance.tools.bringup import stop_process_groups
from kinova_safe_compliance.tools.deployment import Deployment, load_deployment
from kinova_safe_compliance.wire.topics import TOPICS

__all__ = ["FAULTS", "main", "render_block", "torque_steps"]

FAULTS = ("loss", "cut", "box_unplugged")
_TORQUE_MODE_S = 5.0  # [s] sim time of start_torque_mode
_FAULT_AT_S = 2.0  # [s] into the measured window
_CUT_S = 0.2  # [s] the link down
_UNPLUG_S = 1.0  # [s] the box's link down
_RECOVER_AFTER_S = 1.5  # [s] after the cut: clear_faults, then start_torque_mode 0.2 s later
_LOSS = 0.05
BEGIN, END = "<!-- bench --deployment: begin -->", "<!-- bench --deployment: end -->"


@dataclasses.dataclass
class _Host:
    process: subprocess.Popen
    log: Path


def _scenario(path: Path, events: list[tuple[float, str]]) -> Path:
    lines = ["- {t: 0.0, action: attach_payload, mass: 1.25}", f"- {{t: {_TORQUE_MODE_S}, action: start_torque_mode}}"]
    lines += [f"- {{t: {t:.3f}, action: {action}}}" for t, action in events]
    path.write_text("\n".join(lines) + "\n")
    return path


def _wait_for(log: Path, pattern: str, timeout_s: float, processes) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if log.is_file() and pattern in log.read_text(errors="replace"):
            return True
        if any(p.poll() is not None for p in processes):
            return False
        time.sleep(0.05)
    return False


class _BedGraph:
    """One run of the deployment's graph in a bed: the hosts' bringups (and a recorder)."""

    def __init__(self, path: Path, deployment: Deployment, link, tmp: Path, domain: int, mode: str, name: str,
                 transport: str | None = None, fabric: str = "relay"):
        from kinova_safe_compliance.tools.netbed import Bed

        self.path, self.deployment, self.tmp, self.mode, self.name = path, deployment, tmp, mode, name
        self.transport = transport
        self.bed = Bed(list(deployment.hosts), link, grace_s=30.0, fabric=fabric)
        self.env = dict(os.environ, ROS_DOMAIN_ID=str(domain), PYTHONUNBUFFERED="1")
        self.hosts: dict[str, _Host] = {}
        self.recorder: _Host | None = None
        self.driver_host = deployment.host_of("gen3_driver")

    def __enter__(self) -> "_BedGraph":
        self.bed.up()
        wanted = {host: self.deployment.address(host) for host in self.deployment.hosts}
        if self.bed.addresses != wanted:
            self.bed.down()
            raise RuntimeError(f"deployment {self.path}: the bed gives the hosts {self.bed.addresses}, the file "
                               f"{wanted}; give the hosts 10.77.0.1, .2, ... in their order")
        return self

    def __exit__(self, *exc) -> None:
        self.bed.down()

    def _log(self, what: str) -> Path:
        return self.tmp / f"{self.name}_{what}.log"

    def _run(self, host: str, argv: list[str], what: str) -> _Host:
        log = self._log(what)
        with open(log, "w") as out:
            process = self.bed.run(host, argv, stdout=out, stderr=subprocess.STDOUT, env=self.env)
        return _Host(process, log)

    def record(self, bag: Path, topics: list[str]) -> None:
        """A recorder on the driver's host, with the nodes' transport, before the graph starts."""
        from kinova_safe_compliance.tools.deployment import transport_environment

        plan = self.deployment.plan(self.driver_host, transport=self.transport)
        env = transport_environment(self.env, plan.transport, plan.discovery, plan.static_peers)
        log = self._log("recorder")
        with open(log, "w") as out:
            process = self.bed.run(self.driver_host, [sys.executable, "-m", "kinova_safe_compliance.tools.bag_record",
                                                      "-o", str(bag), "--topics", *topics],
                                   stdout=out, stderr=subprocess.STDOUT, env=env)
        self.recorder = _Host(process, log)
        if not _wait_for(log, "bag_record: recording", 60.0, [process]):
            raise RuntimeError(f"the recorder did not start; log: {log}")

    def start(self, driver_params: list[str], control_params: list[str] = ()) -> float:
        """Every host's bringup, the driver's last; the monotonic time its graph was up."""
        box = self.deployment.ft_box
        box_netns = self.bed.namespaces[box] if not self.deployment.hosts[box]["nodes"] else ""
        port = free_udp_port()
        order = sorted((h for h, spec in self.deployment.hosts.items() if spec["nodes"]),
                       key=lambda h: h == self.driver_host)
        for host in order:
            argv = [sys.executable, "-m", "kinova_safe_compliance.tools.bringup", "--deployment", str(self.path),
                    "--host", host, "--mode", self.mode, "-p", f"gen3_driver:ft_box.port:={port}",
                    "-p", f"wrench_publisher:sensor_port:={port}"]
            argv += ["--transport", self.transport] if self.transport else []
            if host == self.driver_host:
                argv += [*(["--ft-box-netns", box_netns] if box_netns else []), *driver_params]
            if "qp_controller" in self.deployment.hosts[host]["nodes"]:
                argv += list(control_params)
            self.hosts[host] = self._run(host, argv, host)
            if not _wait_for(self.hosts[host].log, "graph up", 90.0, [self.hosts[host].process]):
                raise RuntimeError(f"host {host}'s graph did not come up; log: {self.hosts[host].log}")
        return time.monotonic()

    def node_pids(self) -> dict[int, str]:
        return {pid: name for h in self.hosts.values() for pid, name in _node_processes(h.process.pid).items()}

    def stop(self) -> None:
        """The driver's host first (its per-step log), then the others, then the recorder."""
        stop_process_groups([self.hosts[self.driver_host].process] if self.driver_host in self.hosts else [], 30.0)
        stop_process_groups([h.process for name, h in self.hosts.items() if name != self.driver_host], 30.0)
        if self.recorder is not None:
            stop_process_groups([self.recorder.process], 30.0)

    def log_text(self, host: str) -> str:
        return self.hosts[host].log.read_text(errors="replace")


def _window(d, start: float, end: float) -> dict:
    keep = (d["step_s"] >= start) & (d["step_s"] <= end)
    if keep.sum() < 2:
        return {"steps": int(keep.sum())}
    return summarise_driver(d["step_s"][keep], d["latency_us"][keep], d["on_time"][keep])


def torque_steps(stamp_ns: np.ndarray, effort: np.ndarray, spans: dict[str, tuple[float, float]]) -> dict:
    """The largest step of any joint's measured torque between consecutive joint states (1 ms
    apart: a state the recorder missed would merge two steps) [N·m], per named span of wall time
    [s since the epoch]."""
    t = stamp_ns[1:] * 1e-9
    consecutive = np.diff(stamp_ns) < 1.5e6
    steps = np.where(consecutive, np.abs(np.diff(effort, axis=0)).max(axis=1), 0.0)
    return {name: float(steps[(t >= a) & (t <= b)].max()) if ((t >= a) & (t <= b)).any() else float("nan")
            for name, (a, b) in spans.items()}


_STAMPED = re.compile(r"^\[(\w+)\] \[(\w+)\] \[(\d+\.\d+)\] \[\w+\]: (.*)$")


def _events(logs: dict, zero: float, nodes) -> list[tuple[float, str]]:
    """The WARN and INFO lines of ``nodes`` in the hosts' logs from ``zero`` − 1 s on: (seconds from
    ``zero``, "node: text")."""
    found = []
    for log in logs.values():
        for line in log.splitlines():
            match = _STAMPED.match(line)
            if match and f"[{match.group(1)}]" in nodes and float(match.group(3)) >= zero - 1.0:
                found.append((round(float(match.group(3)) - zero, 3), f"{match.group(1)}: {match.group(4)}"))
    return sorted(found)


def _faults(log: str) -> list[str]:
    return [line.split("]: ", 1)[-1] for line in log.splitlines() if "[gen3_driver]: fault at t =" in line]


def run_realtime(path: Path, deployment: Deployment, link, seconds: float, warmup: float, tmp: Path, domain: int,
                 fault: str | None = None, transport: str | None = None, fabric: str = "relay") -> dict:
    """One realtime run across the bed's hosts, optionally with ``fault`` (see the module docstring)."""
    name = fault or "realtime"
    driver_log, controller_log, bag = tmp / f"{name}_driver.npz", tmp / f"{name}_controller.npz", tmp / f"{name}_bag"
    fault_sim_s = warmup + _FAULT_AT_S  # ≈ the simulation's time at the fault (it starts with the graph)
    events = [(fault_sim_s + _RECOVER_AFTER_S, "clear_faults"),
              (fault_sim_s + _RECOVER_AFTER_S + 0.2, "start_torque_mode")] if fault == "cut" else []
    scenario = _scenario(tmp / f"{name}_scenario.yaml", events)
    with _BedGraph(path, deployment, link, tmp, domain, "realtime", name, transport, fabric) as graph:
        if fault:
            graph.record(bag, [TOPICS.gen3.joint_states, TOPICS.gen3.status, TOPICS.diagnostics])
        up = graph.start(["-p", f"gen3_driver:scenario_file:={scenario}",
                          "-p", f"gen3_driver:timing_log_file:={driver_log}"],
                         ["-p", f"qp_controller:timing_log_file:={controller_log}"])
        up_wall = time.time() - (time.monotonic() - up)
        others = [h for h in deployment.hosts if h != graph.driver_host]
        if fault == "loss":  # from the start: discovery, torque mode and the window all see it
            lossy = dataclasses.replace(link, loss=_LOSS)
            for other in others:
                graph.bed.set_link(graph.driver_host, other, lossy)
        time.sleep(max(warmup - (time.monotonic() - up), 0.0))
        pids = graph.node_pids()
        before, start = {pid: _cpu_ticks(pid) for pid in pids}, time.monotonic()
        marks = {"window_wall": time.time(), "up_wall": up_wall}
        if fault in ("cut", "box_unplugged"):
            time.sleep(_FAULT_AT_S)
            host = others[0] if fault == "cut" else deployment.ft_box
            duration = _CUT_S if fault == "cut" else _UNPLUG_S
            marks |= {"at": time.monotonic(), "wall": time.time(), "host": host, "seconds": duration}
            graph.bed.cut(host, duration)
        time.sleep(max(start + seconds - time.monotonic(), 0.0))
        after, end = {pid: _cpu_ticks(pid) for pid in pids}, time.monotonic()
        relay = graph.bed.stats() if fabric == "relay" else None
        graph.stop()
        logs = {host: graph.log_text(host) for host in graph.hosts}
    hz = os.sysconf("SC_CLK_TCK")
    cpu = {name: round(100.0 * (after[pid] - before[pid]) / hz / (end - start), 1)
           for pid, name in pids.items() if before.get(pid) is not None and after.get(pid) is not None}
    if not driver_log.is_file():
        raise RuntimeError(f"the driver wrote no timing log; log: {tmp / f'{name}_{graph.driver_host}.log'}")
    d = np.load(driver_log)
    result = {"window": _window(d, start, end), "faults": _faults(logs[graph.driver_host]),
              "cpu_percent": dict(sorted(cpu.items())), "seconds": end - start,
              "relay": relay and {"late_us_p99": relay["late"]["p99_us"],
                                  "lost": {k: v["lost"] + v["dropped_down"] for k, v in relay["links"].items()}}}
    if controller_log.is_file():
        c = np.load(controller_log)
        result["tick_us"] = _percentiles(c["tick_us"][-result["window"]["steps"]:], (50, 99))
    if fault:
        result |= _fault_figures(fault, d, bag, start, end, marks, logs, graph.driver_host)
    return result


def _fault_figures(fault: str, d, bag: Path, start: float, end: float, marks: dict, logs: dict, driver_host: str):
    from kinova_safe_compliance.bags import read_bag
    from kinova_safe_compliance.experiments.exactness import final_counters

    out: dict = {"fault": fault}
    counters = final_counters(bag) if bag.exists() else {}
    wp = counters.get("wrench_publisher", {})
    out["ft_records"] = {key: int(wp[key]) for key in ("records", "lost", "streams_lost", "start_requests")
                         if key in wp}
    out["driver_counters"] = {k: v for k, v in counters.get("gen3_driver", {}).items()
                              if k in ("missed_ticks", "commands_rejected", "faults", "servoing_mode")}
    joints = read_bag(bag, [TOPICS.gen3.joint_states]).get(TOPICS.gen3.joint_states) if bag.exists() else None
    if joints is None or len(joints.stamp_ns) < 3:
        return out
    window_wall = (marks["window_wall"], marks["window_wall"] + (end - start))
    if fault == "loss":
        out["torque_step_nm"] = torque_steps(joints.stamp_ns, joints.values["effort"], {"quiet": window_wall})
        return out
    at, wall, cut = marks["at"], marks["wall"], marks["seconds"]
    back = at + cut
    out["cut"] = {"host": marks["host"], "seconds": cut}
    out["before"] = _window(d, start, at)
    out["during"] = _window(d, at, back)
    recovered = back + (_RECOVER_AFTER_S + 0.7 if fault == "cut" else 0.5)
    out["after"] = _window(d, recovered, end)
    spans = {"first_torque_mode": (marks["up_wall"] + _TORQUE_MODE_S - 1.0, marks["up_wall"] + _TORQUE_MODE_S + 1.5),
             "quiet": (window_wall[0], wall), "held": (wall + 0.03, wall + cut),
             "return": (wall + cut, wall + cut + 0.5)}
    if fault == "cut":
        again = wall + _RECOVER_AFTER_S + 0.2  # start_torque_mode, in wall time
        spans["torque_mode_again"] = (again - 0.3, again + 1.0)
    out["torque_step_nm"] = torque_steps(joints.stamp_ns, joints.values["effort"], spans)
    if fault == "box_unplugged":  # what the F/T path said, in seconds from the unplugging
        out["events"] = _events(logs, wall, ("[wrench_publisher]", "[torque_estimator]"))
        resumed = [t for t, line in out["events"] if "records from" in line and t > cut]
        out["ft_resumed_after_return_s"] = round(resumed[0] - cut, 3) if resumed else None
    if fault == "cut":
        out["torque_mode_again"] = [line.split("]: ", 1)[-1] for line in logs[driver_host].splitlines()
                                    if "TORQUE on joint_1..joint_7" in line][-1:]
    return out


def run_lockstep(path: Path, deployment: Deployment, link, sim_seconds: float, tmp: Path, domain: int,
                 transport: str | None = None) -> dict:
    """Lockstep across the hosts and on one host: the factor and the digests."""
    from kinova_safe_compliance.tools.bench import _Graph, _env

    scenario = _scenario(tmp / "lockstep_scenario.yaml", [(sim_seconds, "end")])
    driver_log = tmp / "lockstep_driver.npz"
    with _BedGraph(path, deployment, link, tmp, domain, "lockstep", "lockstep", transport) as graph:
        graph.start(["-p", f"gen3_driver:scenario_file:={scenario}",
                     "-p", f"gen3_driver:timing_log_file:={driver_log}"])
        driver = graph.hosts[graph.driver_host].process
        try:
            driver.wait(timeout=60.0 + 20.0 * sim_seconds)
        except subprocess.TimeoutExpired:
            raise RuntimeError("the lockstep run across hosts did not end") from None
        graph.stop()
        across = _digest(graph.log_text(graph.driver_host))
    port = free_udp_port()
    one = _Graph(["--mode", "lockstep", "-p", f"gen3_driver:scenario_file:={scenario}",
                  "-p", f"gen3_driver:ft_box.port:={port}", "-p", f"wrench_publisher:sensor_port:={port}"],
                 _env(domain), tmp / "lockstep_one_host.log")
    try:
        one.proc.wait(timeout=60.0 + 20.0 * sim_seconds)
    finally:
        one.stop()
    single = _digest(Path(one.log_path).read_text(errors="replace"))
    d = np.load(driver_log)
    steps = d["step_s"][int(0.1 * len(d["step_s"])):]
    return {"lockstep_realtime_factor": (len(steps) - 1) * 1e-3 / float(steps[-1] - steps[0]),
            "sim_seconds": sim_seconds, "digest_across_hosts": across, "digest_one_host": single,
            "bit_for_bit": across is not None and across == single}


def _digest(log: str) -> str | None:
    found = re.findall(r"state digest ([0-9a-f]+)", log)
    return found[-1] if found else None


# --- the report --------------------------------------------------------------------------------

def _fmt(window: dict, key: str, digits: int = 4) -> str:
    value = window.get(key)
    return "–" if value is None or value != value else f"{value:.{digits}f}"


def render_block(results: dict) -> str:
    """The generated block of docs/deployment.md (Markdown tables of the figures)."""
    rt, link = results["realtime"], results["link"]
    w = rt["window"]
    speed = results.get("host_speed", {}).get("offline_realtime_factor_osqp", float("nan"))
    lines = [BEGIN, "", f"Run {results['created']} (`{results['command']}`), deployment `{results['deployment']}`, "
             f"transport {results['transport']}, link {link['delay_ms']:g} ± {link['jitter_ms']:g} ms "
             f"({'kernel bridge' if results.get('fabric') == 'veth' else 'relay'}), "
             f"{rt['seconds']:.0f} s windows; machine: {results['machine']['cpu']}, {results['machine']['cores']} "
             f"cores, offline_realtime_factor {speed:.1f} "
             "at the start (the host's speed: figures of runs at different speeds do not compare).", "",
             "| figure | measured | target |", "|---|---|---|",
             f"| deadline_hit_fraction | {_fmt(w, 'deadline_hit_fraction')} | ≥ 0.99 |",
             f"| latency p50 / p99 / max [µs] | {w['latency_us']['p50']:.0f} / {w['latency_us']['p99']:.0f} / "
             f"{w['latency_us']['max']:.0f} | p99 ≤ 1500 |",
             f"| rate [Hz] | {w['rate_hz']:.1f} | 1000 |",
             f"| faults | {len(rt['faults'])} | 0 |"]
    if "lockstep" in results:
        ls = results["lockstep"]
        lines.append(f"| lockstep across hosts | {'bit for bit' if ls['bit_for_bit'] else 'DIFFERS'} "
                     f"({ls['digest_across_hosts']} vs {ls['digest_one_host']}); lockstep_realtime_factor "
                     f"{ls['lockstep_realtime_factor']:.2f} | bit for bit |")
    lines += ["", "CPU [% of one core]: " + ", ".join(f"{k} {v:.0f}" for k, v in rt["cpu_percent"].items()), ""]
    faults = results.get("faults", {})
    if faults:
        lines += ["| fault | arm faults | deadline hits before / during / after | latency p99 after [µs] | "
                  "F/T records lost / received | "
                  "largest torque step [N·m]: torque mode's start / in torque mode / held / link back / restart |",
                  "|---|---|---|---|---|---|"]
        for name, f in faults.items():
            if "error" in f:
                lines.append(f"| {name} | run failed: {f['error']} | | | | |")
                continue
            windows = [f.get(k, f["window"] if k == "during" and "before" not in f else {}) for k in
                       ("before", "during", "after")]
            hits = " / ".join(_fmt(x, "deadline_hit_fraction", 3) for x in windows) if "before" in f \
                else _fmt(f["window"], "deadline_hit_fraction", 4) + " (whole window)"
            after = f.get("after", f["window"])
            p99 = after.get("latency_us", {}).get("p99", float("nan"))
            ft = f.get("ft_records", {})
            steps = f.get("torque_step_nm", {})
            lines.append(f"| {name} | {len(f['faults'])}{': ' + f['faults'][0] if f['faults'] else ''} | {hits} | "
                         f"{p99:.0f} | {ft.get('lost', '–')} / {ft.get('records', '–')} | "
                         + " / ".join(f"{steps[k]:.2f}" if k in steps else "–"
                                      for k in ("first_torque_mode", "quiet", "held", "return", "torque_mode_again"))
                         + " |")
        lines.append("")
    lines.append(END)
    return "\n".join(lines)


def write_docs(page: Path, block: str) -> None:
    text = page.read_text(encoding="utf-8") if page.is_file() else f"# Deployment\n\n{BEGIN}\n{END}\n"
    if BEGIN not in text or END not in text:
        raise RuntimeError(f"{page} has no generated block ({BEGIN} … {END})")
    head, rest = text.split(BEGIN, 1)
    page.write_text(head + block + rest.split(END, 1)[1], encoding="utf-8")


def main(args, argv) -> int:
    from kinova_safe_compliance.tools.netbed import LinkSpec, NetbedError

    created = datetime.now().strftime("%Y%m%d-%H%M%S")
    out = args.out or Path("runs") / f"deployment-{created}"
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / "raw"
    tmp.mkdir(exist_ok=True)
    path = args.deployment
    deployment = load_deployment(path)
    link = LinkSpec(delay_ms=args.link_delay_ms, jitter_ms=args.link_jitter_ms)
    domain = default_domain_id()
    results = {"created": created, "command": "scripts/bench " + " ".join(argv if argv is not None else sys.argv[1:]),
               "deployment": str(path), "transport": args.transport or deployment.transport,
               "fabric": args.link_fabric, "link": {"delay_ms": link.delay_ms, "jitter_ms": link.jitter_ms},
               "machine": machine()}
    try:
        # This machine's speed varies by the hour (the same code held 0.99 of the deadlines at one
        # speed and 0.6 at another): the cores' offline factor is the yardstick of the run.
        from kinova_safe_compliance.bench.offline import offline_realtime_factor
        results["host_speed"] = {"offline_realtime_factor_osqp": offline_realtime_factor(2.0, solver="osqp")[
            "offline_realtime_factor"]}
        print(f"bench: realtime across {len(deployment.hosts)} hosts, {args.seconds:g} s ...", file=sys.stderr,
              flush=True)
        results["realtime"] = run_realtime(path, deployment, link, args.seconds, args.warmup, tmp, domain,
                                           transport=args.transport, fabric=args.link_fabric)
        if args.lockstep_seconds > 0:
            print(f"bench: lockstep across hosts and on one, {args.lockstep_seconds:g} simulated s ...",
                  file=sys.stderr, flush=True)
            results["lockstep"] = run_lockstep(path, deployment, link, args.lockstep_seconds, tmp, domain,
                                               args.transport)
        if args.faults:
            results["faults"] = {}
            box_path = path if not deployment.hosts[deployment.ft_box]["nodes"] else \
                share_dir() / "config" / "deployments" / "ft_box_host.yaml"
            for fault in FAULTS:
                print(f"bench: fault {fault} ...", file=sys.stderr, flush=True)
                where = (box_path, load_deployment(box_path)) if fault == "box_unplugged" else (path, deployment)
                try:
                    results["faults"][fault] = run_realtime(*where, link, args.seconds, args.warmup, tmp, domain, fault,
                                                            args.transport)
                except (RuntimeError, OSError, KeyError) as error:
                    results["faults"][fault] = {"error": str(error)}
    except (RuntimeError, OSError, NetbedError) as error:
        print(f"bench: failed: {error}", file=sys.stderr)
        return 1
    w = results["realtime"]["window"]
    results = {"deadline_hit_fraction": w["deadline_hit_fraction"], "latency_us": w["latency_us"], **results}
    (out / "deployment.json").write_text(json.dumps(results, indent=2) + "\n")
    block = render_block(results)
    (out / "deployment.md").write_text(block + "\n")
    print(block)
    print(f"bench: wrote {out / 'deployment.json'} and {out / 'deployment.md'}", file=sys.stderr)
    if args.docs:
        write_docs(args.docs, block)
        print(f"bench: wrote {args.docs}", file=sys.stderr)
    return 0
