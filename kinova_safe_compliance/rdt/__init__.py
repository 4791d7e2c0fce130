"""ATI RDT over UDP: wire codec, status words, unit conversion, a simulated box and a client.

No ROS import here: the MuJoCo driver hosts :class:`SimulatedNetFt`, the ``wrench_publisher``
node wraps :class:`RdtClient`. Wire format and behaviour: ``ati_rdt_protocol.md``. The fuzz
campaigns of the tests and the chaos suite are in :mod:`kinova_safe_compliance.rdt.fuzz`.
"""

from kinova_safe_compliance.rdt.client import ClientCounters, RdtClient, RdtSample
from kinova_safe_compliance.rdt.codec import (
    DATAGRAM_FAULTS, EXTENDED_FLAG, EXTENDED_REQUEST_SIZE, MAX_BUFFER_SIZE, RDT_HEADER, RDT_PORT,
    RECORD_SIZE, REQUEST_FAULTS, REQUEST_SIZE, RdtCommand, RdtRecord, RdtRequest, decode_datagram,
    decode_record, decode_request, encode_extended_request, encode_record, encode_records,
    encode_request)
from kinova_safe_compliance.rdt.errors import RdtError
from kinova_safe_compliance.rdt.sequence import SequenceTracker
from kinova_safe_compliance.rdt.sequence_clock import SequenceClock
from kinova_safe_compliance.rdt.server import ServerCounters, SimulatedNetFt, StreamMode
from kinova_safe_compliance.rdt.status import (
    AxiaStatus, DecodedStatus, Device, NetFtStatus, StatusLevel, as_device, decode_status,
    encode_status)
from kinova_safe_compliance.rdt.stream_policy import Link, LinkEvent, StreamPolicy, StreamRates, after_loss
from kinova_safe_compliance.rdt.tool_gravity import ToolGravity, tool_gravity_wrench
from kinova_safe_compliance.rdt.transducer import MINI58_RANGES, Transducer, TransducerSample
from kinova_safe_compliance.rdt.units import (
    DEFAULT_COUNTS_PER_UNIT, INT32_MAX, INT32_MIN, EncodedWrench, axia_out_of_range, clamp_int32,
    counts_to_wrench, is_saturated, netft_saturated, wrench_to_counts)

__all__ = [
    "DATAGRAM_FAULTS",
    "DEFAULT_COUNTS_PER_UNIT",
    "EXTENDED_FLAG",
    "EXTENDED_REQUEST_SIZE",
    "INT32_MAX",
    "INT32_MIN",
    "MAX_BUFFER_SIZE",
    "MINI58_RANGES",
    "RDT_HEADER",
    "RDT_PORT",
    "RECORD_SIZE",
    "REQUEST_FAULTS",
    "REQUEST_SIZE",
    "AxiaStatus",
    "ClientCounters",
    "DecodedStatus",
    "Device",
    "EncodedWrench",
    "Link",
    "LinkEvent",
    "NetFtStatus",
    "RdtClient",
    "RdtCommand",
    "RdtError",
    "RdtRecord",
    "RdtRequest",
    "RdtSample",
    "SequenceClock",
    "SequenceTracker",
    "ServerCounters",
    "SimulatedNetFt",
    "StatusLevel",
    "StreamMode",
    "StreamPolicy",
    "StreamRates",
    "ToolGravity",
    "Transducer",
    "TransducerSample",
    "after_loss",
    "as_device",
    "axia_out_of_range",
    "clamp_int32",
    "counts_to_wrench",
    "decode_datagram",
    "decode_record",
    "decode_request",
    "decode_status",
    "encode_extended_request",
    "encode_record",
    "encode_records",
    "encode_request",
    "encode_status",
    "is_saturated",
    "netft_saturated",
    "tool_gravity_wrench",
    "wrench_to_counts",
]
