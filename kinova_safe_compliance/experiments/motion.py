"""How the arm moved in a controller experiment: QP velocity limits, tool speeds, displacements.

Shared by :mod:`.demo`, :mod:`.table2` and :mod:`.fig5`: a bag read as the arm's motion with the
true and the estimated external torque, pure array functions (rows are 1 ms samples, a window is
a boolean mask), the qp_controller setting a trial ran with, and the scenario action of a push.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from kinova_safe_compliance.experiments.analysis import AnalysisError
from kinova_safe_compliance.wire.topics import TOPICS

__all__ = ["MOTION_TOPICS", "MotionRecord", "controller_setting", "joint_displacement", "load_motion_record", "push",
           "qp_velocity_limit", "tool_displacement", "tool_twist_norms", "window_stats", "wrapped"]

#: What the controller experiments record: the driver's state and truth, the estimator's output.
MOTION_TOPICS = (
    TOPICS.gen3.joint_states,                 # q [rad], q̇ [rad/s]
    TOPICS.sim.external_torque,               # true τe [N.m]
    TOPICS.torque_estimator.external_torque,  # τ̂e [N.m]
    TOPICS.torque_estimator.ee_wrench,        # (Jᵀ)⁺τ̂e at ft_frame [N, N.m]
)
_DRIVER_TOPICS = MOTION_TOPICS[:2]


@dataclasses.dataclass(frozen=True)
class MotionRecord:
    """One trial, one row per joint state.

    Attributes:
        t: simulation time [s]; q, v: (n, 7) [rad], [rad/s]; tau_e: (n, 7) true τe [N.m].
        tau_hat, ee_wrench: (n, 7) τ̂e [N.m] and (n, 6) its wrench [N, N.m]; NaN on the rows the
            estimator skipped (it may, when the controller does not wait for it: use_external_torque
            false), whose count is ``estimator_missing``.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    tau_e: np.ndarray
    tau_hat: np.ndarray
    ee_wrench: np.ndarray
    estimator_missing: int


def load_motion_record(bag: Path, max_missing_fraction: float = 0.01) -> MotionRecord:
    """Read a trial's bag (:data:`MOTION_TOPICS`): every joint state, each estimator sample on the
    row of its stamp.

    Raises:
        BagError: on a missing or broken bag or a topic of the wrong type.
        AnalysisError: if more than ``max_missing_fraction`` of the joint states lack their true τe.
    """
    from kinova_safe_compliance.bags import read_bag
    from kinova_safe_compliance.contract import load_contract
    from kinova_safe_compliance.experiments.signals import align_stamps

    contract = load_contract()
    data = read_bag(bag, MOTION_TOPICS, {topic: contract.topic(topic)["type"] for topic in MOTION_TOPICS})
    common, rows = align_stamps({topic: data[topic].stamp_ns for topic in _DRIVER_TOPICS})
    states = len(np.unique(data[TOPICS.gen3.joint_states].stamp_ns))
    if states == 0 or states - len(common) > max_missing_fraction * states:
        raise AnalysisError(f"{bag}: {states - len(common)} of {states} joint states lack their true external torque")
    tau_hat, wrench = (_on_rows(common, data[topic].stamp_ns, data[topic].values.get(name), width)
                       for topic, name, width in ((TOPICS.torque_estimator.external_torque, "effort", 7),
                                                  (TOPICS.torque_estimator.ee_wrench, "wrench", 6)))

    def field(topic, name):
        return np.asarray(data[topic].values[name], dtype=float)[rows[topic]]

    js = TOPICS.gen3.joint_states
    return MotionRecord(t=common / 1e9, q=field(js, "position"), v=field(js, "velocity"),
                        tau_e=field(TOPICS.sim.external_torque, "effort"), tau_hat=tau_hat, ee_wrench=wrench,
                        estimator_missing=int(np.isnan(tau_hat[:, 0]).sum()))


def _on_rows(common, stamps, values, width: int) -> np.ndarray:
    """``values`` (one row per stamp) placed on the rows of ``common`` with the same stamp
    (to 1 µs, as :func:`~kinova_safe_compliance.experiments.signals.align_stamps`); NaN elsewhere."""
    out = np.full((len(common), width), np.nan)
    if values is None or len(stamps) == 0:
        return out
    keys, wanted = np.round(np.asarray(stamps) / 1000).astype(np.int64), np.round(common / 1000).astype(np.int64)
    unique, first = np.unique(keys, return_index=True)
    at = np.clip(np.searchsorted(unique, wanted), 0, len(unique) - 1)
    hit = unique[at] == wanted
    out[hit] = np.asarray(values, dtype=float)[first[at[hit]]]
    return out


def push(t: float, body: str, force, duration: float) -> dict:
    """The driver's ``apply_wrench`` action: ``force`` [N] (world axes) at ``body``'s origin from
    ``t`` [s] for ``duration`` [s]."""
    return {"t": float(t), "action": "apply_wrench", "body": body, "force": [float(f) for f in force],
            "duration": float(duration)}


def controller_setting(name: str, overrides: dict | None = None):
    """A qp_controller parameter as a trial ran it: the experiment's override, else
    ``config/qp_controller.yaml`` (what bringup loads first)."""
    if overrides and name in overrides:
        return overrides[name]
    import yaml

    from kinova_safe_compliance.resources import config_path
    from kinova_safe_compliance.sim.params import flatten

    shipped = flatten(yaml.safe_load(config_path("qp_controller.yaml").read_text())["qp_controller"]["ros__parameters"])
    return shipped[name]


def qp_velocity_limit(overrides: dict | None = None) -> np.ndarray:
    """q̇⁺ of eq. (12) per joint [rad/s]: ``constraints.velocity_limit.fraction`` · v_max."""
    from kinova_safe_compliance.description import load_spec

    return float(controller_setting("constraints.velocity_limit.fraction", overrides)) * load_spec().v_max


def tool_twist_norms(dynamics, q, v, frame: str = "tool") -> tuple[np.ndarray, np.ndarray]:
    """(‖v‖ [m/s], ‖ω‖ [rad/s]) of ``frame``'s twist J q̇ per sample: the 6D task's linear and
    angular speed (Jacobian with base_link axes, as the pose task uses)."""
    q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
    lin, ang = np.empty(len(q)), np.empty(len(q))
    for k in range(len(q)):
        dynamics.compute(q[k], v[k])
        twist = dynamics.frame_jacobian(frame) @ v[k]
        lin[k], ang[k] = np.linalg.norm(twist[:3]), np.linalg.norm(twist[3:])
    return lin, ang


def wrapped(dq, continuous) -> np.ndarray:
    """Joint differences [rad] with the continuous joints' ones taken as the shortest angle."""
    dq = np.array(dq, dtype=float)
    dq[..., continuous] = np.pi - np.mod(np.pi - dq[..., continuous], 2.0 * np.pi)
    return dq


def _window_rows(x, mask) -> np.ndarray:
    rows = np.flatnonzero(np.asarray(mask, dtype=bool))
    if rows.size == 0 or len(mask) != len(x):
        raise AnalysisError(f"window selects no sample of {len(x)} (mask of {len(mask)})")
    return rows


def tool_displacement(positions, mask) -> float:
    """max_t ‖p(t) − p(t₀)‖ [m] over the window, t₀ its first sample (positions (n, 3))."""
    p = np.asarray(positions, dtype=float)
    rows = _window_rows(p, mask)
    return float(np.linalg.norm(p[rows] - p[rows[0]], axis=1).max())


def joint_displacement(q, mask, continuous) -> float:
    """max_j max_t |q_j(t) − q_j(t₀)| [rad] over the window (continuous joints wrapped)."""
    q = np.asarray(q, dtype=float)
    rows = _window_rows(q, mask)
    return float(np.abs(wrapped(q[rows] - q[rows[0]], continuous)).max())


def window_stats(x, mask) -> dict:
    """mean and max of a 1-D series inside the window."""
    x = np.asarray(x, dtype=float)
    rows = _window_rows(x, mask)
    return {"mean": float(x[rows].mean()), "max": float(x[rows].max())}
