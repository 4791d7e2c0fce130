"""Each node's parameters for the in-process engine, as ``bringup --mode lockstep`` gives them.

A node in the lockstep graph starts with the contract's defaults, its ``config/<node>.yaml``, the
lockstep mode's overrides (:func:`~kinova_safe_compliance.timing_modes.mode_overrides`) and the
run's own overrides, in that order; :func:`lockstep_parameters` composes the same layers with
:func:`~kinova_safe_compliance.bags.replay.node_parameters`, the bag tools' helper, which checks
every value against the contract. ``use_sim_time`` is left out: it is rclpy's, not the contract's,
and nothing here has a clock. :func:`unsupported` names what the engine does not model.
"""

from __future__ import annotations

from kinova_safe_compliance.bags.replay import node_parameters
from kinova_safe_compliance.errors import KinovaSafeComplianceError
from kinova_safe_compliance.timing_modes import NODES, mode_overrides

__all__ = ["lockstep_parameters", "unsupported"]

_ROS_ONLY = ("use_sim_time",)


def lockstep_parameters(overrides: dict | None = None) -> dict[str, dict]:
    """Node name → its parameters in a lockstep graph of the four nodes with ``overrides``.

    Args:
        overrides: node → {parameter: value}, as given to ``bringup -p`` (values as it parses them).

    Raises:
        KinovaSafeComplianceError: an unknown node; BagError: an unknown parameter or a bad value.
    """
    overrides = overrides or {}
    unknown = set(overrides) - set(NODES)
    if unknown:
        raise KinovaSafeComplianceError(f"unknown nodes {sorted(unknown)}; nodes: {', '.join(NODES)}")
    modes = mode_overrides("lockstep", NODES)
    out = {}
    for node in NODES:
        given = {name: value for name, value in modes[node].items() if name not in _ROS_ONLY}
        out[node] = node_parameters(node, None, {**given, **overrides.get(node, {})})
    return out


def unsupported(params: dict[str, dict]) -> list[str]:
    """What in ``params`` the engine cannot run as the lockstep graph does (empty: all of it).

    The engine pairs by stamp and reads the F/T box's records by sequence; a pairing by arrival
    (``sync_timeout_s`` 0), a wall-clock stamp, a tool compensated with a gravity taken by arrival,
    or a graph without the box has no exact counterpart here.
    """
    driver, publisher = params["gen3_driver"], params["wrench_publisher"]
    reasons = [f"{node}: sync_timeout_s = 0 pairs by arrival" for node in ("torque_estimator", "qp_controller")
               if params[node]["sync_timeout_s"] <= 0.0]
    if driver["clock_mode"] != "lockstep":
        reasons.append(f"gen3_driver: clock_mode {driver['clock_mode']!r} steps on the wall clock")
    if not driver["ft_box.enabled"]:
        reasons.append("gen3_driver: ft_box.enabled false (the estimator would wait for wrenches)")
    if publisher["stamp_mode"] != "sequence":
        reasons.append(f"wrench_publisher: stamp_mode {publisher['stamp_mode']!r} stamps on the wall clock")
    if publisher["tool_mass_kg"] > 0.0:
        reasons.append("wrench_publisher: tool_mass_kg > 0 (its gravity is paired by arrival)")
    return reasons
