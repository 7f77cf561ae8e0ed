"""Limb models built from MyoSuite's myo-sim with MjSpec, and the paper's joint conventions."""

from .convention import LIMBS, JointTable, LimbConfigError, load_table, model_to_paper_deg, paper_to_model_deg
from .limb import DEFAULT_INTEGRATOR, DEFAULT_TIMESTEP, INTEGRATORS, MUSCLE_SETS, Limb, load_limb, muscle_lengths

__all__ = [
    "DEFAULT_INTEGRATOR", "DEFAULT_TIMESTEP", "INTEGRATORS", "LIMBS", "MUSCLE_SETS", "JointTable", "Limb",
    "LimbConfigError", "load_limb", "load_table", "model_to_paper_deg", "muscle_lengths", "paper_to_model_deg",
]
