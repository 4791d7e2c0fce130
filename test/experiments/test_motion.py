"""experiments.motion: wrapping, displacements, window statistics, stamps, controller settings."""

import numpy as np
import pytest

from kinova_safe_compliance.description import load_spec
from kinova_safe_compliance.experiments import motion
from kinova_safe_compliance.experiments.analysis import AnalysisError
from kinova_safe_compliance.sim.schedule import ScenarioSchedule

CONTINUOUS = load_spec().continuous  # joints 1, 3, 5, 7


def test_continuous_joints_wrap_to_the_shortest_angle_the_others_do_not():
    dq = np.full(7, 2.0 * np.pi - 0.1)
    out = motion.wrapped(dq, CONTINUOUS)
    np.testing.assert_allclose(out[CONTINUOUS], -0.1, atol=1e-12)
    np.testing.assert_allclose(out[~CONTINUOUS], 2.0 * np.pi - 0.1)


def test_displacements_are_the_largest_from_the_windows_first_sample():
    q = np.zeros((5, 7))
    q[:, 0] = [9.0, 3.1, 3.1 + 0.05, 3.1 - 2.0 * np.pi + 0.2, 3.1]  # joint 1 crosses ±π: +0.2 rad
    q[:, 1] = [9.0, 0.0, -0.03, 0.01, 0.0]
    mask = np.array([False, True, True, True, True])  # the first row is outside the window
    assert motion.joint_displacement(q, mask, CONTINUOUS) == pytest.approx(0.2)
    p = np.array([[5.0, 0, 0], [0, 0, 0], [0.003, 0.004, 0], [0.001, 0, 0], [0, 0, 0]])
    assert motion.tool_displacement(p, mask) == pytest.approx(0.005)
    assert motion.window_stats(np.array([9.0, 1.0, 2.0, 3.0, 6.0]), mask) == {"mean": 3.0, "max": 6.0}
    with pytest.raises(AnalysisError, match="selects no sample"):
        motion.window_stats(np.zeros(5), np.zeros(5, dtype=bool))


def test_estimator_samples_land_on_the_rows_of_their_stamps_nan_elsewhere():
    common = np.array([1_000_000, 2_000_000, 3_000_000, 4_000_000])
    stamps = np.array([4_000_000, 1_000_003, 2_000_000])  # out of order, a few ns off
    values = np.array([[4.0, 40.0], [1.0, 10.0], [2.0, 20.0]])
    out = motion._on_rows(common, stamps, values, 2)
    np.testing.assert_array_equal(out[[0, 1, 3]], [[1.0, 10.0], [2.0, 20.0], [4.0, 40.0]])
    assert np.isnan(out[2]).all()


def test_controller_settings_come_from_the_override_else_the_shipped_yaml():
    assert motion.controller_setting("constraints.velocity_limit.fraction") == 0.8
    assert motion.controller_setting("constraints.velocity_limit.fraction",
                                     {"constraints.velocity_limit.fraction": 0.5}) == 0.5
    np.testing.assert_allclose(motion.qp_velocity_limit(), 0.8 * load_spec().v_max)


def test_a_push_is_an_action_the_driver_schedule_accepts():
    action = motion.push(1.5, "forearm_link", (0, 15, 0), 2.0)
    assert action == {"t": 1.5, "action": "apply_wrench", "body": "forearm_link", "force": [0.0, 15.0, 0.0],
                      "duration": 2.0}
    (parsed,) = ScenarioSchedule([action]).actions
    assert parsed.args["duration"] == 2.0 and parsed.args["torque"] == [0.0, 0.0, 0.0]
