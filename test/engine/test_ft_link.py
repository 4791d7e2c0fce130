"""The engine's F/T path: the driver's simulated box and the wrench publisher's RDT client over
loopback UDP in one process, record k read back as the node would publish it, stamped k ms."""

import numpy as np
import pytest

from kinova_safe_compliance.engine import FtLink, lockstep_parameters
from kinova_safe_compliance.rdt import Transducer, counts_to_wrench
from kinova_safe_compliance.sim import SimConfig, parameter_specs

pytestmark = pytest.mark.integration  # loopback UDP between the box and the client

MS = 1_000_000


def link_and_reference(seed=5):
    """An FtLink, and a transducer drawn as the driver's box draws its own (seed [seed, 0x4154])."""
    params = lockstep_parameters({"gen3_driver": {"seed": seed}})
    driver, publisher = params["gen3_driver"], params["wrench_publisher"]
    config = SimConfig.from_dict({s.key: driver[s.key] for s in parameter_specs()}).effective()
    reference = Transducer(counts_per_force=driver["ft_box.counts_per_force"],
                           counts_per_torque=driver["ft_box.counts_per_torque"],
                           noise_std=config.ft_sensor.noise_std(), sensor_bias=config.ft_sensor.sensor_bias(),
                           rng=np.random.default_rng(np.random.SeedSequence([seed, 0x4154])))
    return FtLink(driver, config, publisher), reference, publisher


def test_record_k_is_the_transducers_reading_in_si_units_stamped_k_ms():
    link, reference, publisher = link_and_reference()
    rng = np.random.default_rng(1)
    try:
        for k in range(200):
            true = rng.normal(0.0, [20, 20, 20, 1, 1, 1])
            (stamp_ns, wrench), = link.publish(true)
            counts, saturated = reference.sample_counts(true)
            expected = counts_to_wrench(counts, publisher["counts_per_force"], publisher["counts_per_torque"])
            assert stamp_ns == k * MS and not saturated
            assert wrench.tobytes() == expected.tobytes()
        assert 1e-4 < np.abs(wrench - true).max() < 5.0  # the box's noise and untared bias are in it
    finally:
        link.close()
    assert link.client.counters.lost == 0 and link.client.counters.records == 200


def test_a_saturated_record_is_withheld_and_the_stream_goes_on():
    link, _, _ = link_and_reference()
    try:
        assert len(link.publish(np.zeros(6))) == 1
        assert link.publish([2000.0, 0.0, 0.0, 0.0, 0.0, 0.0]) == []  # Fx beyond the Mini58's 700 N
        assert link.withheld == {"fault_withheld": 1, "uncompensated_withheld": 0, "non_finite_withheld": 0}
        (stamp_ns, _), = link.publish(np.zeros(6))
        assert stamp_ns == 2 * MS
    finally:
        link.close()
