"""The F/T path of one step in the engine: the driver's simulated Net F/T box to the wrench publisher.

The box (:func:`~kinova_safe_compliance.sim.driver_core.simulated_box`, the driver's own, with its
seeded transducer noise and bias) and the wrench publisher's
:class:`~kinova_safe_compliance.rdt.RdtClient` talk RDT over loopback UDP in this one process, as
the two nodes do: the same records, codec, status words and sequence bookkeeping, and the same
rules for what is published and how it is stamped
(:mod:`~kinova_safe_compliance.rdt.wrench_output`). A record crosses the loopback at once; the
link waits for it (:data:`RECORD_WAIT_S` at most, then the step fails), so no clock decides which
record a step gets.
"""

from __future__ import annotations

import select

import numpy as np

from kinova_safe_compliance.errors import KinovaSafeComplianceError
from kinova_safe_compliance.rdt import RdtClient, SequenceClock, ToolGravity
from kinova_safe_compliance.rdt.wrench_output import WITHHELD, publishable_wrench, records_to_publish, sequence_stamp
from kinova_safe_compliance.sim.driver_core import simulated_box

__all__ = ["RECORD_WAIT_S", "FtLink"]

RECORD_WAIT_S = 5.0  # [s] a record sent on the loopback that has not arrived by then is lost: the step fails
_NS = 1_000_000_000


class FtLink:
    """The simulated box and the RDT client of one run, streaming from construction.

    Args:
        driver: the gen3_driver's parameters (``ft_box.*``); the box binds 127.0.0.1 on a port of
            the kernel's choice instead of ``ft_box.address``/``ft_box.port``.
        config: the simulation's effective configuration (the F/T noise, bias and seed).
        publisher: the wrench_publisher's parameters (counts per unit, device, poll period,
            sequence period, tool compensation).

    Attributes:
        withheld: records not published, per :data:`~kinova_safe_compliance.rdt.wrench_output.WITHHELD` cause.

    Raises:
        KinovaSafeComplianceError: the box did not take the client's start request.
    """

    def __init__(self, driver: dict, config, publisher: dict):
        self.box = simulated_box({**driver, "ft_box.address": "127.0.0.1", "ft_box.port": 0}, config)
        host, port = self.box.address
        self.client = RdtClient(host, port, publisher["counts_per_force"], publisher["counts_per_torque"],
                                device=publisher["device"])
        self._values = publisher
        self._tool = ToolGravity(publisher["frame_id"])
        self._clock = SequenceClock(publisher["sequence_period_s"])
        self._fd = self.client.fileno()
        self.withheld = dict.fromkeys(WITHHELD, 0)
        self.client.start()
        if not select.select([self.box.fileno()], [], [], RECORD_WAIT_S)[0] or not self.box.poll() \
                or self.box.client is None:
            self.close()
            raise KinovaSafeComplianceError("the simulated F/T box did not receive the RDT client's start request")

    def publish(self, ft_wrench) -> list[tuple[int, np.ndarray]]:
        """One step's record of the true wrench ``ft_wrench`` [N, N.m] through the box, the socket
        and the client: the wrenches the wrench publisher publishes, as (stamp [ns], wrench).

        Raises:
            KinovaSafeComplianceError: a record the box sent did not arrive.
        """
        box = self.box
        box.poll()  # the driver serves requests before each record, as the node does
        if box.publish(ft_wrench) and not select.select([self._fd], [], [], RECORD_WAIT_S)[0]:
            raise KinovaSafeComplianceError(f"an F/T record sent on the loopback did not arrive in {RECORD_WAIT_S:g} s")
        out = []
        for sample in records_to_publish(self.client.drain_all(), self._values["poll_period_s"]):
            wrench, withheld = publishable_wrench(sample, self._tool, self._values, 0.0)
            if withheld is not None:
                self.withheld[withheld] += 1
                continue
            sec, nanosec = sequence_stamp(self._clock, sample.ft_sequence)
            out.append((sec * _NS + nanosec, wrench))
        return out

    def close(self) -> None:
        """Close both sockets; safe to call twice."""
        self.client.close()
        self.box.close()
