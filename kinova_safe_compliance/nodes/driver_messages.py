"""Messages of the gen3_driver node built from simulation results (no logic of their own)."""

from __future__ import annotations

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

from kinova_safe_compliance.sim import ArmState, KortexStatus

__all__ = ["kortex_status_message", "stamp_from_ns"]

_NS = 1_000_000_000


def stamp_from_ns(ns: int) -> Time:
    """builtin_interfaces/Time of a time in nanoseconds."""
    return Time(sec=ns // _NS, nanosec=ns % _NS)


def kortex_status_message(status: KortexStatus, extra: dict) -> DiagnosticStatus:
    """The compact /gen3/status message: level, arm state, modes, fault bits and counters.

    Level: ERROR in fault, WARN when not every actuator is in torque mode, OK otherwise.
    """
    if status.in_fault:
        level = DiagnosticStatus.ERROR
    elif status.arm_state != ArmState.SERVOING_LOW_LEVEL or not status.in_torque_mode:
        level = DiagnosticStatus.WARN
    else:
        level = DiagnosticStatus.OK
    counters = status.counters
    values = {
        "servoing_mode": status.servoing_mode.name,
        "control_modes": ",".join(mode.name for mode in status.control_modes),
        "fault_bank_a": ",".join(f"0x{bits:x}" for bits in status.fault_bank_a),
        "faults": ";".join(f"joint_{j + 1}:{fault!r}" for j, fault in status.faults()),
        "commands_accepted": counters.accepted,
        "commands_rejected": counters.rejected,
        "commands_missed": counters.missed,
        "fault_count": counters.faults,
        "frame_id": status.frame_id,
        "last_error": status.last_error,
    }
    values.update(extra)
    return DiagnosticStatus(level=level, name="gen3_driver", message=status.arm_state.name,
                            hardware_id="kinova_gen3_sim",
                            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()])
