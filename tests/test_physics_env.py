"""Physics backends against MuJoCo C, MJX vs native agreement, the env's reward and its NaN path."""

import importlib.metadata as md

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest
from rollouts import scan_rollout

from musclerl.env import PostureEnv, reward_fn
from musclerl.feedback import make_fcm
from musclerl.limbs import load_limb
from musclerl.physics import diverged, make_backend, resolve_backend


def test_mujoco_matches_mjx_release():
    assert md.version("mujoco") == md.version("mujoco-mjx")


def _postures(lb, n, seed=0):
    rng = np.random.default_rng(seed)
    p = rng.uniform(lb.table.sample_range[:, 0], lb.table.sample_range[:, 1], size=(n, 5))
    return np.asarray(lb.paper_to_qpos(p), np.float64)


@pytest.mark.parametrize("limb", ["right_arm", "right_leg"])
def test_native_equals_mujoco_c(limb):
    lb = load_limb(limb, "all")
    be = make_backend(lb, "native")
    q0 = _postures(lb, 3)
    ctrl = np.random.default_rng(1).uniform(0, 1, (3, lb.n_muscles)).astype(np.float32)
    qs, ls = scan_rollout(be, q0, ctrl, 20)
    d = mujoco.MjData(lb.model)
    for b in range(3):
        mujoco.mj_resetData(lb.model, d)
        d.qpos[:], d.ctrl[:] = q0[b].astype(np.float32), ctrl[b]
        for _ in range(20 * be.n_substeps):
            mujoco.mj_step(lb.model, d)
        mujoco.mj_forward(lb.model, d)
        # state crosses to JAX as float32 once per control step
        np.testing.assert_allclose(np.asarray(qs[-1, b]), d.qpos, atol=2e-4)
        np.testing.assert_allclose(np.asarray(ls[-1, b]), d.actuator_length, atol=2e-6)


@pytest.mark.parametrize("limb,muscles", [("right_arm", "paper"), ("right_leg", "paper")])
def test_mjx_agrees_with_native(limb, muscles):
    """0.2 s from three postures, gentle constant excitation: float32 MJX vs MuJoCo C within 0.5 deg.

    (With jax_enable_x64 the two agree to 1e-4 deg; float32 MJX drifts where joints hit limits.)
    """
    lb = load_limb(limb, muscles)
    q0 = _postures(lb, 3, seed=2)
    ctrl = jnp.asarray(np.random.default_rng(3).uniform(0, 0.2, (3, lb.n_muscles)), jnp.float32)
    qn, ln = scan_rollout(make_backend(lb, "native"), q0, ctrl, 20)
    qm, lm = scan_rollout(make_backend(lb, "mjx"), q0, ctrl, 20)
    err_deg = np.rad2deg(np.abs(np.asarray(qn) - np.asarray(qm))[..., lb.free_qadr])
    assert err_deg.max() < 0.5, err_deg.max(axis=(0, 1))
    assert np.abs(np.asarray(ln) - np.asarray(lm)).max() < 5e-3


def test_resolve_backend():
    assert resolve_backend("auto") == "native"  # CPU
    with pytest.raises(ValueError, match="bullet"):
        resolve_backend("bullet")


def test_reward_by_hand():
    dth = jnp.array([[10.0, -20.0, 0.0, 100.0, 5.0]])
    dv = jnp.array([[0.0, 50.0, -100.0, 0.0, 0.0]])
    u = jnp.array([[0.5, 1.0, 0.0]])
    expect = sum(np.exp(-((x / 100.0) ** 2)) for x in [10, -20, 0, 100, 5, 0, 50, -100, 0, 0]) - 0.01 * 1.25
    np.testing.assert_allclose(reward_fn(dth, dv, u)[0], expect, rtol=1e-6)
    # separate widths (deg for the angle term, deg/s for the velocity term)
    expect2 = (sum(np.exp(-((x / 10.0) ** 2)) for x in [10, -20, 0, 100, 5])
               + sum(np.exp(-((x / 50.0) ** 2)) for x in [0, 50, -100, 0, 0]) - 0.01 * 1.25)
    np.testing.assert_allclose(reward_fn(dth, dv, u, sigma=10.0, sigma_rate=50.0)[0], expect2, rtol=1e-6)


@pytest.fixture(scope="module")
def arm_env():
    lb = load_limb("right_arm", "paper")
    env = PostureEnv(lb, make_backend(lb, "native"), n_envs=3)
    return env, env.default_params(make_fcm("ml", lb.n_muscles, 5, ml_variant="reflex"))


def test_reset_at_nbp_has_zero_error(arm_env):
    env, p = arm_env
    s = env.reset_to(p, jnp.tile(p.target, (3, 1)))
    obs = np.asarray(s.obs)
    np.testing.assert_allclose(obs[:, :10], 0.0, atol=1e-3)  # dθ, dθ̇
    np.testing.assert_allclose(obs[:, 10 : 10 + env.n_muscles], 0.0, atol=1e-5)  # Δl = 0 at the NBP
    assert env.trial_steps == 200 and env.obs_dim == 10 + 2 * env.n_muscles


def test_nan_in_one_env_is_reset_and_counted(arm_env):
    env, p = arm_env
    calls = []

    @jax.jit
    def run(s, poison):
        calls.append(1)
        s = s.replace(phys=s.phys.replace(qvel=s.phys.qvel.at[1].multiply(poison)))

        def body(s, _):
            s = env.step(p, s, jnp.full((3, env.n_muscles), 0.3))
            return s, s.angle

        return jax.lax.scan(body, s, None, length=10)

    s0 = env.reset(p, jax.random.PRNGKey(0))
    clean, a_clean = run(s0, jnp.float32(1.0))
    bad, a_bad = run(s0, jnp.float32(jnp.nan))
    assert len(calls) == 1  # traced once for both calls
    np.testing.assert_array_equal(np.asarray(bad.nan_resets), [0, 1, 0])
    np.testing.assert_array_equal(np.asarray(clean.nan_resets), [0, 0, 0])
    np.testing.assert_array_equal(np.asarray(a_bad)[:, [0, 2]], np.asarray(a_clean)[:, [0, 2]])
    assert np.isfinite(np.asarray(a_bad)).all() and np.isfinite(np.asarray(bad.obs)).all()


def test_huge_state_counts_as_diverged(arm_env):
    env, p = arm_env
    s = env.reset(p, jax.random.PRNGKey(1)).phys
    s = s.replace(qvel=s.qvel.at[2, 0].set(1e11))
    np.testing.assert_array_equal(np.asarray(diverged(s)), [False, False, True])
