"""Gen3 dynamics from Pinocchio, with the rotor armature kept explicit.

Eq. (1) of the paper, M(q) q̈ + C(q, q̇) q̇ + g(q) = τ + τe, holds at two places on a Gen3 joint:

* link side, what the joint torque sensor at the actuator output sees: M = ``M_link``;
* motor side, what the torque command must drive: M = ``M_motor`` = M_link + diag(armature),
  the reflected rotor inertia being on the motor side of the sensor.

The Pinocchio model is built from gen3.xml with its armature zeroed, so every matrix it returns
is link-side and the armature is added here, in one visible place.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from kinova_safe_compliance.description import FRAMES, MJCF_PATH, load_spec, mjcf_variant
from kinova_safe_compliance.errors import KinovaSafeComplianceError

__all__ = ["DynamicsError", "DynamicsTerms", "Gen3Dynamics", "model_arrays"]

_REFERENCES = {
    "world": pin.LOCAL_WORLD_ALIGNED,  # origin at the frame, axes of the world (base) frame
    "local": pin.LOCAL,
}


class DynamicsError(KinovaSafeComplianceError):
    """A dynamics query with a bad frame, reference frame or state."""


class DynamicsTerms(NamedTuple):
    """The joint-space terms at one state (q, q̇). Units: N.m, kg.m^2, N.m.s.

    A named tuple: made at every control tick, it costs half of a frozen dataclass.

    Attributes:
        M_link: link-side inertia M(q) [kg.m^2], without armature.
        M_motor: motor-side inertia M(q) + diag(armature) [kg.m^2].
        C: Coriolis matrix C(q, q̇) with Ṁ = C + Cᵀ [N.m.s].
        Cv: C(q, q̇) q̇ [N.m].
        CTv: C(q, q̇)ᵀ q̇ [N.m] (eq. (3)).
        g: gravity torque g(q) [N.m].
        p: link-side generalized momentum p = M_link q̇ [N.m.s] (eq. (4)).
    """

    M_link: np.ndarray
    M_motor: np.ndarray
    C: np.ndarray
    Cv: np.ndarray
    CTv: np.ndarray
    g: np.ndarray
    p: np.ndarray


class Gen3Dynamics:
    """Pinocchio dynamics of the Gen3 described by gen3.xml.

    Call :meth:`compute` once per control tick; frame queries then use that tick's kinematics.

    Args:
        armature: seven reflected rotor inertias [kg.m^2]; default: the MJCF's.
        ft_sensor_mass: mass of the F/T sensor body [kg]; default: the MJCF's (0.345);
            0 gives the bare arm.
    """

    def __init__(self, armature=None, ft_sensor_mass: float | None = None):
        self.spec = load_spec()
        self.joint_names = self.spec.joint_names
        self.armature = (self.spec.armature.copy() if armature is None
                         else np.asarray(armature, dtype=float).copy())
        if self.armature.shape != (7,) or not np.all(np.isfinite(self.armature)):
            raise DynamicsError(f"armature must be 7 finite values, got {armature!r}")
        path = MJCF_PATH if ft_sensor_mass is None else mjcf_variant(ft_sensor_mass)
        try:
            self.model = pin.buildModelFromMJCF(str(path))
        finally:
            if path != MJCF_PATH:
                Path(path).unlink(missing_ok=True)
        self.model.armature[:] = 0.0  # link side; the armature is added explicitly below
        self.data = self.model.createData()
        self._frame_ids = {name: self.model.getFrameId(name) for name in FRAMES}
        self._zeros = np.zeros(self.model.nv)
        self._armature_matrix = np.diag(self.armature)
        self._q = self._key = self._terms = None

    @property
    def nv(self) -> int:
        return self.model.nv

    def compute(self, q, v) -> DynamicsTerms:
        """Compute every joint-space term and the frame kinematics at (q [rad], q̇ [rad/s]).

        Every array of the result is new. Asked again at the same (q, q̇), bit for bit, with no
        other state in between, it returns the same terms object without recomputing: an
        estimator and a controller that share one model in one process (and see the same joint
        state) pay for one computation, so a caller must not modify the arrays in place (none
        does; marking them read-only would cost ~3 µs a call). Speed: five Pinocchio calls of
        about 1 µs each, which return new arrays; the numpy work around them is kept to one
        operation per term, because on 7x7 arrays each call costs about 1 µs of overhead.

        Raises:
            DynamicsError: if q or q̇ is not 7 finite values.
        """
        q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
        if q.shape != (7,) or v.shape != (7,) or not math.isfinite(sum(q.tolist())
                                                                   + sum(v.tolist())):
            q, v = self._check("q", q), self._check("v", v)  # raises, or passes an overflow
        key = (q.tobytes(), v.tobytes())
        if key == self._key:
            return self._terms
        model, data = self.model, self.data
        pin.forwardKinematics(model, data, q, v, self._zeros)  # a = 0: frame accel = J̇ q̇
        pin.computeJointJacobians(model, data)  # from the placements just computed
        # frame placements are updated per query, for the one frame asked (frame_pose)
        # The WORLD convention fills the whole matrix, exactly symmetric (LOCAL: the upper half).
        M = pin.crba(model, data, q, pin.Convention.WORLD)
        C = pin.computeCoriolisMatrix(model, data, q, v)
        g = pin.computeGeneralizedGravity(model, data, q)
        # positional, in the field order (M_link, M_motor, C, Cv, CTv, g, p): cheaper by keyword
        terms = DynamicsTerms(M, M + self._armature_matrix, C, C.dot(v), v.dot(C), g, M.dot(v))
        self._q, self._key, self._terms = q, key, terms
        return terms

    def frame_pose(self, frame: str) -> np.ndarray:
        """Homogeneous transform ⁰T_frame (4x4, [m]) at the last computed q."""
        # oMf = oMi · placement for this frame only; half the cost of indexing data.oMf
        return pin.updateFramePlacement(self.model, self.data, self._frame_id(frame)).homogeneous

    def frame_rotation(self, frame: str) -> np.ndarray:
        """⁰R_frame (3x3), the rotation of :meth:`frame_pose`, at the last computed q."""
        placement = pin.updateFramePlacement(self.model, self.data, self._frame_id(frame))
        return placement.rotation.copy()

    def frame_jacobian(self, frame: str, reference: str = "world") -> np.ndarray:
        """Frame Jacobian J (6x7, rows [linear; angular]) at the last computed q.

        ``reference="world"``: origin at the frame, axes of the base frame (what MuJoCo's
        mj_jacSite/mj_jacBody return); ``"local"``: the frame's own axes.
        """
        frame_id, ref = self._frame_and_reference(frame, reference)
        return pin.getFrameJacobian(self.model, self.data, frame_id, ref)  # a new array

    def frame_jacobian_dot_v(self, frame: str, reference: str = "world") -> np.ndarray:
        """J̇ q̇ (6, [m/s^2; rad/s^2]): the frame's classical acceleration when q̈ = 0."""
        frame_id, ref = self._frame_and_reference(frame, reference)
        acc = pin.getFrameClassicalAcceleration(self.model, self.data, frame_id, ref)
        return acc.vector.copy()  # [linear; angular]

    def _frame_and_reference(self, frame: str, reference: str):
        """(frame id, Pinocchio reference frame); raises as _frame_id and _reference do."""
        frame_id, ref = self._frame_ids.get(frame), _REFERENCES.get(reference)
        if frame_id is None or ref is None or self._q is None:  # the checks, with their errors
            return self._frame_id(frame), self._reference(reference)
        return frame_id, ref

    def _frame_id(self, frame: str) -> int:
        if self._q is None:
            raise DynamicsError("call compute(q, v) before asking for frame kinematics")
        try:
            return self._frame_ids[frame]
        except KeyError:
            raise DynamicsError(f"unknown frame {frame!r}; frames: {', '.join(FRAMES)}") from None

    @staticmethod
    def _reference(reference: str):
        try:
            return _REFERENCES[reference]
        except KeyError:
            raise DynamicsError(
                f"unknown reference {reference!r}; choose one of {', '.join(_REFERENCES)}"
            ) from None

    @staticmethod
    def _check(name: str, x) -> np.ndarray:
        # A Python float sum is NaN or inf if any entry is; only an overflow needs the exact test.
        if x.shape != (7,) or not (math.isfinite(sum(x.tolist())) or np.isfinite(x).all()):
            raise DynamicsError(f"{name} must be 7 finite values, got {x!r}")
        return x

    def __repr__(self) -> str:
        return f"Gen3Dynamics(armature={self.armature.tolist()})"


def model_arrays(dynamics: Gen3Dynamics) -> dict:
    """The model of ``dynamics`` as plain arrays, for the compiled cores' own Pinocchio models.

    The seven joints' placements in their parents (4x4), link masses [kg], centres of mass [m]
    and rotational inertias about them [kg.m^2], and every frame after the joints' own (name,
    parent joint, placement in it). Built from the Python model, so the compiled cores hold the
    numbers that gen3.xml gives here; the armature is not part of it (link side).
    """
    model = dynamics.model
    joints = range(1, model.njoints)
    frames = [f for f in model.frames if f.name in FRAMES]
    return {"joint_placements": [model.jointPlacements[i].homogeneous for i in joints],
            "masses": [model.inertias[i].mass for i in joints],
            "coms": [model.inertias[i].lever.copy() for i in joints],
            "inertias": [model.inertias[i].inertia.copy() for i in joints],
            "frame_names": [f.name for f in frames],
            "frame_parents": [int(f.parentJoint) for f in frames],
            "frame_placements": [f.placement.homogeneous for f in frames]}
