"""The sensing element of the simulated box: true wrench in, raw counts and saturation out.

It adds the transducer's own error (a constant offset and Gaussian noise) and scales by cfgcpf /
cfgcpt; the RDT state machine in :mod:`~kinova_safe_compliance.rdt.server` then subtracts the
software bias. Tool transform and the box's low-pass filter are not modelled.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from kinova_safe_compliance.rdt.errors import RdtError
from kinova_safe_compliance.rdt.status import Device, as_device
from kinova_safe_compliance.rdt.units import (
    DEFAULT_COUNTS_PER_UNIT, INT32_MAX, INT32_MIN, as_wrench, counts_per_axis, is_saturated, wrench_to_counts)

# Approximate Mini58 (SI-700-30) ratings [N, N, N, N·m, N·m, N·m]: Fxy 700 N and T 30 N·m as the
# calibration name says; Fz is an assumption, kept at 1400 N so 1.1 × range × 1e6 fits int32.
MINI58_RANGES = (700.0, 700.0, 1400.0, 30.0, 30.0, 30.0)
_NOISE_BLOCK = 256  # noise draws made at once [samples]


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
            rng: Noise generator, this transducer's own (drawn ahead in blocks); ``None`` =
                ``np.random.default_rng(0)``, so runs repeat.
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
        # (bias, counts per unit, range) per axis as Python floats, for sample_counts
        self._axes = tuple(zip(self.sensor_bias.tolist(), self._scale.tolist(),
                               self.ranges.tolist()))
        self._noise = []  # the rest of the current block of draws, newest first

    def sample(self, wrench) -> TransducerSample:
        """Read the transducer under the true ``wrench`` [N, N·m].

        Raises:
            RdtError: ``wrench`` is not 6 finite numbers.
        """
        counts, saturated = self.sample_counts(wrench)
        return TransducerSample(np.array(counts, dtype=np.int64), saturated)

    def sample_counts(self, wrench) -> tuple[list, bool]:
        """:meth:`sample` as six Python ints and the saturation flag: what the box's 1 kHz
        loop packs into a record.

        On Python floats, with the IEEE operations of the numpy formulas in their order (bias,
        noise, scale, round half to even, clamp to int32), so the counts are theirs bit for bit
        (a test holds them side by side); a dozen numpy calls on 6 values cost ~25 µs a step
        here, this a fifth of that.

        Raises:
            RdtError: ``wrench`` is not 6 finite numbers.
        """
        values = np.asarray(wrench, dtype=float)
        if values.shape != (6,):
            as_wrench(wrench)  # raises with the reason
        w = values.tolist()
        if not math.isfinite(sum(w)) and not all(map(math.isfinite, w)):
            as_wrench(wrench)  # raises with the reason (a finite sum that overflowed passes)
        noise = self._next_noise() if self._noisy else None  # no draw without noise
        counts, clamped, over = [], False, False
        for i, (x, (bias, scale, limit)) in enumerate(zip(w, self._axes)):
            measured = x + bias
            if noise is not None:
                measured += noise[i]
            scaled = measured * scale
            if math.isinf(scaled):  # a huge finite input overflowed: clamped, as np.clip does
                count, clamped = (INT32_MAX if scaled > 0 else INT32_MIN), True
            else:
                rounded = round(scaled)  # half to even, as np.rint
                count = min(max(rounded, INT32_MIN), INT32_MAX)
                clamped = clamped or count != rounded
            over = over or abs(measured) > limit
            counts.append(count)
            w[i] = measured
        if self.device is Device.NET_FT:
            return counts, clamped or over
        return counts, clamped or is_saturated(np.array(w), self.ranges, self.device)

    def _next_noise(self) -> list:
        """The next draw of N(0, noise_std) per axis [N, N·m], from blocks of _NOISE_BLOCK.

        rng.normal(0, σ) is σ·z on rng's standard normals in order, so a block of standard
        normals scaled by σ gives the same numbers, draw for draw; the generator is only
        advanced further ahead (it is this transducer's own).
        """
        if not self._noise:
            block = self.noise_std * self.rng.standard_normal((_NOISE_BLOCK, 6))
            self._noise = block.tolist()[::-1]  # popped from the end: oldest first
        return self._noise.pop()
