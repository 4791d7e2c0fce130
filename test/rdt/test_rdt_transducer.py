"""Tests of the simulated transducer: offset, seeded noise, saturation, validation."""

import numpy as np
import pytest

from kinova_safe_compliance.rdt import MINI58_RANGES, Device, RdtError, Transducer


def test_exact_without_noise():
    sample = Transducer().sample([1.0, -2.0, 12.2625, 0.01, 0.0, -0.5])
    assert sample.counts.tolist() == [1_000_000, -2_000_000, 12_262_500, 10_000, 0, -500_000]
    assert sample.saturated is False


def test_sensor_bias_and_scale_are_applied():
    transducer = Transducer(counts_per_force=1000.0, counts_per_torque=10.0,
                            sensor_bias=[0.5, 0, 0, 0, 0, 1.0])
    assert transducer.sample(np.zeros(6)).counts.tolist() == [500, 0, 0, 0, 0, 10]


def test_noise_is_seeded_and_has_the_requested_std():
    std = np.array([0.05, 0.05, 0.1, 0.001, 0.001, 0.002])
    a = Transducer(noise_std=std, rng=np.random.default_rng(11))
    b = Transducer(noise_std=std, rng=np.random.default_rng(11))
    samples = np.array([a.sample(np.zeros(6)).counts for _ in range(2000)]) / 1e6
    again = np.array([b.sample(np.zeros(6)).counts for _ in range(2000)]) / 1e6
    assert np.array_equal(samples, again)
    # 2000 samples: the std estimate is within about 1.6 % (1 sigma); allow 10 %
    assert np.allclose(samples.std(axis=0), std, rtol=0.10)
    assert np.all(np.abs(samples.mean(axis=0)) < 4 * std / np.sqrt(2000) + 1e-6)


def test_saturation_flags():
    transducer = Transducer()
    assert MINI58_RANGES == (700.0, 700.0, 1400.0, 30.0, 30.0, 30.0)
    assert transducer.sample([0, 0, 1500.0, 0, 0, 0]).saturated
    assert not transducer.sample([0, 0, 1399.0, 0, 0, 0]).saturated
    # a tiny range with a huge cpf: clamping alone reports saturation
    clamped = Transducer(counts_per_force=1e9, ranges=(1e6,) * 6).sample([3.0, 0, 0, 0, 0, 0])
    assert clamped.saturated and clamped.counts[0] == 2**31 - 1
    axia = Transducer(device=Device.AXIA, ranges=(500, 500, 900, 20, 20, 20))
    assert axia.sample([87.5, -151.6, -500.0, 1.0, 2.0, -17.5]).saturated


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"noise_std": [0.1] * 5 + [-0.1]}, r"^noise_std must be >= 0"),
    ({"sensor_bias": [0.0] * 5}, r"^sensor_bias must have shape \(6,\)"),
    ({"ranges": [1, 1, 1, 1, 1, 0]}, r"^ranges must all be > 0"),
    ({"counts_per_torque": -1.0}, r"^counts_per_torque = -1.0 is invalid"),
    ({"device": "delta"}, r"^unknown device 'delta'; expected one of \['net_ft', 'axia'\]$"),
])
def test_bad_parameters_are_rejected(kwargs, message):
    with pytest.raises(RdtError, match=message):
        Transducer(**kwargs)


def test_non_finite_wrench_is_rejected():
    with pytest.raises(RdtError, match=r"^wrench must be finite"):
        Transducer().sample([0, 0, np.inf, 0, 0, 0])


def _numpy_sample(transducer, wrench, noise):
    """The transducer's reading with numpy, as first written (bias, noise, scale, rint, clip)."""
    measured = np.array(wrench, dtype=float) + transducer.sensor_bias
    if noise is not None:
        measured += noise
    with np.errstate(over="ignore"):  # the 1e308 case overflows to inf, then clamps
        rounded = np.rint(measured * transducer._scale)
    counts = np.clip(rounded, -2**31, 2**31 - 1)
    clamped = bool((counts != rounded).any())
    if transducer.device is Device.NET_FT:
        saturated = clamped or bool((np.abs(measured) > transducer.ranges).any())
    else:
        from kinova_safe_compliance.rdt.units import is_saturated
        saturated = clamped or is_saturated(measured, transducer.ranges, transducer.device)
    return counts.astype(np.int64), saturated


@pytest.mark.parametrize("device", [Device.NET_FT, Device.AXIA])
def test_float_path_matches_the_numpy_formulas_bit_for_bit(device):
    std = np.array([0.05, 0.05, 0.1, 0.001, 0.001, 0.002])
    fast = Transducer(noise_std=std, sensor_bias=[0.3, -0.2, 1.0, 0.01, 0, -0.02],
                      device=device, rng=np.random.default_rng(3), counts_per_torque=2e7)
    draws = np.random.default_rng(3)  # the same stream, drawn one sample at a time
    rng = np.random.default_rng(9)
    specials = [[0.0] * 6, [-0.0] * 6, [0.5e-6] * 6, [1.5e-6] * 6, [2.5e-6] * 6,
                [1e300, -1e300, 1e308, 0, 0, 0], [2147.0, -2148.0, 699.9, 29.9, -30.1, 0.0]]
    seen = set()
    for k in range(1500):  # past several blocks of draws
        wrench = specials[k] if k < len(specials) else rng.normal(scale=rng.choice(
            [1e-6, 1.0, 100.0, 3000.0]), size=6)
        expected = _numpy_sample(fast, wrench, draws.normal(0.0, std))
        got = fast.sample(wrench)
        np.testing.assert_array_equal(got.counts, expected[0])
        assert got.saturated is expected[1]
        seen.add(got.saturated)
    assert seen == {True, False}
