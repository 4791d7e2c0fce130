"""Configuration of the simulated Gen3: every reality-gap effect, the Kortex safeties, the scene.

One frozen dataclass per area; each field carries its range, unit and the source of its default
in ``metadata`` (listed by :func:`~kinova_safe_compliance.sim.params.parameter_specs`, which a
ROS node can turn into descriptors). Build with :meth:`SimConfig.from_dict` from flat dotted keys
(``"friction.coulomb_large"``) or nested dicts, as a ROS params YAML gives them. ``reality_gap: false`` is the one master switch:
:meth:`SimConfig.effective` then returns the exact simulator (no friction, noise, bias,
quantisation, mass error, armature override; feedback sign +1). Sources: UG85 = Gen3 User Guide
Table 33, I#n = Kinova-kortex2_Gen3_G3L issue n, K-doc/K-py = Kortex API docs/example (see
shared/reference/kortex_torque_mode.md §0).
"""

from __future__ import annotations

import dataclasses
import math

import mujoco

from kinova_safe_compliance.description import MJCF_PATH, load_spec

__all__ = [
    "ArmatureConfig", "EncoderConfig", "FrictionConfig", "FtSensorConfig", "KortexConfig",
    "ModelErrorConfig", "PositionLoopConfig", "SceneConfig", "SimConfig", "TorqueSensorConfig",
]

DT = 0.001  # [s] the MJCF timestep and Kortex's 1 kHz low-level rate (K-doc servoing modes)
_SPEC = load_spec()
_HOME = tuple(float(x) for x in mujoco.MjModel.from_xml_path(str(MJCF_PATH)).key("home").qpos)


def _p(default, lo=None, hi=None, unit="", doc="", kind="double", size=None):
    meta = {"lo": lo, "hi": hi, "unit": unit, "doc": doc, "kind": kind, "size": size}
    if isinstance(default, (list, tuple)):
        return dataclasses.field(default=tuple(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


@dataclasses.dataclass(frozen=True)
class FrictionConfig:
    """Joint friction on the motor side of the torque sensor: τ_f = τ_c·tanh(q̇/v_s) + b·q̇.

    Smooth (tanh) rather than stick-slip: it is deterministic, needs no constraint solver and
    stays stable at 1 ms as long as its slope at rest obeys (τ_c/v_s + b)·dt/armature <= 1
    (checked). Kinova publishes no friction (gen3_params.yaml friction_damping); I#38 reports a
    few N.m lost before the sensor at low speed on a small actuator (4 N.m commanded, 0.8 read),
    an upper bound since it includes the velocity loop. Defaults are engineering estimates
    (harmonic drives, ratio ~100: Coulomb a few % of the rated torque).
    """

    coulomb_large: float = _p(1.5, 0.0, 20.0, "N.m", "Coulomb level, large actuators (estimate)")
    coulomb_small: float = _p(0.6, 0.0, 10.0, "N.m", "Coulomb level, small actuators (estimate)")
    viscous_large: float = _p(0.5, 0.0, 20.0, "N.m.s/rad", "viscous coefficient, large (estimate)")
    viscous_small: float = _p(0.25, 0.0, 10.0, "N.m.s/rad", "viscous coefficient, small (estimate)")
    smoothing_velocity: float = _p(0.1, 1e-3, 10.0, "rad/s",
                                   "v_s of tanh(q̇/v_s): width of the Coulomb sign change")


@dataclasses.dataclass(frozen=True)
class ArmatureConfig:
    """Simulated reflected rotor inertia; defaults are the MJCF's nominal values (design §4)."""

    large: float = _p(float(_SPEC.armature[0]), 1e-4, 1.0, "kg.m^2", "armature, joints 1-4 (MJCF)")
    small: float = _p(float(_SPEC.armature[6]), 1e-4, 1.0, "kg.m^2", "armature, joints 5-7 (MJCF)")


@dataclasses.dataclass(frozen=True)
class TorqueSensorConfig:
    """Joint torque sensor at the actuator output (I#38: "measured at the output shaft").

    reading = feedback_sign·(τ_out + noise) + bias − offset (offset: Kortex SetTorqueOffset).
    Kinova publishes no resolution or noise (gen3_params.yaml torque_sensors): noise is an
    estimate (~0.1 % of the 105 / 52 N.m hard range). Bias: joint-dependent offsets that must be
    redone after restarts are reported in I#38 and ros_kortex#237; magnitudes are estimates.
    """

    noise_std_large: float = _p(0.1, 0.0, 10.0, "N.m", "white-noise std, large actuators")
    noise_std_small: float = _p(0.05, 0.0, 5.0, "N.m", "white-noise std, small actuators")
    bias_std_large: float = _p(0.5, 0.0, 20.0, "N.m", "std of the per-joint bias draw, large")
    bias_std_small: float = _p(0.2, 0.0, 10.0, "N.m", "std of the per-joint bias draw, small")
    bias: tuple = _p((), -20.0, 20.0, "N.m", "explicit per-joint bias; empty = drawn from seed",
                     kind="double_array", size=(0, 7))
    feedback_sign: int = _p(1, -1, 1, "1", "+1 = URDF joint-torque sign (kortex md §5), or -1",
                            kind="integer")


@dataclasses.dataclass(frozen=True)
class EncoderConfig:
    """Joint position quantisation. Not published; 2π/2^16 (16-bit per turn) is an estimate."""

    resolution: float = _p(2.0 * math.pi / 65536.0, 0.0, 0.01, "rad", "quantisation step; 0 = off")


@dataclasses.dataclass(frozen=True)
class ModelErrorConfig:
    """Simulated link masses/COMs against the nominal model (seeded, uniform draws).

    Each link mass (and its inertia tensor) is scaled by U(1−s, 1+s), each COM moved by U(±c)
    per axis. Estimates: CAD masses miss cables and screws by a few %; gen3_params.yaml D2 shows
    a ~23 mm COM sign doubt at the bracelet.
    """

    mass_scale: float = _p(0.05, 0.0, 0.5, "1", "relative half-range s of the mass factors")
    com_offset: float = _p(0.005, 0.0, 0.05, "m", "half-range c of the COM shift per axis")


@dataclasses.dataclass(frozen=True)
class FtSensorConfig:
    """F/T sensor noise and untared offset, carried for the RDT box (applied there, not here).

    ATI-Mini58-class figures recalled, not checked against a document: engineering estimates.
    """

    force_noise_std: float = _p(0.1, 0.0, 50.0, "N", "force noise std per axis")
    torque_noise_std: float = _p(0.002, 0.0, 5.0, "N.m", "torque noise std per axis")
    force_bias: tuple = _p((0.4, -0.3, 1.2), -500.0, 500.0, "N", "untared force offset",
                           kind="double_array", size=(3,))
    torque_bias: tuple = _p((0.01, -0.008, 0.004), -50.0, 50.0, "N.m", "untared torque offset",
                            kind="double_array", size=(3,))

    def noise_std(self) -> tuple:
        """The six noise stds [N, N, N, N.m, N.m, N.m], as the RDT transducer takes them."""
        return (self.force_noise_std,) * 3 + (self.torque_noise_std,) * 3

    def sensor_bias(self) -> tuple:
        """The six offsets [N, N.m], as the RDT transducer takes them."""
        return tuple(self.force_bias) + tuple(self.torque_bias)


@dataclasses.dataclass(frozen=True)
class PositionLoopConfig:
    """The actuators' position loop in POSITION mode, shaped by M(q) (see kortex.py for why)."""

    bandwidth_hz: float = _p(20.0, 0.5, 60.0, "Hz", "closed-loop natural frequency (estimate)")
    damping_ratio: float = _p(1.0, 0.1, 2.0, "1", "closed-loop damping ratio")


@dataclasses.dataclass(frozen=True)
class KortexConfig:
    """Actuator safeties (UG85 default error thresholds; upper bounds = UG85 hard limits).

    ``watchdog_timeout`` is 20 ms, 20 missed periods of the 1 kHz low-level loop. Kinova does
    not publish the actuators' command watchdog (kortex_torque_mode.md §8, UNVERIFIED): its docs
    give the 1 kHz UDP cyclic rate ("low-level cyclic communication at 1kHz"), the Python
    example's 3 ms Refresh timeout, and the session's connection_inactivity_timeout (2000 ms in
    the examples), which "stops any movements initiated from this session" — a session-level
    stop, far too long for a joint left under its last torque (2 s of it drifted joint 2 by
    3.7 deg, issue #15). Franka's FCI, the common reference for 1 kHz torque control, stops
    after 20 missed 1 ms commands in a row (communication_constraints_violation; Polymetis
    troubleshooting). 20 ms also lets the single late steps of a Python graph through (it holds
    98.6-99.5 % of the deadlines, late steps one at a time: docs/timing.md), while an arm under
    a held gravity torque moves a few hundredths of a degree in that time.
    """

    following_error_deg: float = _p(5.0, 0.1, 10.0, "deg", "FOLLOWING_ERROR threshold (UG85)")
    max_velocity_large_deg_s: float = _p(120.0, 1.0, 150.0, "deg/s", "MAXIMUM_VELOCITY, large")
    max_velocity_small_deg_s: float = _p(200.0, 1.0, 250.0, "deg/s", "MAXIMUM_VELOCITY, small")
    max_torque_large: float = _p(104.5, 1.0, 105.0, "N.m", "MAXIMUM_TORQUE reading, large (UG85)")
    max_torque_small: float = _p(51.3, 1.0, 52.0, "N.m", "MAXIMUM_TORQUE reading, small (UG85)")
    watchdog_timeout: float = _p(0.02, 0.002, 60.0, "s", "silent stream in TORQUE -> "
                                 "WATCHDOG_TRIGGERED: 20 missed 1 kHz periods (Kortex gives no "
                                 "actuator period; libfranka's 20 lost packets in a row)")
    switch_tolerance_deg: float = _p(0.5, 0.001, 5.0, "deg", "|commanded - measured| allowed "
                                     "when switching control mode (estimate, < 3 deg warning)")


@dataclasses.dataclass(frozen=True)
class SceneConfig:
    """Scenario objects. Payload 1.25 kg: the paper's Table I; the rest are engineering choices."""

    payload_mass: float = _p(1.25, 0.01, 10.0, "kg", "default payload mass (paper, Table I)")
    payload_radius: float = _p(0.03, 0.005, 0.045, "m", "payload sphere radius (1.25 kg of lead); "
                               "< 50 mm, so it never reaches the F/T sensor body")
    weight_mass: float = _p(0.5, 0.01, 10.0, "kg", "default mass of the dropped weight")
    weight_radius: float = _p(0.025, 0.005, 0.1, "m", "dropped weight sphere radius")


_SECTIONS = {"friction": FrictionConfig, "armature": ArmatureConfig,
             "torque_sensor": TorqueSensorConfig, "encoder": EncoderConfig,
             "model_error": ModelErrorConfig, "ft_sensor": FtSensorConfig,
             "position_loop": PositionLoopConfig, "kortex": KortexConfig, "scene": SceneConfig}


def _section(cls):
    return dataclasses.field(default_factory=cls, metadata={"section": True})


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Everything the simulated driver is configured with. Build with :meth:`from_dict`."""

    reality_gap: bool = _p(True, unit="", doc="master switch: false turns every effect off",
                           kind="bool")
    seed: int = _p(0, 0, 2**63 - 1, "", "seed of every random draw (model error, bias, noise)",
                   kind="integer")
    initial_position: tuple = _p(_HOME, unit="rad", doc="initial joint angles (gen3.xml home)",
                                 kind="double_array", size=(7,))
    friction: FrictionConfig = _section(FrictionConfig)
    armature: ArmatureConfig = _section(ArmatureConfig)
    torque_sensor: TorqueSensorConfig = _section(TorqueSensorConfig)
    encoder: EncoderConfig = _section(EncoderConfig)
    model_error: ModelErrorConfig = _section(ModelErrorConfig)
    ft_sensor: FtSensorConfig = _section(FtSensorConfig)
    position_loop: PositionLoopConfig = _section(PositionLoopConfig)
    kortex: KortexConfig = _section(KortexConfig)
    scene: SceneConfig = _section(SceneConfig)

    @classmethod
    def from_dict(cls, values: dict | None = None) -> SimConfig:
        """Build and validate a configuration; missing keys keep their defaults.

        Raises:
            SimulationError: on an unknown key, a wrong type, a non-finite or out-of-range value
                (the message names the key, the value and the valid range), or a broken
                cross-field rule.
        """
        from kinova_safe_compliance.sim.params import build_config  # params imports this module
        return build_config(cls, _SECTIONS, values or {})

    def to_dict(self) -> dict:
        """Flat dotted keys → values (tuples as lists), the inverse of :meth:`from_dict`."""
        from kinova_safe_compliance.sim.params import parameter_specs
        flat = {}
        for spec in parameter_specs():
            value = getattr(_owner(self, spec.key), spec.key.split(".")[-1])
            flat[spec.key] = list(value) if isinstance(value, tuple) else value
        return flat

    def effective(self) -> SimConfig:
        """This configuration as simulated: with ``reality_gap`` false, every effect off."""
        if self.reality_gap:
            return self
        return dataclasses.replace(
            self,
            friction=FrictionConfig(coulomb_large=0.0, coulomb_small=0.0, viscous_large=0.0,
                                    viscous_small=0.0),
            armature=ArmatureConfig(),  # nominal: the controller's model is then exact
            torque_sensor=TorqueSensorConfig(noise_std_large=0.0, noise_std_small=0.0,
                                             bias_std_large=0.0, bias_std_small=0.0,
                                             bias=(0.0,) * 7, feedback_sign=1),
            encoder=EncoderConfig(resolution=0.0),
            model_error=ModelErrorConfig(mass_scale=0.0, com_offset=0.0),
            ft_sensor=FtSensorConfig(force_noise_std=0.0, torque_noise_std=0.0,
                                     force_bias=(0.0,) * 3, torque_bias=(0.0,) * 3))


def _owner(config: SimConfig, key: str):
    return getattr(config, key.split(".")[0]) if "." in key else config
