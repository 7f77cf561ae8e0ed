"""Statics on the free joint motions: the coupling-reduced torque against independent references.

The reference for gravity is the potential energy U(q) = −Σ m_b g·x_b of the posture with the couplings applied
(the float64 twin of ``Limb.full_qpos``), differentiated numerically; for muscles it is virtual work, Σ_m F_m ∂l_m/∂q
with MuJoCo's signed actuator force F (negative: muscles pull), the musculotendon lengths differentiated the same
way. Neither reads ``qfrc_*`` on any DoF.
"""

import mujoco
import numpy as np
import pytest

from musclerl.analysis.diagnosis import holding_load
from musclerl.limbs import load_limb
from musclerl.limbs.moments import free_to_qpos_np

H = 1e-5  # rad, central differences


def _posture(limb, q_free):
    d = mujoco.MjData(limb.model)
    d.qpos[:] = free_to_qpos_np(limb, np.asarray(q_free, np.float64)[None], 0)[0][0]  # float64 full_qpos
    mujoco.mj_forward(limb.model, d)
    return d


def _energy(limb, q_free) -> float:
    d = _posture(limb, q_free)
    return float(-np.sum(limb.model.body_mass * (d.xipos @ limb.model.opt.gravity)))


def _fd(f, q, j):
    qp, qm = q.copy(), q.copy()
    qp[j] += H
    qm[j] -= H
    return (f(qp) - f(qm)) / (2 * H)


@pytest.fixture(scope="module", params=["right_arm", "right_leg"])
def limb(request):
    return load_limb(request.param, "paper")


def _postures(limb):
    rng = np.random.default_rng(3)
    lo, hi = np.deg2rad(limb.model_range_deg).T
    q_nbp = np.asarray(limb.target_qpos, np.float64)[limb.free_qadr]
    inside = rng.uniform(lo + 0.2 * (hi - lo), hi - 0.2 * (hi - lo), size=(2, limb.n_joints))
    return [q_nbp, *inside]


def test_reduced_gravity_torque_is_the_energy_gradient(limb):
    for q in _postures(limb):
        d = _posture(limb, q)
        reduced = -limb.free_jacobian(q).T @ d.qfrc_bias  # qvel = 0: qfrc_bias is gravity's ∂U/∂q
        reference = np.array([-_fd(lambda x: _energy(limb, x), q, j) for j in range(limb.n_joints)])
        np.testing.assert_allclose(reduced, reference, atol=2e-4 * max(1.0, np.abs(reference).max()))


def test_reduced_muscle_torque_is_virtual_work(limb):
    q = _postures(limb)[1]
    d = _posture(limb, q)
    d.act[:] = 0.7
    mujoco.mj_forward(limb.model, d)
    reduced = limb.free_jacobian(q).T @ d.qfrc_actuator
    force = d.actuator_force.copy()
    dl = np.stack([_fd(lambda x: _posture(limb, x).actuator_length.copy(), q, j) for j in range(limb.n_joints)], 1)
    np.testing.assert_allclose(reduced, dl.T @ force, atol=1e-3 * np.abs(force).max() * 0.05)


def test_the_couplings_matter_on_the_leg_knee():
    # reading the free DoF alone drops the knee translations' load: measurably wrong on KNV (the reason for the
    # reduction); the other four joint motions have no slaved DoF
    leg = load_limb("right_leg", "paper")
    q = np.asarray(leg.target_qpos, np.float64)[leg.free_qadr]
    d = _posture(leg, q)
    d.act[:] = 0.5
    mujoco.mj_forward(leg.model, d)
    naive = d.qfrc_actuator[leg.free_dadr]
    reduced = leg.free_jacobian(q).T @ d.qfrc_actuator
    knv = leg.codes.index("KNV")
    assert abs(reduced[knv] - naive[knv]) > 1.0
    np.testing.assert_allclose(np.delete(reduced, knv), np.delete(naive, knv))
    # holding_load's per-muscle torques are the reduced ones, for a muscle that crosses the knee
    h = holding_load(leg)
    i = leg.muscles.index("vaslat_r")
    full = []
    for a in (0.0, 1.0):
        d1 = mujoco.MjData(leg.model)
        d1.qpos[:] = leg.target_qpos
        d1.act[i] = a
        mujoco.mj_forward(leg.model, d1)
        full.append(d1.qfrc_actuator.copy())
    q_t = np.asarray(leg.target_qpos, np.float64)[leg.free_qadr]
    np.testing.assert_allclose(h["per_muscle"][i], leg.free_jacobian(q_t).T @ (full[1] - full[0]), rtol=1e-9, atol=1e-9)
    assert abs(h["per_muscle"][i][knv] - (full[1] - full[0])[leg.free_dadr[knv]]) > 1.0


def test_balanced_leg_setpoints_balance_the_knee_through_its_couplings():
    # MuJoCo's own forward pass with the reflex activations at the NBP, reduced by the Jacobian the tests above check
    # against energy and virtual work: before the reduction the solve balanced the knee's free DoF alone and left
    # 15 N·m on KNV at the NBP (session 4)
    import jax
    import jax.numpy as jnp

    from musclerl.feedback import make_fcm, u_max
    from musclerl.setpoint import static_setpoints

    leg = load_limb("right_leg", "paper")
    fcm = make_fcm("ml", leg.n_muscles, leg.n_joints, ml_variant="reflex", ml_gain=100.0, ml_offset=2.0)
    a0 = float(jax.nn.sigmoid(4.0))
    l0 = static_setpoints(leg, fcm, a0, balanced=True)
    u = a0 * np.asarray(u_max(fcm, jnp.zeros(5), jnp.asarray(leg.l0 / l0 - 1.0, jnp.float32)), np.float64)
    q = np.asarray(leg.target_qpos, np.float64)[leg.free_qadr]
    d = _posture(leg, q)
    d.act[:] = u
    mujoco.mj_forward(leg.model, d)
    net = leg.free_jacobian(q).T @ (d.qfrc_actuator + d.qfrc_passive - d.qfrc_bias)
    assert np.abs(net).max() < 1.0


def test_reflex_torque_breakdown_is_virtual_work_and_sums_to_the_net(limb):
    from musclerl.analysis.diagnosis import reflex_torque
    from musclerl.feedback import make_fcm

    q = _postures(limb)[1]
    fcm = make_fcm("ml", limb.n_muscles, limb.n_joints, ml_variant="reflex", ml_gain=100.0, ml_offset=2.0)
    l0 = np.asarray(limb.l0, np.float64) * 0.97  # every muscle somewhat stretched: the reflex is on
    net, u, parts = reflex_torque(limb, l0, fcm, 0.98, q, breakdown=True)
    assert (u > 0.05).any()
    np.testing.assert_allclose(parts["per_muscle"].sum(0) + parts["passive"] + parts["gravity"], net, atol=1e-9)
    d = _posture(limb, q)
    d.act[:] = u
    mujoco.mj_forward(limb.model, d)
    dl = np.stack([_fd(lambda x: _posture(limb, x).actuator_length.copy(), q, j) for j in range(limb.n_joints)], 1)
    force = d.actuator_force.copy()
    np.testing.assert_allclose(parts["per_muscle"], dl * force[:, None], atol=1e-3 * np.abs(force).max() * 0.05)
    np.testing.assert_allclose(parts["strain"], (d.actuator_length - l0) / l0, atol=1e-6)  # posture via float32
