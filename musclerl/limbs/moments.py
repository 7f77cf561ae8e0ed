"""Moment arms and lengths of the muscles about the paper's joint motions.

``moment_arms`` gives the (M, J) matrix at one posture by central differences of length; ``joint_sweep``
gives lengths and analytic moment arms along one joint motion (paper convention), ``model_joint_sweep``
the same along one model joint (model convention).
"""

from __future__ import annotations

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from .convention import LimbConfigError, model_to_paper_deg, paper_to_model_deg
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


@dataclass(frozen=True)
class JointSweep:
    """Muscle lengths and moment arms along one joint motion, the other joints held fixed.

    ``angles_deg`` (N,) are the swept angles in the convention named by ``convention`` ("paper" or
    "model"); ``length_m`` (N, M) musculotendon lengths in metres; ``moment_arm_cm`` (N, M) moment arms
    r = −dl/dθ in cm per radian of that angle (analytic: MuJoCo's tendon Jacobian chained through the
    angle conventions and joint couplings, not a finite difference).
    """

    code: str
    convention: str
    angles_deg: np.ndarray
    length_m: np.ndarray
    moment_arm_cm: np.ndarray
    muscles: tuple[str, ...]


def evaluate_path(model: mujoco.MjModel, qpos: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Lengths (N, nu) in metres and directional derivatives dl/ds (N, nu) in metres per unit s.

    ``qpos`` (N, nq) postures; ``dq`` (N, nv) the derivative of qpos with respect to the sweep variable s.
    Uses ``actuator_moment`` (the exact Jacobian d actuator_length / d qpos). Hinge/slide joints only.
    """
    if model.nq != model.nv:
        raise ValueError("evaluate_path needs a model whose joints are all hinges or slides (nq == nv)")
    qpos, dq = np.atleast_2d(qpos), np.atleast_2d(dq)
    data = mujoco.MjData(model)
    lengths = np.zeros((len(qpos), model.nu))
    derivs = np.zeros((len(qpos), model.nu))
    dense = np.zeros((model.nu, model.nv))
    for i in range(len(qpos)):
        data.qpos[:] = qpos[i]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_comPos(model, data)
        mujoco.mj_tendon(model, data)
        mujoco.mj_transmission(model, data)
        mujoco.mju_sparse2dense(dense, data.actuator_moment, data.moment_rownnz, data.moment_rowadr,
                                data.moment_colind)
        lengths[i] = data.actuator_length
        derivs[i] = dense @ dq[i]
    return lengths, derivs


def _qpos_and_tangent(fn, x: np.ndarray, direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """fn(x) (N, nq) and its derivative along ``direction``, in float64 (JAX's default float32 would put
    ~1e-7 rad of rounding on every posture)."""
    with jax.enable_x64(True):
        xs, d = jnp.asarray(x, jnp.float64), jnp.asarray(direction, jnp.float64)
        val, tan = jax.vmap(lambda v: jax.jvp(fn, (v,), (d,)))(xs)
        return np.asarray(val, np.float64), np.asarray(tan, np.float64)


def free_to_qpos_np(limb: Limb, q_free: np.ndarray, j: int) -> tuple[np.ndarray, np.ndarray]:
    """NumPy float64 ``Limb.full_qpos``: free model angles (N, J) radians -> (qpos (N, nq), dqpos/dq_j (N, nq)).

    Coupled joints follow their equality polynomials y = y0 + Σ_k c_k x^k, x = q_master − q_master0.
    """
    q_free = np.atleast_2d(np.asarray(q_free, np.float64))
    qpos = np.repeat(limb.model.qpos0[None].astype(np.float64), len(q_free), 0)
    qpos[:, limb.free_qadr] = q_free
    for c, (adr, master) in enumerate(zip(limb.coupled_qadr, limb.coupled_master, strict=True)):
        x = q_free[:, master] - limb.model.qpos0[limb.free_qadr[master]]
        poly = limb.coupled_poly[c]
        qpos[:, adr] = limb.model.qpos0[adr] + sum(poly[k] * x**k for k in range(5))
    return qpos, limb.free_jacobian(q_free)[:, :, j]  # hinge/slide joints: qpos and qvel addresses coincide


def _check_inside(limb: Limb, paper: np.ndarray, code: str) -> None:
    model_deg = np.asarray(paper_to_model_deg(limb.table, paper))
    lo, hi = limb.model_range_deg[:, 0] - 1e-6, limb.model_range_deg[:, 1] + 1e-6
    bad = ~np.isfinite(model_deg) | (model_deg < lo) | (model_deg > hi)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise LimbConfigError(
            f"{limb.name}: sweeping {code} to {paper[i, limb.codes.index(code)]:g} deg (paper) puts "
            f"{limb.table.model_joint[j]} at {model_deg[i, j]:.2f} deg, outside its model range "
            f"[{limb.model_range_deg[j, 0]:.2f}, {limb.model_range_deg[j, 1]:.2f}] deg"
        )


def joint_sweep(limb: Limb, code: str, angles_paper_deg, at_paper_deg=None) -> JointSweep:
    """Lengths (m) and moment arms (cm/rad) of every muscle while paper joint motion ``code`` takes
    ``angles_paper_deg`` (N,) degrees, paper convention, the other joints at ``at_paper_deg`` (J,)
    (default the NBP). A positive moment arm means shortening moves ``code`` in its positive direction.

    Raises LimbConfigError for an unknown code, a non-finite angle, or a posture outside the model's
    joint limits (no clipping: every returned row is the posture asked for).
    """
    j = limb.table.index(code)
    angles = np.atleast_1d(np.asarray(angles_paper_deg, np.float64))
    if angles.ndim != 1 or len(angles) == 0:
        raise LimbConfigError(f"{limb.name}: angles for {code} must be a non-empty 1-D array, got {angles.shape}")
    base = np.asarray(limb.table.target if at_paper_deg is None else at_paper_deg, np.float64)
    if base.shape != (limb.n_joints,):
        raise LimbConfigError(f"{limb.name}: the held posture needs {limb.n_joints} angles, got {base.shape}")
    paper = np.repeat(base[None], len(angles), 0)
    paper[:, j] = angles
    _check_inside(limb, paper, code)
    e_j = np.zeros(limb.n_joints)
    e_j[j] = 1.0

    def qpos_of(p):
        return limb.full_qpos(jnp.deg2rad(paper_to_model_deg(limb.table, p)))

    qpos, dq = _qpos_and_tangent(qpos_of, paper, e_j)
    lengths, dl_ddeg = evaluate_path(limb.model, qpos, dq)
    r = -dl_ddeg * (180.0 / np.pi) * 100.0
    return JointSweep(code, "paper", angles, lengths, r, limb.muscles)


def model_joint_sweep(limb: Limb, j: int, angles_model_deg, at_model_deg=None) -> JointSweep:
    """As ``joint_sweep`` but in the model's convention: free model joint ``j`` (index into the paper's
    order, e.g. 0 = ``elbow_flexion_r``) takes ``angles_model_deg`` (N,) degrees, the other free joints at
    ``at_model_deg`` (J,) model degrees (default the NBP); coupled joints follow their equalities.
    Moment arms are −dl/dq in cm per radian of the model joint.
    """
    angles = np.atleast_1d(np.asarray(angles_model_deg, np.float64))
    base = (np.rad2deg(limb.target_qpos[limb.free_qadr]) if at_model_deg is None
            else np.asarray(at_model_deg, np.float64))
    model_deg = np.repeat(base[None], len(angles), 0)
    model_deg[:, j] = angles
    qpos, dq = free_to_qpos_np(limb, np.deg2rad(model_deg), j)
    lengths, dl_drad = evaluate_path(limb.model, qpos, dq)
    return JointSweep(limb.table.model_joint[j], "model", angles, lengths, -dl_drad * 100.0, limb.muscles)


def model_range_paper_deg(limb: Limb, code: str) -> tuple[float, float]:
    """The model's joint range of linear joint motion ``code`` expressed in paper degrees (lo < hi).

    Raises LimbConfigError for the shoulder pair (SHV/SHW), whose paper range depends on the other angle.
    """
    j = limb.table.index(code)
    if limb.table.kind[j] != "linear":
        raise LimbConfigError(f"{limb.name}: {code} is not a linear joint motion; its range depends on the other")
    ends = (limb.model_range_deg[j] - limb.table.offset[j]) * limb.table.sign[j]
    return float(ends.min()), float(ends.max())
