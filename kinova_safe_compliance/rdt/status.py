"""The RDT status word: named flags for the Net F/T and the Ethernet Axia.

The two devices use different bit maps (``ati_rdt_protocol.md`` §5), so each has its own
:class:`~enum.IntFlag`, and decoding needs to know the :class:`Device`. In both, bit 31 is the
error summary. Levels follow ``diagnostic_msgs/DiagnosticStatus`` (OK 0, WARN 1, ERROR 2).
"""

from __future__ import annotations

from enum import Enum, IntEnum, IntFlag
from typing import NamedTuple

from kinova_safe_compliance.rdt.errors import RdtError


class Device(str, Enum):
    """Which ATI box speaks: the status bit maps differ."""

    NET_FT = "net_ft"
    AXIA = "axia"


class NetFtStatus(IntFlag):
    """Net F/T status bits (manual §17.1 via netft-cpp; bits 0 and 15 are not listed)."""

    HTTP_FAILURE = 1 << 1
    TEMPERATURE_ERROR = 1 << 2
    REFERENCE_VOLTAGE_ERROR = 1 << 3
    SERIAL_DATA_UNAVAILABLE = 1 << 4
    ANALOG_SUPPLY_LOW = 1 << 5
    ANALOG_SUPPLY_HIGH = 1 << 6
    ANALOG_GROUND_OUT_OF_RANGE = 1 << 7
    EXCITATION_CURRENT_LOW = 1 << 8
    EXCITATION_CURRENT_HIGH = 1 << 9
    ANALOG_WATCHDOG_TIMEOUT = 1 << 10
    SERIAL_FLASH_FAILURE = 1 << 11
    SERIAL_EEPROM_FAILURE = 1 << 12
    STACK_CHECK_ERROR = 1 << 13
    WATCHDOG_TIMEOUT = 1 << 14
    MONITOR_LATCHED = 1 << 16  # a threshold tripped; not a fault, cleared by 0x0041
    SATURATION = 1 << 17  # transducer saturation or A/D error
    DEVICENET_FAILURE = 1 << 18
    ETHERNET_IP_FAILURE = 1 << 19
    RDT_ERROR = 1 << 20
    CAN_ERROR = 1 << 21
    NETWORK_FAILURE = 1 << 22
    CONFIG_CALIBRATION_MISMATCH = 1 << 23
    SETTINGS_VALIDATION_ERROR = 1 << 24
    HALTED_CONFIG_ERROR = 1 << 25
    PROGRAM_MEMORY_ERROR = 1 << 26
    SERIAL_LINK_ERROR = 1 << 27
    ANALOG_BOARD_ERROR = 1 << 28
    DIGITAL_BOARD_ERROR = 1 << 29
    CPU_RAM_ERROR = 1 << 30
    ERROR_SUMMARY = 1 << 31


class AxiaStatus(IntFlag):
    """Ethernet Axia status bits (manual Table 4.7 / 5.7)."""

    TEMPERATURE_OUT_OF_RANGE = 1 << 0
    SUPPLY_VOLTAGE_OUT_OF_RANGE = 1 << 1
    BROKEN_GAGE = 1 << 2
    BUSY = 1 << 3  # not an error
    OTHER_ERROR = 1 << 5
    CALIBRATION_NOT_ACCESSIBLE = 1 << 7
    MONITOR_LATCHED = 1 << 16  # not an error
    GAGE_OUT_OF_RANGE = 1 << 27
    SIMULATED_ERROR = 1 << 28  # not an error: a test of the error path
    CALIBRATION_CHECKSUM_ERROR = 1 << 29
    SATURATION = 1 << 30  # force/torque out of range
    ERROR_SUMMARY = 1 << 31


_FLAGS = {Device.NET_FT: NetFtStatus, Device.AXIA: AxiaStatus}
# The bits each map names, summed once: decoding runs for every 1 kHz record.
_KNOWN = {device: sum(flag.value for flag in flags) for device, flags in _FLAGS.items()}
NETFT_WARN_WORD = NetFtStatus.ERROR_SUMMARY | NetFtStatus.MONITOR_LATCHED  # 0x80010000
_AXIA_NOT_ERRORS = AxiaStatus.BUSY | AxiaStatus.MONITOR_LATCHED | AxiaStatus.SIMULATED_ERROR


class StatusLevel(IntEnum):
    """Severity of a status word, numbered like ``diagnostic_msgs/DiagnosticStatus``."""

    OK = 0
    WARN = 1
    ERROR = 2


class DecodedStatus(NamedTuple):
    """A status word split into named flags.

    Attributes:
        word: The raw 32-bit status.
        device: The bit map used.
        flags: The named bits that are set (:class:`NetFtStatus` or :class:`AxiaStatus`).
        unknown_bits: Set bits the device's table does not name.
        level: OK, WARN or ERROR.
        saturated: The saturation bit (17 on the Net F/T, 30 on the Axia).
        monitor_latched: Bit 16, a latched monitor condition.
    """

    word: int
    device: Device
    flags: IntFlag
    unknown_bits: int
    level: StatusLevel
    saturated: bool
    monitor_latched: bool

    @property
    def names(self) -> tuple[str, ...]:
        """Names of the set flags, lowest bit first."""
        return tuple(flag.name for flag in self.flags)


def as_device(device) -> Device:
    """Return ``device`` as a :class:`Device` (``"net_ft"`` and ``"axia"`` are accepted).

    Raises:
        RdtError: Not a known device.
    """
    try:
        return Device(device)
    except ValueError:
        raise RdtError(f"unknown device {device!r}; expected one of "
                       f"{[d.value for d in Device]}") from None


def _level(word: int, device: Device) -> StatusLevel:
    if word == 0:
        return StatusLevel.OK
    if device is Device.NET_FT:
        # netft-cpp / ros-netft classification: only "summary + monitor latched" is a warning.
        return StatusLevel.WARN if word == NETFT_WARN_WORD else StatusLevel.ERROR
    # On the Axia, an unlisted bit counts as an error: safer than ignoring it.
    return StatusLevel.ERROR if word & ~_AXIA_NOT_ERRORS else StatusLevel.WARN


def decode_status(word: int, device: Device = Device.NET_FT) -> DecodedStatus:
    """Decode a status word with the bit map of ``device``.

    Raises:
        RdtError: ``word`` is not a uint32 or ``device`` is not a :class:`Device`.
    """
    if isinstance(word, bool) or not isinstance(word, int) or not 0 <= word < 2**32:
        raise RdtError(f"status word {word!r} is not a uint32")
    device = as_device(device)
    flag_type, known = _FLAGS[device], _KNOWN[device]
    flags = flag_type(word & known)
    return DecodedStatus(word, device, flags, word & ~known, _level(word, device),
                         bool(flags & flag_type.SATURATION),
                         bool(flags & flag_type.MONITOR_LATCHED))


def encode_status(device: Device = Device.NET_FT, *, saturated: bool = False,
                  monitor_latched: bool = False) -> int:
    """Build the status word a simulated box reports.

    Bit 31 accompanies every error bit; on the Net F/T it also accompanies bit 16, on the Axia a
    latched monitor condition is not an error (§5).

    Raises:
        RdtError: ``device`` is not a :class:`Device`.
    """
    flag_type = _FLAGS[as_device(device)]
    word = flag_type(0)
    if saturated:
        word |= flag_type.SATURATION | flag_type.ERROR_SUMMARY
    if monitor_latched:
        word |= flag_type.MONITOR_LATCHED
        if flag_type is NetFtStatus:
            word |= NetFtStatus.ERROR_SUMMARY
    return int(word)
