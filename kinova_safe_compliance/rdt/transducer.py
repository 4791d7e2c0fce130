"""The sensing element of the simulated box: true wrench in, raw counts and saturation out.

It adds the transducer's own error (a constant offset and Gaussian noise) and scales by cfgcpf /
cfgcpt; the RDT state machine in :mod:`~kinova_safe_compliance.rdt.server` then subtracts the
software bias. Tool transform and the box's low-pass filter are not modelled.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from kinova_safe_compliance.rdt.errors import RdtError
from kinova_safe_compliance.rdt.status import Device, as_device
from kinova_safe_compliance.rdt.units import (
    DEFAULT_COUNTS_PER_UNIT, INT32_MAX, INT32_MIN, as_wrench, counts_per_axis, is_saturated, wrench_to_counts)

# Approximate Mini58 (SI-700-30) ratings [N, N, N, N·m, N·m, N·m]: Fxy 700 N and T 30 N·m as the
# calibration name says; Fz is an assumption, kept at 1400 N so 1.1 × range × 1e6 fits int32.
MINI58_RANGES = (700.0, 700.0, 1400.0, 30.0, 30.0, 30.0)


class TransducerSample(NamedTuple):
    """One reading.

    Attributes:
        counts: Raw counts before software bias, int64 array (6,) within int32 [counts].
        saturated: Beyond the device's range rule, or clamped to int32.
    """

    counts: np.ndarray
    saturated: bool


class Transducer:
    """A six-axis F/T transducer with offset, noise, calibration factors and ranges."""

    def __init__(self, *, counts_per_force: float = DEFAULT_COUNTS_PER_UNIT,
                 counts_per_torque: float = DEFAULT_COUNTS_PER_UNIT, ranges=MINI58_RANGES,
                 noise_std=None, sensor_bias=None, rng: np.random.Generator | None = None,
                 device: Device = Device.NET_FT) -> None:
        """Validate and store the model.

        Args:
            counts_per_force: cfgcpf [counts/N].
            counts_per_torque: cfgcpt [counts/(N·m)].
            ranges: Calibrated ranges (cfgmr) for the saturation rule [N, N, N, N·m, N·m, N·m].
            noise_std: Standard deviation of additive noise per axis [N, N·m]; ``None`` = none.
            sensor_bias: Constant offset added to the true wrench [N, N·m]; ``None`` = zero.
            rng: Noise generator; ``None`` = ``np.random.default_rng(0)``, so runs repeat.
            device: Whose saturation rule applies (per axis on the Net F/T, 105 % on the Axia).

        Raises:
            RdtError: A factor ≤ 0, a range ≤ 0, a negative std, or a non-finite entry.
        """
        self.device = as_device(device)
        self.counts_per_force = counts_per_force
        self.counts_per_torque = counts_per_torque
        wrench_to_counts(np.zeros(6), counts_per_force, counts_per_torque)  # validates
        self.ranges = as_wrench(ranges, "ranges")
        is_saturated(np.zeros(6), self.ranges, self.device)  # validates the ranges
        self.noise_std = np.zeros(6) if noise_std is None else as_wrench(noise_std, "noise_std")
        if np.any(self.noise_std < 0):
            raise RdtError(f"noise_std must be >= 0 [N, N·m]; received {self.noise_std.tolist()}")
        self.sensor_bias = np.zeros(6) if sensor_bias is None else as_wrench(sensor_bias,
                                                                             "sensor_bias")
        self.rng = np.random.default_rng(0) if rng is None else rng
        self._noisy = bool(np.any(self.noise_std > 0))
        self._scale = counts_per_axis(counts_per_force, counts_per_torque)

    def sample(self, wrench) -> TransducerSample:
        """Read the transducer under the true ``wrench`` [N, N·m].

        Raises:
            RdtError: ``wrench`` is not 6 finite numbers.
        """
        # Once per simulation step: the validated factors are kept, and only the input is
        # checked here (the general helpers re-validate everything, ~4x the cost).
        measured = np.array(wrench, dtype=float)
        if measured.shape != (6,) or not np.isfinite(measured).all():
            as_wrench(wrench)  # raises with the reason
        measured += self.sensor_bias
        if self._noisy:  # no draw without noise, so the stream stays exact
            measured += self.rng.normal(0.0, self.noise_std)
        rounded = np.rint(measured * self._scale)
        counts = np.clip(rounded, INT32_MIN, INT32_MAX)
        clamped = bool((counts != rounded).any())
        saturated = clamped or (bool((np.abs(measured) > self.ranges).any()) if self.device is Device.NET_FT
                                else is_saturated(measured, self.ranges, self.device))
        return TransducerSample(counts.astype(np.int64), saturated)
