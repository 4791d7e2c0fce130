"""A trial's bag as aligned arrays, and joint torques as end-effector wrenches.

Every topic of the estimator experiments is stamped with the simulation time of the joint state
it belongs to (lockstep), so samples are aligned by stamp, not by arrival: row k of every array
is one instant. Joint torques (r, τ̂e, τ_filtered) are turned into a wrench at ``ft_frame`` with
the estimator node's own mapping, :func:`~kinova_safe_compliance.estimation.equivalent_wrench`
(F = (Jᵀ)⁺τ, ft_frame axes), at the *measured* q of the same sample — what the node does for
``/torque_estimator/ee_wrench``, so the residual-only force and the fused one are comparable.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from kinova_safe_compliance.bags import read_bag
from kinova_safe_compliance.contract import load_contract
from kinova_safe_compliance.estimation import equivalent_wrench
from kinova_safe_compliance.experiments.analysis import AnalysisError
from kinova_safe_compliance.wire.topics import TOPICS

__all__ = ["ESTIMATOR_TOPICS", "EstimatorRecord", "align_stamps", "ee_wrenches", "frame_positions",
           "load_estimator_record"]

#: What the estimator experiments record: inputs, outputs and the simulation's ground truth.
ESTIMATOR_TOPICS = (
    TOPICS.gen3.joint_states,                 # q [rad], q̇ [rad/s], measured τ [N.m]
    TOPICS.ft_sensor.wrench,                  # the F/T box's reading (noise, untared bias) [N, N.m]
    TOPICS.torque_estimator.residual,         # r (eq. (3)) [N.m]
    TOPICS.torque_estimator.ft_filtered,      # τ_filtered (eq. (6)) [N.m]
    TOPICS.torque_estimator.external_torque,  # τ̂e = r + τ_filtered (eq. (7)) [N.m]
    TOPICS.torque_estimator.ee_wrench,        # (Jᵀ)⁺τ̂e at ft_frame [N, N.m]
    TOPICS.sim.ft_wrench,                     # true wrench on the robot at ft_frame [N, N.m]
    TOPICS.sim.external_torque,               # true τe [N.m]
)
_STAMP_QUANTUM_NS = 1_000  # stamps from RDT sequence numbers may differ by a few ns: match to 1 µs


@dataclasses.dataclass(frozen=True)
class EstimatorRecord:
    """One trial, one row per joint-state sample present on every topic.

    Attributes:
        t: simulation time [s].
        q, v: measured joint angles [rad] and velocities [rad/s], (n, 7).
        r, tau_filtered, tau_hat: residual, filtered F/T torque and τ̂e [N.m], (n, 7).
        ee_wrench: the node's (Jᵀ)⁺τ̂e at ft_frame [N, N.m], (n, 6).
        sensor: the F/T box's wrench [N, N.m], (n, 6).
        truth: the true wrench at ft_frame [N, N.m], (n, 6).
        tau_e: the true external joint torque [N.m], (n, 7).
        missing: joint-state samples dropped because a topic lacked their stamp.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    r: np.ndarray
    tau_filtered: np.ndarray
    tau_hat: np.ndarray
    ee_wrench: np.ndarray
    sensor: np.ndarray
    truth: np.ndarray
    tau_e: np.ndarray
    missing: int


def align_stamps(stamps: dict) -> tuple[np.ndarray, dict]:
    """The stamps common to every series, and per series the row of each (first occurrence).

    Args:
        stamps: name → stamps [ns] (int arrays, any order, duplicates allowed).

    Returns:
        (common stamps [ns] sorted, name → row indices into that series).
    """
    keys = {name: np.round(np.asarray(s, dtype=np.int64) / _STAMP_QUANTUM_NS).astype(np.int64)
            for name, s in stamps.items()}
    common = None
    for k in keys.values():
        common = np.unique(k) if common is None else np.intersect1d(common, k)
    rows = {}
    for name, k in keys.items():
        unique, first = np.unique(k, return_index=True)  # a republished state 0 appears twice
        rows[name] = first[np.searchsorted(unique, common)]
    return common * _STAMP_QUANTUM_NS, rows


def load_estimator_record(bag: Path, max_missing_fraction: float = 0.01) -> EstimatorRecord:
    """Read a trial's bag (topics :data:`ESTIMATOR_TOPICS`) into an aligned record.

    Raises:
        BagError: on a missing or broken bag or a topic of the wrong type.
        AnalysisError: if more than ``max_missing_fraction`` of the joint states lack a sample
            on some topic (a recording that lost messages must not be scored).
    """
    contract = load_contract()
    types = {topic: contract.topic(topic)["type"] for topic in ESTIMATOR_TOPICS}
    data = read_bag(bag, ESTIMATOR_TOPICS, types)
    common, rows = align_stamps({topic: data[topic].stamp_ns for topic in ESTIMATOR_TOPICS})
    states = len(np.unique(data[TOPICS.gen3.joint_states].stamp_ns))
    missing = states - len(common)
    if states == 0 or missing > max_missing_fraction * states:
        raise AnalysisError(f"{bag}: {missing} of {states} joint-state samples miss a stamp on "
                            f"some topic; counts: {({t: len(d.stamp_ns) for t, d in data.items()})}")

    def field(topic, name):
        return np.asarray(data[topic].values[name], dtype=float)[rows[topic]]

    js = TOPICS.gen3.joint_states
    return EstimatorRecord(
        t=common / 1e9, q=field(js, "position"), v=field(js, "velocity"),
        r=field(TOPICS.torque_estimator.residual, "effort"),
        tau_filtered=field(TOPICS.torque_estimator.ft_filtered, "effort"),
        tau_hat=field(TOPICS.torque_estimator.external_torque, "effort"),
        ee_wrench=field(TOPICS.torque_estimator.ee_wrench, "wrench"),
        sensor=field(TOPICS.ft_sensor.wrench, "wrench"), truth=field(TOPICS.sim.ft_wrench, "wrench"),
        tau_e=field(TOPICS.sim.external_torque, "effort"), missing=int(missing))


def ee_wrenches(dynamics, q, v, torques: dict, frame: str = "ft_frame") -> dict:
    """(Jᵀ)⁺τ at ``frame`` (its own axes) for each joint-torque series, sample by sample.

    Args:
        dynamics: a ``Gen3Dynamics`` (the estimator's nominal model).
        q, v: (n, 7) joint angles [rad] and velocities [rad/s].
        torques: name → (n, 7) joint torques [N.m], or (7,) for one torque held constant.

    Returns:
        name → (n, 6) wrenches [N, N.m].
    """
    q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
    series = {name: np.broadcast_to(np.asarray(tau, dtype=float), q.shape) for name, tau in torques.items()}
    out = {name: np.empty((len(q), 6)) for name in series}
    for k in range(len(q)):
        dynamics.compute(q[k], v[k])
        for name, tau in series.items():
            out[name][k] = equivalent_wrench(dynamics, frame, tau[k])
    return out


def frame_positions(dynamics, q, frame: str = "tool") -> np.ndarray:
    """(n, 3) origin of ``frame`` in base_link [m] along a joint trajectory."""
    q = np.asarray(q, dtype=float)
    out = np.empty((len(q), 3))
    zero = np.zeros(q.shape[1])
    for k in range(len(q)):
        dynamics.compute(q[k], zero)
        out[k] = dynamics.frame_pose(frame)[:3, 3]
    return out
