"""Counts <-> SI conversion and the saturation rules of the RDT reference (§3.4, §5).

A record carries int32 counts; ``F [N] = counts / cpf`` and ``T [N·m] = counts / cpt``, where cpf
and cpt are the box's ``cfgcpf``/``cfgcpt`` (typically 1e6 per N and per N·m with metric units,
but never hard-coded by a client).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from kinova_safe_compliance.rdt.errors import RdtError
from kinova_safe_compliance.rdt.status import Device, as_device

INT32_MIN = -(2**31)
INT32_MAX = 2**31 - 1
DEFAULT_COUNTS_PER_UNIT = 1_000_000.0  # [counts/N] and [counts/(N·m)]
AXIA_RANGE_FRACTION = 1.05  # Axia bit 30 trips above 105 % of the calibrated range


def as_wrench(value, name: str = "wrench") -> np.ndarray:
    """Return ``value`` as a finite float array of shape (6,) ``[Fx, Fy, Fz, Tx, Ty, Tz]``.

    Raises:
        RdtError: Wrong shape or a non-finite entry.
    """
    array = np.asarray(value, dtype=float)
    if array.shape != (6,):
        raise RdtError(f"{name} must have shape (6,) [N, N, N, N·m, N·m, N·m]; "
                       f"received shape {array.shape}")
    if not np.all(np.isfinite(array)):
        raise RdtError(f"{name} must be finite; received {array.tolist()}")
    return array


def counts_per_axis(counts_per_force: float, counts_per_torque: float) -> np.ndarray:
    """Return ``[cpf]*3 + [cpt]*3`` [counts/N, counts/(N·m)].

    Raises:
        RdtError: A factor is not finite and positive.
    """
    for name, value in (("counts_per_force", counts_per_force),
                        ("counts_per_torque", counts_per_torque)):
        try:
            valid = bool(np.isfinite(float(value)) and float(value) > 0)
        except (TypeError, ValueError):
            valid = False
        if not valid:
            raise RdtError(f"{name} = {value!r} is invalid; expected a finite value > 0")
    return np.array([counts_per_force] * 3 + [counts_per_torque] * 3, dtype=float)


class EncodedWrench(NamedTuple):
    """Counts for one wrench.

    Attributes:
        counts: int64 array of shape (6,), each within int32 [counts].
        clamped: Some component did not fit int32 and was clamped.
    """

    counts: np.ndarray
    clamped: bool


def clamp_int32(values) -> EncodedWrench:
    """Round to the nearest integer and clamp to [INT32_MIN, INT32_MAX]."""
    rounded = np.rint(np.asarray(values, dtype=float))
    clipped = np.clip(rounded, INT32_MIN, INT32_MAX)
    return EncodedWrench(clipped.astype(np.int64), bool(np.any(clipped != rounded)))


def wrench_to_counts(wrench, counts_per_force: float = DEFAULT_COUNTS_PER_UNIT,
                     counts_per_torque: float = DEFAULT_COUNTS_PER_UNIT) -> EncodedWrench:
    """Convert a wrench [N, N·m] to counts, clamped to int32.

    Raises:
        RdtError: Bad wrench or conversion factors.
    """
    scale = counts_per_axis(counts_per_force, counts_per_torque)
    return clamp_int32(as_wrench(wrench) * scale)


def counts_to_wrench(counts, counts_per_force: float = DEFAULT_COUNTS_PER_UNIT,
                     counts_per_torque: float = DEFAULT_COUNTS_PER_UNIT) -> np.ndarray:
    """Convert 6 counts to a wrench ``[Fx, Fy, Fz, Tx, Ty, Tz]`` [N, N·m].

    Raises:
        RdtError: Wrong number of counts, or bad conversion factors.
    """
    array = np.asarray(counts, dtype=float)
    if array.shape != (6,):
        raise RdtError(f"counts must have shape (6,); received shape {array.shape}")
    return array / counts_per_axis(counts_per_force, counts_per_torque)


def netft_saturated(wrench, ranges) -> bool:
    """Net F/T saturation (status bit 17): some axis beyond its calibrated range.

    The reference gives no Net F/T formula (the box trips on gauge saturation), so this per-axis
    ``|w_i| > range_i`` test on the ``cfgmr`` ranges is an approximation.

    Args:
        wrench: ``[Fx, Fy, Fz, Tx, Ty, Tz]`` [N, N·m].
        ranges: Calibrated ranges, same order, > 0 [N, N·m].
    """
    return bool((np.abs(as_wrench(wrench)) > _ranges(ranges)).any())


def axia_out_of_range(wrench, ranges) -> bool:
    """Axia "F/T out of range" (status bit 30), the reference's additive 105 % rule.

    ``|Fxy|/Fxy_range + |Tz|/Tz_range > 1.05`` or ``|Fz|/Fz_range + |Txy|/Txy_range > 1.05``, with
    ``|Fxy| = hypot(Fx, Fy)``, ``|Txy| = hypot(Tx, Ty)``; Fxy_range is ``ranges[0]`` and
    Txy_range ``ranges[3]`` (the Fx and Tx ratings).
    """
    fx, fy, fz, tx, ty, tz = as_wrench(wrench)
    r = _ranges(ranges)
    planar = np.hypot(fx, fy) / r[0] + abs(tz) / r[5]
    axial = abs(fz) / r[2] + np.hypot(tx, ty) / r[3]
    return bool(planar > AXIA_RANGE_FRACTION or axial > AXIA_RANGE_FRACTION)


def is_saturated(wrench, ranges, device: Device = Device.NET_FT) -> bool:
    """Apply the saturation rule of ``device`` (see the two functions above)."""
    rule = axia_out_of_range if as_device(device) is Device.AXIA else netft_saturated
    return rule(wrench, ranges)


def _ranges(ranges) -> np.ndarray:
    array = as_wrench(ranges, "ranges")
    if np.any(array <= 0):
        raise RdtError(f"ranges must all be > 0 [N, N·m]; received {array.tolist()}")
    return array
