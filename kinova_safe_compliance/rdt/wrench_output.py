"""What the ``wrench_publisher`` does with the records its RDT client accepted, without ROS.

Per drain of the socket, :func:`records_to_publish` picks the records (every one with
``poll_period_s = 0``, else the newest); per record, :func:`publishable_wrench` gives the wrench
to publish or the counter of why it is withheld: a status of level ERROR (saturation, a hardware
fault: a wrong wrench cannot be told from a good one, a missing one shows as a stale stream), no
fresh gravity while a tool's weight is compensated
(:class:`~kinova_safe_compliance.rdt.tool_gravity.ToolGravity`), or a non-finite value.
:func:`sequence_stamp` is the ``stamp_mode: sequence`` stamp. The node and the in-process
lockstep engine (:mod:`kinova_safe_compliance.engine`) both call these.
"""

from __future__ import annotations

import numpy as np

from kinova_safe_compliance.rdt.client import RdtSample
from kinova_safe_compliance.rdt.sequence_clock import SequenceClock
from kinova_safe_compliance.rdt.status import StatusLevel
from kinova_safe_compliance.rdt.tool_gravity import ToolGravity

__all__ = ["WITHHELD", "publishable_wrench", "records_to_publish", "sequence_stamp"]

#: The counters of a withheld record, by cause (the node's ``Counters`` fields).
WITHHELD = ("fault_withheld", "uncompensated_withheld", "non_finite_withheld")
_NS = 1_000_000_000


def records_to_publish(samples: list[RdtSample], poll_period_s: float) -> list[RdtSample]:
    """The records of one drain to publish: all (``poll_period_s`` 0: every record, those of a
    burst too) or the newest (> 0)."""
    return samples if poll_period_s == 0.0 else samples[-1:]


def publishable_wrench(sample: RdtSample, tool: ToolGravity, values: dict,
                       now: float) -> tuple[np.ndarray | None, str | None]:
    """(wrench [N, N.m], None) to publish, or (None, the :data:`WITHHELD` counter of why not).

    Args:
        sample: an accepted record.
        tool: the tool's gravity compensation (its newest gravity).
        values: the node's parameters (``tool_mass_kg``, ``tool_com_m``, ``silence_timeout_s``).
        now: the caller's clock [s], the one the gravity's arrival was taken on.
    """
    if sample.status.level is StatusLevel.ERROR:
        return None, "fault_withheld"
    wrench = tool.compensate(sample.wrench, values["tool_mass_kg"], values["tool_com_m"], now,
                             values["silence_timeout_s"])
    if wrench is None:
        return None, "uncompensated_withheld"
    if not np.all(np.isfinite(wrench)):
        return None, "non_finite_withheld"
    return wrench, None


def sequence_stamp(clock: SequenceClock, ft_sequence: int) -> tuple[int, int]:
    """(sec, nanosec) of a record by its ft_sequence: with the simulated box, its step's time."""
    return divmod(clock.stamp_ns(ft_sequence), _NS)
