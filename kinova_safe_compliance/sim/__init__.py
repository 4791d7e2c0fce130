"""The simulated Gen3 behind the ``gen3_driver`` node: MuJoCo physics at 1 ms, Kortex-like
actuators and safeties, the reality gap of shared/design.md §5, scenario objects. No ROS import.

A node creates one :class:`Gen3Simulation` and calls :meth:`Gen3Simulation.step` once per tick
with a :class:`JointCommand` (or ``None`` when none arrived); the returned :class:`SimState`
holds what it publishes (measured joint states, ground truth, Kortex status).
"""

from kinova_safe_compliance.sim.config import (
    ArmatureConfig, EncoderConfig, FrictionConfig, FtSensorConfig, KortexConfig,
    ModelErrorConfig, PositionLoopConfig, SceneConfig, SimConfig, TorqueSensorConfig)
from kinova_safe_compliance.sim.errors import CommandError, SimulationError
from kinova_safe_compliance.sim.kortex import KortexArm
from kinova_safe_compliance.sim.lockstep_gate import GateAction, LockstepGate, RecorderPace
from kinova_safe_compliance.sim.params import ParamSpec, parameter_specs
from kinova_safe_compliance.sim.kortex_types import (
    ArmState, ControlMode, Fault, KortexCounters, KortexStatus, Result, ServoingMode)
from kinova_safe_compliance.sim.simulation import Gen3Simulation
from kinova_safe_compliance.sim.state import JointCommand, SimState

__all__ = [
    "ArmState",
    "ArmatureConfig",
    "CommandError",
    "ControlMode",
    "EncoderConfig",
    "Fault",
    "FrictionConfig",
    "FtSensorConfig",
    "GateAction",
    "Gen3Simulation",
    "JointCommand",
    "KortexArm",
    "KortexConfig",
    "KortexCounters",
    "KortexStatus",
    "LockstepGate",
    "RecorderPace",
    "ModelErrorConfig",
    "ParamSpec",
    "PositionLoopConfig",
    "Result",
    "SceneConfig",
    "ServoingMode",
    "SimConfig",
    "SimState",
    "SimulationError",
    "TorqueSensorConfig",
    "parameter_specs",
]
