"""What the wrench publisher does with an accepted RDT record (the node and the engine share it):
publish it, or withhold it and say why; which records of a drain; the sequence stamp."""

import numpy as np
import pytest

from kinova_safe_compliance.rdt import RdtSample, SequenceClock, ToolGravity, decode_status, encode_status
from kinova_safe_compliance.rdt.wrench_output import (
    WITHHELD, publishable_wrench, records_to_publish, sequence_stamp)

VALUES = {"tool_mass_kg": 0.0, "tool_com_m": [0.0, 0.0, 0.05], "silence_timeout_s": 0.1}
WRENCH = np.array([1.0, -2.0, 3.0, 0.1, -0.2, 0.3])


def sample(wrench=WRENCH, saturated=False, ft_sequence=7):
    return RdtSample(np.asarray(wrench, dtype=float), 1, ft_sequence, decode_status(encode_status(saturated=saturated)))


def test_a_good_record_is_published_as_it_came():
    wrench, withheld = publishable_wrench(sample(), ToolGravity(), VALUES, 0.0)
    assert withheld is None and wrench.tobytes() == WRENCH.tobytes()


def test_a_saturated_record_is_withheld_as_a_fault():
    assert publishable_wrench(sample(saturated=True), ToolGravity(), VALUES, 0.0) == (None, "fault_withheld")


def test_a_tool_is_compensated_with_a_fresh_gravity_only():
    tool, values = ToolGravity(), {**VALUES, "tool_mass_kg": 0.5}
    assert publishable_wrench(sample(), tool, values, 1.0) == (None, "uncompensated_withheld")  # no gravity yet
    tool.update((0.0, 0.0, -9.81), "ft_frame", 1.0)
    wrench, withheld = publishable_wrench(sample(), tool, values, 1.05)
    assert withheld is None
    np.testing.assert_allclose(wrench, WRENCH - [0.0, 0.0, -4.905, 0.0, 0.0, 0.0], atol=1e-15)  # c × F = 0 (c ∥ g)
    assert publishable_wrench(sample(), tool, values, 1.2) == (None, "uncompensated_withheld")  # 0.2 s old


def test_a_non_finite_wrench_is_withheld():
    assert publishable_wrench(sample([np.inf, 0, 0, 0, 0, 0]), ToolGravity(), VALUES, 0.0) == \
        (None, "non_finite_withheld")
    assert set(WITHHELD) == {"fault_withheld", "uncompensated_withheld", "non_finite_withheld"}


@pytest.mark.parametrize("period, kept", [(0.0, [7, 14, 21]), (0.001, [21])])
def test_a_drain_publishes_every_record_or_the_newest(period, kept):
    drained = [sample(ft_sequence=s) for s in (7, 14, 21)]
    assert [s.ft_sequence for s in records_to_publish(drained, period)] == kept


def test_the_sequence_stamp_of_step_k_is_k_ms():
    clock = SequenceClock(1.0 / 7000.0)
    assert [sequence_stamp(clock, 7 * k) for k in (0, 1, 999, 1000, 2010)] == \
        [(0, 0), (0, 1_000_000), (0, 999_000_000), (1, 0), (2, 10_000_000)]
