"""Rigid-body dynamics of the Gen3 (Pinocchio on the one MJCF)."""

from kinova_safe_compliance.dynamics.gen3_dynamics import DynamicsError, DynamicsTerms, Gen3Dynamics, model_arrays

__all__ = ["DynamicsError", "DynamicsTerms", "Gen3Dynamics", "model_arrays"]
