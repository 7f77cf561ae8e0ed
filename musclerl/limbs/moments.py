"""Moment arms of the muscles about the paper's joint motions, by central differences of length."""

from __future__ import annotations

import numpy as np

from .convention import model_to_paper_deg
from .limb import Limb, muscle_lengths


def moment_arms(limb: Limb, at_paper_deg=None, h_deg: float = 0.5) -> np.ndarray:
    """Moment arms r = −dl/dθ in cm per radian, shape (M, J), paper convention, at a posture.

    ``at_paper_deg`` (J,) degrees defaults to the NBP. A positive r means the muscle, shortening,
    moves that joint motion in its positive direction. Near a model joint limit the difference is
    one-sided (the posture is clipped to the limits).
    """
    at = np.asarray(limb.table.target if at_paper_deg is None else at_paper_deg, np.float64)
    out = np.zeros((limb.n_muscles, limb.n_joints))
    for j in range(limb.n_joints):
        lo, hi = at.copy(), at.copy()
        lo[j] -= h_deg
        hi[j] += h_deg
        q_lo, q_hi = np.asarray(limb.paper_to_qpos(lo)), np.asarray(limb.paper_to_qpos(hi))
        span = _paper_span_deg(limb, q_lo, q_hi, j)
        if abs(span) < 1e-9:
            continue
        dl = muscle_lengths(limb.model, q_hi) - muscle_lengths(limb.model, q_lo)
        out[:, j] = -dl / np.deg2rad(span) * 100.0
    return out


def _paper_span_deg(limb: Limb, q_lo, q_hi, j) -> float:
    """Paper-convention angle change (deg) of joint motion j between two clipped postures."""
    p_lo = np.asarray(model_to_paper_deg(limb.table, np.rad2deg(q_lo[limb.free_qadr])))
    p_hi = np.asarray(model_to_paper_deg(limb.table, np.rad2deg(q_hi[limb.free_qadr])))
    return float(p_hi[j] - p_lo[j])
