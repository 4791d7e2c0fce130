"""``bag_replay``: replay a rosbag2 bag offline through the estimator, or online into a running graph.

``bag_replay offline BAG -o OUT`` runs the bag's ``/gen3/joint_states`` and ``/ft_sensor/wrench``
through the torque estimator exactly as the ``torque_estimator`` node does (the same pairing
class, :class:`~kinova_safe_compliance.estimation.pipeline.EstimatorPipeline`, and the node's
parameters: ``config/torque_estimator.yaml``, ``--config``, ``-p name:=value``), without DDS,
and writes what the node would publish — ``/torque_estimator/{external_torque, residual,
ft_filtered, ee_wrench}`` — as a new bag, or as arrays when OUT ends in ``.npz``. For a lockstep
bag the outputs equal the recorded ones bit for bit (``--compare`` checks it). With ``--controller``
the bag's joint states and recorded τ̂e also go through the qp_controller's
:class:`~kinova_safe_compliance.control.pipeline.ControllerPipeline` (its parameters:
``config/qp_controller.yaml``, ``--controller-config``, ``--controller-param``), and its
``/gen3/joint_command`` is written too: for a lockstep bag, every recorded command bit for bit.
Outputs are staged in ``OUT.partial`` and renamed when complete.

``bag_replay online BAG`` publishes the bag's topics (raw CDR, no re-encoding) at the recorded
timing, ``--rate`` times faster, or ``--fast``, with ``/clock``: the bag's own when it has one,
else the header stamps of the replayed messages (for nodes with ``use_sim_time``). The graph's
1 kHz topics are best effort, so a node that is slower than the replay drops samples;
``--answered-by TOPIC`` paces the replay like the lockstep driver instead: each joint state only
after the previous one's answer (its stamp on TOPIC) arrived, so a lockstep bag replayed into a
live torque_estimator gives the recorded τ̂e bit for bit.

A missing or corrupt bag, or one with the wrong message types, ends with one line on stderr and
exit code 1. A bag whose MCAP file is unfinished (a killed recorder's ``<out>.partial/<name>``, or
a file cut short) is replayed up to its last complete chunk, after one ``bag_replay: warning:``
line on stderr that says how many messages and how much time that is.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
import warnings
from pathlib import Path

import yaml

from kinova_safe_compliance.bags import (
    BagError,
    BagRecoveredWarning,
    bag_topics,
    header_stamp_ns,
    in_stamp_order,
    iter_messages,
)
from kinova_safe_compliance.wire.topics import TOPICS

__all__ = ["build_parser", "main"]

_NS = 1_000_000_000


def _parse_params(items: list[str]) -> dict:
    out = {}
    for item in items:
        name, sep, value = item.partition(":=")
        if not sep or not name:
            raise BagError(f"-p takes name:=value, got {item!r}")
        out[name] = yaml.safe_load(value)
    return out


# --- offline --------------------------------------------------------------------------------

def _offline(args) -> int:
    from kinova_safe_compliance.bags.replay import estimator_parameters, is_lockstep, read_inputs, replay_estimator

    out = Path(args.output)
    if out.exists():
        raise BagError(f"{out} exists already; choose another output path")
    overrides = _parse_params(args.param)
    for name, value in (("residual_gain", args.residual_gain), ("use_ft_sensor", args.use_ft_sensor),
                        ("sync_timeout_s", args.sync_timeout)):
        if value is not None:
            overrides[name] = value
    total = time.perf_counter()
    messages = read_inputs(args.bag)  # once, for the mode probe and the replay
    mode = args.mode
    if mode == "auto":
        mode = "lockstep" if is_lockstep(args.bag, messages=messages) else "realtime"
    params = estimator_parameters(args.config, {**_mode_parameters(mode, "torque_estimator"), **overrides})
    commands = _replay_controller(args, mode) if args.controller else None
    start, cpu = time.perf_counter(), time.process_time()
    result = replay_estimator(args.bag, params, outputs=args.outputs, messages=messages)
    elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu
    _write(args, out, mode, params, result, commands)
    _print_summary(mode, result, params, elapsed, cpu, time.perf_counter() - total)
    print(f"bag_replay: wrote {out}", flush=True)
    return _compare(args, result, commands) if args.compare else 0


def _mode_parameters(mode: str, node: str) -> dict:
    """``sync_timeout_s`` as bringup gives it to ``node`` in ``mode``."""
    from kinova_safe_compliance.timing_modes import mode_overrides

    return {"sync_timeout_s": mode_overrides(mode)[node]["sync_timeout_s"]}


def _replay_controller(args, mode: str):
    from kinova_safe_compliance.bags.replay import controller_parameters, replay_controller

    params = controller_parameters(args.controller_config,
                                   {**_mode_parameters(mode, "qp_controller"), **_parse_params(args.controller_param)})
    start = time.perf_counter()
    commands = replay_controller(args.bag, params)
    c = commands.counters
    print(f"bag_replay: controller: {c['joint_states']} joint states and {c['external_torques']} tau_hat_e -> "
          f"{c['commands']} commands ({c['sync_matched']} paired by stamp, {c['sync_missed']} not, "
          f"{c['fallbacks']} fallbacks, {c['repeats']} repeats) in {time.perf_counter() - start:.2f} s", flush=True)
    return commands


def _write(args, out: Path, mode: str, params: dict, result, commands) -> None:
    from kinova_safe_compliance.bags.replay import write_bag, write_npz

    if out.suffix == ".npz":
        write_npz(result, out, commands=commands)
    else:
        write_bag(result, out, storage=args.storage, commands=commands,
                  custom_data={"made_by": f"bag_replay offline {args.bag}", "mode": mode,
                               **{f"param.{k}": repr(v) for k, v in params.items()}})


def _print_summary(mode: str, result, params: dict, elapsed: float, cpu: float, total: float) -> None:
    span = (result.stamp_ns[-1] - result.stamp_ns[0]) / _NS + params["dt"] if len(result) else 0.0
    c = result.counters
    print(f"bag_replay: {mode} bag, {c['joint_states']} joint states and {c['wrenches']} wrenches "
          f"-> {len(result)} estimates ({c['sync_matched']} paired by stamp, {c['sync_missed']} not, "
          f"{c['joint_states_rejected']} joint states rejected) in {elapsed:.2f} s ({cpu:.2f} s CPU): "
          f"{span / max(elapsed, 1e-9):.1f}x real time ({span / max(cpu, 1e-9):.1f}x on CPU time); "
          f"{total:.2f} s in all (reading, mode probe, replay, writing): {span / max(total, 1e-9):.1f}x", flush=True)


def _compare(args, result, commands) -> int:
    from kinova_safe_compliance.bags.replay import compare_commands, compare_with_recorded

    report = compare_with_recorded(args.bag, result)
    if not report:
        print("bag_replay: --compare: the bag has no recorded /torque_estimator outputs", file=sys.stderr)
        return 3
    if commands is not None:
        report.update(compare_commands(args.bag, commands) or {})
    same = True
    for topic, r in report.items():
        same &= r["identical"] == r["recorded"] == r["replayed"]
        print(f"bag_replay: {topic}: {r['identical']} of {r['recorded']} recorded messages bit for bit "
              f"({r['replayed']} replayed, {r['missing']} recorded stamps not replayed), "
              f"max |difference| {r['max_abs_diff']:.3g}", flush=True)
    return 0 if same else 3


# --- online ---------------------------------------------------------------------------------

def _online(args, ros_args) -> int:
    import rclpy

    topics, available, synth_clock = _online_topics(args)
    rate = float("inf") if args.fast else args.rate
    if not rate > 0:
        raise BagError(f"--rate must be > 0, got {args.rate}")
    rclpy.init(args=ros_args)
    node = rclpy.create_node("bag_replay")
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    counts = dict.fromkeys(topics, 0)
    try:
        pubs, clock_pub = _online_publishers(node, args, topics, available, synth_clock, stop)
        print(f"bag_replay: playing {len(topics)} topics of {args.bag} at "
              f"{'full speed' if args.fast else f'{rate:g}x'}{', /clock from stamps' if synth_clock else ''}",
              flush=True)
        answers = _answers(node, args, available) if args.answered_by else None
        unanswered = _play(node, args, topics, pubs, clock_pub, rate, answers, counts, stop)
    finally:
        node.destroy_node()
        rclpy.shutdown()
    for topic, count in counts.items():
        print(f"bag_replay: {topic}: {count} messages published", flush=True)
    if args.answered_by:
        print(f"bag_replay: {unanswered} {args.step_topic} samples not answered on {args.answered_by} "
              f"within {args.answer_timeout:g} s", flush=True)
    return 0


def _online_topics(args) -> tuple[list, dict, bool]:
    """The topics to play (checked against the bag and the contract), the bag's topics, and
    whether to publish a /clock made from the header stamps."""
    from kinova_safe_compliance.contract import load_contract

    available = bag_topics(args.bag)
    topics = args.topics or list(available)
    missing = [t for t in topics if t not in available]
    if missing:
        raise BagError(f"{args.bag}: topics not in the bag: {', '.join(missing)}; it has {', '.join(available)}")
    if args.no_clock:
        topics = [t for t in topics if t != "/clock"]
    synth_clock = not args.no_clock and "/clock" not in topics
    contract = load_contract()
    expected = {t: contract.topic(t)["type"] for t in topics if t in contract.topics}
    wrong = [f"{t} is {available[t][0]}, the contract says {m}" for t, m in expected.items() if available[t][0] != m]
    if wrong:
        raise BagError(f"{args.bag}: {'; '.join(wrong)}")
    return topics, available, synth_clock


def _online_publishers(node, args, topics, available, synth_clock, stop) -> tuple[dict, object]:
    """One publisher per topic (QoS from the contract) and the /clock one, once discovered."""
    import rclpy
    from rclpy.qos import QoSProfile
    from rosgraph_msgs.msg import Clock

    from kinova_safe_compliance.contract import ContractError, message_type
    from kinova_safe_compliance.tools.bag_record import contract_qos as qos_for

    pubs = {}
    for topic in topics:
        try:
            qos = qos_for(topic)
        except ContractError:
            qos = QoSProfile(depth=10)
        pubs[topic] = node.create_publisher(message_type(available[topic][0]), topic, qos)
    clock_pub = node.create_publisher(Clock, "/clock", qos_for("/clock")) if synth_clock else None
    # Discovery: until every publisher has its subscribers (or --wait-timeout), then --delay,
    # so the first messages are not sent before anyone listens (best-effort topics drop them).
    deadline = time.monotonic() + args.wait_timeout
    while (time.monotonic() < deadline and not stop
           and any(pub.get_subscription_count() < args.subscribers for pub in pubs.values())):
        rclpy.spin_once(node, timeout_sec=0.01)
    deadline = time.monotonic() + args.delay
    while time.monotonic() < deadline and not stop:
        rclpy.spin_once(node, timeout_sec=0.01)
    return pubs, clock_pub


def _answers(node, args, available) -> set:
    """The stamps [ns] seen on ``--answered-by``, filled as the node spins."""
    from rclpy.qos import QoSProfile

    from kinova_safe_compliance.contract import load_contract, message_type
    from kinova_safe_compliance.tools.bag_record import contract_qos as qos_for

    answers: set = set()
    answer_type = message_type(available.get(args.answered_by, (None,))[0] or
                               load_contract().topic(args.answered_by)["type"])
    node.create_subscription(answer_type, args.answered_by,
                             lambda m: answers.add(m.header.stamp.sec * _NS + m.header.stamp.nanosec),
                             QoSProfile(depth=1000, reliability=qos_for(args.answered_by).reliability))
    return answers


def _play(node, args, topics, pubs, clock_pub, rate, answers, counts, stop) -> int:
    """Publish the bag's messages at ``rate`` (or each step once the last was answered); returns
    how many steps were not answered in time."""
    import rclpy
    from rosgraph_msgs.msg import Clock

    t0_bag = t0_wall = awaited = None
    clock_ns, unanswered = -1, 0
    messages = iter_messages(args.bag, topics)
    if answers is not None:
        messages = in_stamp_order(messages)
    for topic, msgtype, timestamp, raw in messages:
        if stop:
            break
        if t0_bag is None:
            t0_bag, t0_wall = timestamp, time.monotonic()
        if answers is not None and topic == args.step_topic:
            # Lockstep playback: the next sample only once the last one was answered.
            if awaited is not None:
                deadline = time.monotonic() + args.answer_timeout
                while awaited not in answers and time.monotonic() < deadline and not stop:
                    rclpy.spin_once(node, timeout_sec=0.001)
                unanswered += awaited not in answers
            awaited = header_stamp_ns(msgtype, raw)
        elif rate != float("inf"):
            due = t0_wall + (timestamp - t0_bag) / _NS / rate
            while (wait := due - time.monotonic()) > 0 and not stop:
                time.sleep(min(wait, 0.05))
        if clock_pub is not None:
            stamp = header_stamp_ns(msgtype, raw)
            if stamp is not None and stamp > clock_ns:
                clock_ns = stamp
                msg = Clock()
                msg.clock.sec, msg.clock.nanosec = divmod(stamp, _NS)
                clock_pub.publish(msg)
        pubs[topic].publish(raw)
        counts[topic] += 1
    return unanswered


# --- command line ---------------------------------------------------------------------------

def build_parser() -> argparse.ArgumentParser:
    from kinova_safe_compliance.bags.replay import ESTIMATOR_OUTPUTS

    parser = argparse.ArgumentParser(prog="bag_replay", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    off = sub.add_parser("offline", aliases=["estimate"],
                         help="run the bag through the estimator core (no DDS) and write its outputs")
    off.add_argument("bag", type=Path)
    off.add_argument("-o", "--output", type=Path, required=True, help="a new bag directory, or a .npz file")
    off.add_argument("--storage", choices=["mcap", "sqlite3"], default="mcap", help="of an output bag")
    off.add_argument("--outputs", nargs="+", default=list(ESTIMATOR_OUTPUTS), choices=list(ESTIMATOR_OUTPUTS),
                     metavar="TOPIC", help="output topics to write (default: all four; without "
                     f"{TOPICS.torque_estimator.ee_wrench} its pseudo-inverse is not computed)")
    off.add_argument("--config", type=Path, default=None,
                     help="torque_estimator params file (default: the package's config/torque_estimator.yaml)")
    off.add_argument("-p", "--param", action="append", default=[], metavar="NAME:=VALUE",
                     help="override one torque_estimator parameter (repeatable)")
    off.add_argument("--residual-gain", type=float, default=None, help="K_I [1/s] (= -p residual_gain:=...)")
    off.add_argument("--use-ft-sensor", type=lambda s: yaml.safe_load(s) is True, default=None, metavar="BOOL")
    off.add_argument("--sync-timeout", type=float, default=None, help="[s] (= -p sync_timeout_s:=...)")
    off.add_argument("--mode", choices=["auto", "lockstep", "realtime"], default="auto",
                     help="the run's timing mode, for sync_timeout_s as bringup sets it (auto: from the stamps)")
    off.add_argument("--compare", action="store_true",
                     help="compare with the bag's recorded /torque_estimator outputs; exit 3 unless bit for bit")
    off.add_argument("--controller", action="store_true",
                     help="also replay the qp_controller on the bag's joint states and recorded tau_hat_e and write "
                          "its commands (with --compare: bit for bit against the recorded /gen3/joint_command)")
    off.add_argument("--controller-config", type=Path, default=None,
                     help="qp_controller params file (default: the package's config/qp_controller.yaml)")
    off.add_argument("--controller-param", action="append", default=[], metavar="NAME:=VALUE",
                     help="override one qp_controller parameter (repeatable)")
    on = sub.add_parser("online", aliases=["play"], help="publish the bag's topics into a running graph")
    on.add_argument("bag", type=Path)
    on.add_argument("--topics", nargs="+", default=None, help="default: every topic of the bag")
    speed = on.add_mutually_exclusive_group()
    speed.add_argument("--rate", type=float, default=1.0, help="playback speed factor (default 1: recorded timing)")
    speed.add_argument("--fast", action="store_true", help="as fast as possible")
    speed.add_argument("--answered-by", metavar="TOPIC", default=None,
                       help="lockstep playback, in header-stamp order: publish the next --step-topic sample only once "
                            "TOPIC carried the previous one's stamp (e.g. /torque_estimator/external_torque)")
    on.add_argument("--step-topic", default=TOPICS.gen3.joint_states, help="the sample stream of --answered-by")
    on.add_argument("--answer-timeout", type=float, default=1.0, help="[s] to wait for each answer")
    on.add_argument("--no-clock", action="store_true", help="publish no /clock")
    on.add_argument("--subscribers", type=int, default=1,
                    help="wait until every replayed topic has this many subscribers (0: don't wait)")
    on.add_argument("--wait-timeout", type=float, default=10.0, help="[s] at most, for those subscribers")
    on.add_argument("--delay", type=float, default=0.5, help="[s] more, before the first message")
    return parser


def _warnings_as_lines(show):
    """A ``warnings.showwarning`` that prints a recovered bag's note as one ``bag_replay:`` line."""
    def show_warning(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, BagRecoveredWarning):
            print(f"bag_replay: warning: {message}", file=sys.stderr, flush=True)
        else:
            show(message, category, filename, lineno, file, line)
    return show_warning


def main(argv=None) -> int:
    args, ros_args = build_parser().parse_known_args(argv)
    with warnings.catch_warnings():  # restores the filters and showwarning
        warnings.simplefilter("once", BagRecoveredWarning)  # each bag is opened more than once
        warnings.showwarning = _warnings_as_lines(warnings.showwarning)
        try:
            if args.command in ("offline", "estimate"):
                if ros_args:
                    build_parser().error(f"unrecognized arguments: {' '.join(ros_args)}")
                return _offline(args)
            return _online(args, ros_args)
        except BagError as error:
            print(f"bag_replay: {error}", file=sys.stderr)
            return 1


if __name__ == "__main__":
    raise SystemExit(main())
