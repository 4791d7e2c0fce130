"""The estimator's one exception and the rules its numbers must obey, each with a reason.

Every rule that the residual (3), the fusion filter (6) and the estimator share lives here, so
the messages are worded once: they name the quantity, its unit, the value received and the valid
range. Checks run before any state is touched, so a rejected value leaves the running one intact.
"""

from __future__ import annotations

import math

import numpy as np

from kinova_safe_compliance.errors import KinovaSafeComplianceError

__all__ = ["EstimationError", "GainStage", "check_dt", "check_gain", "check_sensor_frames", "check_vector",
           "is_finite"]


class EstimationError(KinovaSafeComplianceError):
    """A bad gain, period, vector or wrench given to the external-torque estimator."""


def _real(name: str, value) -> float:
    # bool is an int subclass; a flag passed as a gain is a caller bug, not the number 1.
    if isinstance(value, bool):
        raise EstimationError(f"{name} must be a real number, got the bool {value!r}")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise EstimationError(f"{name} must be a real number, got {value!r}") from None


def check_dt(dt) -> float:
    """Return the sampling period dt [s] as a float.

    Raises:
        EstimationError: if dt is not a finite number > 0.
    """
    dt = _real("dt [s]", dt)
    if not math.isfinite(dt):
        raise EstimationError(f"dt [s] must be finite, got {dt!r}; valid range: dt > 0")
    if dt <= 0.0:
        raise EstimationError(f"dt [s] must be > 0, got {dt!r}; valid range: dt > 0")
    return dt


def check_gain(gain, dt: float) -> float:
    """Return the residual gain K_I [1/s] as a float, checked against the period dt [s].

    The explicit-Euler residual and the matched low-pass have the discrete pole 1 − K_I·dt;
    K_I·dt < 1 keeps it in (0, 1), i.e. a stable, non-oscillating first-order response (5).

    Raises:
        EstimationError: if K_I is not finite, not > 0, or K_I·dt >= 1.
    """
    gain = _real("K_I [1/s]", gain)
    valid = f"valid range: 0 < K_I < 1/dt = {1.0 / dt:g} [1/s] at dt = {dt:g} s"
    if not math.isfinite(gain):
        raise EstimationError(f"K_I [1/s] must be finite, got {gain!r}; {valid}")
    if gain <= 0.0:
        raise EstimationError(f"K_I [1/s] must be > 0, got {gain!r}; {valid}")
    if gain * dt >= 1.0:
        raise EstimationError(
            f"K_I·dt must be < 1 for a stable discrete pole 1 − K_I·dt, got K_I = {gain!r} "
            f"(K_I·dt = {gain * dt:g}); {valid}"
        )
    return gain


def check_sensor_frames(frames) -> tuple:
    """The F/T sensors' measuring frames as a tuple: at least one, each a frame of gen3.xml.

    Raises:
        EstimationError: on no frame or an unknown one.
    """
    from kinova_safe_compliance.description import FRAMES

    frames = tuple(frames)
    if not frames:
        raise EstimationError("sensor_frames must name at least one frame, got ()")
    unknown = [f for f in frames if f not in FRAMES]
    if unknown:
        raise EstimationError(f"unknown sensor frame(s) {unknown}; frames: {', '.join(FRAMES)}")
    return frames


def check_vector(name: str, x, size: int) -> np.ndarray:
    """Return x as a float array of shape (size,), copied.

    Raises:
        EstimationError: if x has another shape or holds NaN/inf.
    """
    try:
        arr = np.array(x, dtype=float)
    except (TypeError, ValueError):
        raise EstimationError(f"{name} must be {size} real numbers, got {x!r}") from None
    if arr.shape != (size,):
        raise EstimationError(f"{name} must have shape ({size},), got shape {arr.shape}")
    if not is_finite(arr):
        raise EstimationError(f"{name} must be finite, got {arr.tolist()}")
    return arr


def is_finite(arr: np.ndarray) -> bool:
    """True if every entry of the float vector is finite.

    A Python float sum is NaN or ±inf if any entry is (it never raises); only an overflow of
    huge finite values needs the exact test. About 0.3 µs on 7 values, against 2 µs for
    ``np.all(np.isfinite(arr))``: it runs several times per 1 kHz sample.
    """
    return math.isfinite(sum(arr.tolist())) or bool(np.isfinite(arr).all())


class GainStage:
    """What the residual and the complementary filter share: K_I, dt and the joint count.

    Both run on the same discrete pole 1 − K_I·dt (that is what makes eq. (8) exact), so they are
    built and checked the same way; subclasses provide ``reset()``.

    Raises:
        EstimationError: on an invalid K_I or dt.
    """

    def __init__(self, gain: float, dt: float = 0.001, nv: int = 7):
        self._dt = check_dt(dt)
        self._gain = check_gain(gain, self._dt)
        self._nv = int(nv)
        self.reset()

    @property
    def gain(self) -> float:
        """K_I [1/s]."""
        return self._gain

    @property
    def dt(self) -> float:
        """Sampling period dt [s]."""
        return self._dt
