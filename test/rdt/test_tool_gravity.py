"""A tool's weight removed with gravity in the sensor frame, no robot model in the F/T client.

The wrench must be the one the former compensation gave, which computed the sensor frame's
orientation from the joint angles with the Pinocchio model inside the wrench publisher: the
driver now computes gravity in the sensor frame and sends it as a Vector3Stamped.
"""

import math

import numpy as np
import pytest
from builtin_interfaces.msg import Time

from kinova_safe_compliance.dynamics import Gen3Dynamics
from kinova_safe_compliance.nodes.driver_messages import SensorGravity
from kinova_safe_compliance.rdt import RdtError, ToolGravity, tool_gravity_wrench
from kinova_safe_compliance.rdt.tool_gravity import com_reason

MASS, COM = 0.8, np.array([0.01, -0.02, 0.06])  # [kg], [m] in ft_frame
MEASURED = np.array([1.5, -2.25, 30.0, 0.125, -0.5, 0.75])  # [N, N.m] a raw wrench
POSES = {  # [rad]
    "candle": np.zeros(7),
    "home": np.array([0.0, 0.26179939, 3.14159265, -2.26892803, 0.0, 0.95993109, 1.57079633]),
    "tilted": np.array([0.3, 0.6, -0.4, 1.2, 0.5, -0.7, 0.9]),
    "flipped": np.array([-2.8, -1.9, 1.1, 2.3, -2.9, 2.0, -3.0]),
}


@pytest.fixture(scope="module")
def dynamics():
    return Gen3Dynamics()


def former_compensation(dynamics, q, wrench):
    """The wrench publisher's computation before: Pinocchio at the joint state, then the weight."""
    dynamics.compute(q, np.zeros(7))
    rotation = dynamics.frame_pose("ft_frame")[:3, :3]
    return wrench - tool_gravity_wrench(MASS, COM, rotation.T @ dynamics.model.gravity.linear)


@pytest.mark.parametrize("pose", POSES)
def test_the_same_wrench_as_the_model_based_compensation(dynamics, pose):
    msg = SensorGravity("ft_frame").message(POSES[pose], Time(sec=3, nanosec=5))  # what the driver sends
    assert msg.header.frame_id == "ft_frame" and (msg.header.stamp.sec, msg.header.stamp.nanosec) == (3, 5)
    tool = ToolGravity("ft_frame")
    tool.update((msg.vector.x, msg.vector.y, msg.vector.z), msg.header.frame_id, now=10.0)
    compensated = tool.compensate(MEASURED, MASS, COM, now=10.05, max_age=0.1)
    expected = former_compensation(dynamics, POSES[pose], MEASURED)
    assert np.allclose(compensated, expected, rtol=0.0, atol=1e-12)
    assert math.isclose(np.linalg.norm([msg.vector.x, msg.vector.y, msg.vector.z]), 9.81, rel_tol=1e-12)


def test_candle_pose_weight_points_down_the_sensor_z():
    # At q = 0 the ft_frame axes are the base axes: the weight is -m g along z, moment c × F.
    wrench = tool_gravity_wrench(2.0, [0.1, 0.0, 0.0], [0.0, 0.0, -9.81])
    assert np.allclose(wrench, [0, 0, -19.62, 0, 1.962, 0], atol=1e-12)


def test_without_mass_the_wrench_passes_unchanged_even_without_gravity():
    assert ToolGravity().compensate(MEASURED, 0.0, COM, now=1.0, max_age=0.1) is MEASURED


def test_without_a_fresh_gravity_nothing_is_published():
    tool = ToolGravity()
    assert tool.compensate(MEASURED, MASS, COM, now=1.0, max_age=0.1) is None and not tool.fresh(1.0, 0.1)
    tool.update([0.0, 0.0, -9.81], "ft_frame", now=0.0)
    assert tool.fresh(0.1, 0.1) and tool.compensate(MEASURED, MASS, COM, now=0.1, max_age=0.1) is not None
    assert not tool.fresh(0.1001, 0.1) and tool.compensate(MEASURED, MASS, COM, now=0.1001, max_age=0.1) is None
    tool.clear()
    assert not tool.fresh(1.0, 0.1)


@pytest.mark.parametrize(("frame", "vector", "cause", "text"), [
    ("base_link", [0.0, 0.0, -9.81], "frame", "gravity must be in 'ft_frame', got header.frame_id 'base_link'"),
    ("ft_frame", [0.0, math.nan, -9.81], "non_finite",
     "gravity must be 3 finite values [m/s^2], got [0.0, nan, -9.81]"),
    ("ft_frame", [0.0, -9.81], "non_finite", "gravity must be 3 finite values [m/s^2], got [0.0, -9.81]"),
])
def test_a_bad_gravity_is_refused_and_the_good_one_kept(frame, vector, cause, text):
    tool = ToolGravity("ft_frame")
    tool.update([0.0, 0.0, -9.81], "ft_frame", now=1.0)
    with pytest.raises(RdtError) as refused:
        tool.update(vector, frame, now=1.05)
    assert refused.value.cause == cause and str(refused.value) == text
    assert np.allclose(tool.compensate(MEASURED, MASS, [0, 0, 0], now=1.05, max_age=0.1),
                       MEASURED - [0, 0, -MASS * 9.81, 0, 0, 0])


@pytest.mark.parametrize(("com", "reason"), [
    ([0.0, 0.0, 0.05], None),
    ([0.0, 0.1], "tool_com_m must have 3 values (x, y, z in ft_frame) [m], got 2: [0.0, 0.1]"),
    ([0.0, 0.0, 1.5], "tool_com_m must lie within 1 m of the ft_frame origin on each axis [m], got [0.0, 0.0, 1.5]"),
])
def test_the_centre_of_mass_is_checked(com, reason):
    assert com_reason(com) == reason


def test_repr_shows_the_gravity():
    tool = ToolGravity()
    assert repr(tool) == "ToolGravity(gravity_ft=none)"
    tool.update([0.0, 0.0, -9.81], "ft_frame", now=0.0)
    assert "-9.81" in repr(tool)
