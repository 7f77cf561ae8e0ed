"""ACRL–NGN: one step against hand-computed numpy values, stability, vmap and jit-cache checks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from musclerl.agents import ngn

SA, SV, SPA, SPV = 5.0, 10.0, 10.0, 20.0


def tiny(**kw):
    base = dict(n_muscles=2, n_joints=1, grid=2, sigma_angle=SA, sigma_vel=SV, span_angle=SPA, span_vel=SPV)
    base.update(kw)
    return ngn.NGNConfig(**base)


def sig(x):
    return 1.0 / (1.0 + np.exp(-x))


def hand_basis(x, y):
    """Centres, angle-major: (−10,−20), (−10,20), (10,−20), (10,20)."""
    ca = np.array([-SPA, -SPA, SPA, SPA])
    cv = np.array([-SPV, SPV, -SPV, SPV])
    big = np.exp(-(((x - ca) / SA) ** 2) - ((y - cv) / SV) ** 2)
    return big / big.sum()


V0 = np.array([0.5, -1.0, 2.0, 0.3])
W0 = np.array([[0.2, -0.4], [1.0, 0.0], [-0.3, 0.7], [0.5, 0.1]])
E0 = np.array([[0.1, 0.2, 0.0, 0.05], [0.0, 0.3, 0.1, 0.0]])
OBS = np.array([[3.0, -5.0, 0.01, 0.0, 0.2, 0.3], [-4.0, 12.0, 0.0, 0.0, 0.1, 0.1]])
NXT = np.array([[2.0, -1.0, 0.0, 0.0, 0.2, 0.3], [-6.0, 8.0, 0.0, 0.0, 0.1, 0.1]])
REW = np.array([1.5, -0.5])
DONE = np.array([False, True])


def tiny_state():
    """W0 is w_im (basis i, muscle m), as the paper writes it; the state stores it muscle-major, (M, K)."""
    return ngn.NGNState(v=jnp.asarray(V0, jnp.float32), w=jnp.asarray(W0.T, jnp.float32),
                        e=jnp.asarray(E0, jnp.float32))


def test_basis_value_actor_by_hand():
    cfg = tiny()
    st = tiny_state()
    b = np.asarray(ngn.basis(cfg, OBS))
    bh = np.stack([hand_basis(3.0, -5.0), hand_basis(-4.0, 12.0)])
    np.testing.assert_allclose(b, bh, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(b.sum(-1), 1.0, rtol=1e-6)
    np.testing.assert_allclose(np.asarray(ngn.value(cfg, st, OBS)), bh @ V0, rtol=1e-5)
    np.testing.assert_allclose(np.asarray(ngn.actor(cfg, st, OBS)), bh @ W0, rtol=1e-5, atol=1e-7)
    assert cfg.n_basis == 4 and ngn.init(cfg, jax.random.key(0), 3).e.shape == (3, 4)


@pytest.mark.parametrize("reward_dt", [False, True])
@pytest.mark.parametrize("trace", ["exact", "euler"])
def test_one_step_by_hand(reward_dt, trace):
    cfg = tiny(reward_dt=reward_dt, trace=trace, A=1.3, B=-3.0)
    st = tiny_state()
    action, aux = ngn.act(cfg, st, jnp.asarray(OBS), jax.random.key(7))
    n = np.asarray(aux["noise"])
    assert n.shape == (2, 2) and np.all((n >= 0) & (n < 1))
    b = np.stack([hand_basis(3.0, -5.0), hand_basis(-4.0, 12.0)])
    bn = np.stack([hand_basis(2.0, -1.0), hand_basis(-6.0, 8.0)])
    v_s, v_n = b @ V0, bn @ V0
    sigma = np.exp(-0.5 * v_s)
    np.testing.assert_allclose(np.asarray(aux["sigma"]), sigma, rtol=1e-5)
    np.testing.assert_allclose(np.asarray(action), sig(-1.3 * (b @ W0 + sigma[:, None] * n) + 3.0), rtol=1e-5)

    new, info = ngn.update(cfg, st, jnp.asarray(OBS), action, aux, jnp.asarray(REW), jnp.asarray(NXT),
                           jnp.asarray(DONE))
    dt, tau, kappa = 0.01, 0.05, 0.05
    r = REW * dt if reward_dt else REW
    delta = r + (1 - dt / tau) * v_n - v_s
    np.testing.assert_allclose(np.asarray(info["td_error"]), delta, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(info["value"]), v_s, rtol=1e-5)
    if trace == "exact":
        e = E0 * np.exp(-dt / kappa) + kappa * (1 - np.exp(-dt / kappa)) * b
    else:
        e = (1 - dt / kappa) * E0 + dt * b
    dv = 0.3 * (delta[:, None] * e).mean(0)
    dw = 0.11 * np.einsum("e,ek,em->km", delta * sigma, b, n) / 2
    np.testing.assert_allclose(np.asarray(new.v), V0 + dv, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(np.asarray(new.w).T, W0 + dw, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(np.asarray(new.e[0]), e[0], rtol=1e-5, atol=1e-8)
    np.testing.assert_array_equal(np.asarray(new.e[1]), 0.0)  # done → trace reset after the update


@pytest.mark.parametrize("layout", ["shared_grid", "per_joint"])
def test_handed_features_give_the_same_step(layout):
    """act(features=b(s)) and update(next_features=b(s')) equal the step that computes the bases itself."""
    cfg = ngn.NGNConfig(n_muscles=3, n_joints=2, grid=3, layout=layout)
    k = jax.random.split(jax.random.key(5), 4)
    obs, nxt = (20.0 * jax.random.normal(kk, (2, 2 * 2 + 2 * 3)) for kk in k[:2])
    st = ngn.init(cfg, k[2], n_envs=2).replace(w=jax.random.normal(k[3], (3, cfg.n_basis)))
    args = (jnp.ones(2), nxt, jnp.array([False, True]))
    a0, aux0 = ngn.act(cfg, st, obs, k[0])
    a1, aux1 = ngn.act(cfg, st, obs, k[0], features=ngn.features(cfg, obs))
    np.testing.assert_array_equal(np.asarray(a0), np.asarray(a1))
    s0, _ = ngn.update(cfg, st, obs, a0, aux0, *args)
    s1, _ = ngn.update(cfg, st, obs, a1, aux1, *args, next_features=ngn.features(cfg, nxt))
    for x, y in zip(jax.tree.leaves(s0), jax.tree.leaves(s1), strict=True):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-6, atol=1e-8)
    assert not np.allclose(np.asarray(s0.w), np.asarray(st.w))  # the step did learn


@pytest.mark.parametrize("layout", ["shared_grid", "per_joint"])
def test_far_state_is_finite_and_normalised(layout):
    cfg = ngn.NGNConfig(n_muscles=3, layout=layout)
    obs = jnp.concatenate([jnp.full((5,), 1e4), jnp.full((5,), -1e4), jnp.zeros(6)])
    b = np.asarray(ngn.basis(cfg, obs))
    assert np.all(np.isfinite(b))
    np.testing.assert_allclose(b.reshape(-1, 144).sum(-1), 1.0, rtol=1e-5)
    # all the mass sits on the corner centre (70°, −300°/s)
    assert b.reshape(-1, 12, 12)[0, -1, 0] == pytest.approx(1.0, abs=1e-5)


def test_vmap_over_configs_matches_single_runs():
    st = tiny_state()
    c1, c2 = tiny(alpha_v=0.3), tiny(alpha_v=0.05)
    _, aux = ngn.act(c1, st, jnp.asarray(OBS), jax.random.key(3))
    aux = {"noise": aux["noise"]}  # no cached basis: update computes it under the vmapped config
    args = (jnp.asarray(OBS), None, aux, jnp.asarray(REW), jnp.asarray(NXT), jnp.asarray(DONE))

    def f(c):
        return ngn.update(c, st, *args)[0]

    both = jax.vmap(f)(ngn.stack_configs(c1, c2))
    for i, c in enumerate((c1, c2)):
        single = f(c)
        np.testing.assert_allclose(np.asarray(both.v[i]), np.asarray(single.v), rtol=1e-6)
        np.testing.assert_allclose(np.asarray(both.w[i]), np.asarray(single.w), rtol=1e-6)
    assert not np.allclose(np.asarray(both.v[0]), np.asarray(both.v[1]))


def test_per_joint_layout():
    cfg = ngn.NGNConfig(n_muscles=4, n_joints=2, grid=3, layout="per_joint")
    one = ngn.NGNConfig(n_muscles=4, n_joints=1, grid=3)
    obs = jnp.asarray([[10.0, -30.0, 50.0, 100.0] + [0.0] * 8, [0.0, 5.0, -2.0, 0.0] + [0.0] * 8])
    b = np.asarray(ngn.basis(cfg, obs))
    assert cfg.n_basis == 18 and b.shape == (2, 18)
    np.testing.assert_allclose(b.reshape(2, 2, 9).sum(-1), 1.0, rtol=1e-6)
    for j in range(2):
        obs_j = obs[:, jnp.array([j, 2 + j])]
        np.testing.assert_allclose(b[:, 9 * j : 9 * (j + 1)], np.asarray(ngn.basis(one, obs_j)), rtol=1e-6)
    st = ngn.init(cfg, jax.random.key(0), n_envs=2)
    assert st.v.shape == (18,) and st.w.shape == (4, 18) and st.e.shape == (2, 18)
    action, aux = ngn.act(cfg, st, obs, jax.random.key(1))
    new, _ = ngn.update(cfg, st, obs, action, aux, jnp.ones(2), obs, jnp.zeros(2, bool))
    assert action.shape == (2, 4) and new.w.shape == (4, 18)


def test_act_without_exploration_is_deterministic():
    cfg = tiny(A=0.7, B=-2.0)
    st = tiny_state()
    a1, aux1 = ngn.act(cfg, st, jnp.asarray(OBS), jax.random.key(1), explore=False)
    a2, _ = ngn.act(cfg, st, jnp.asarray(OBS), jax.random.key(2), explore=False)
    np.testing.assert_array_equal(np.asarray(a1), np.asarray(a2))
    np.testing.assert_array_equal(np.asarray(aux1["noise"]), 0.0)
    a = np.stack([hand_basis(3.0, -5.0), hand_basis(-4.0, 12.0)]) @ W0
    np.testing.assert_allclose(np.asarray(a1), sig(-0.7 * a + 2.0), rtol=1e-5)


def test_act_update_traced_once():
    count = {"n": 0}

    @jax.jit
    def step(cfg, st, obs, key):
        count["n"] += 1
        action, aux = ngn.act(cfg, st, obs, key)
        e = obs.shape[0]
        return ngn.update(cfg, st, obs, action, aux, jnp.ones(e), obs, jnp.zeros(e, bool))

    cfg = ngn.NGNConfig(n_muscles=3)
    st = ngn.init(cfg, jax.random.key(0), n_envs=2)
    for i, kw in enumerate([{}, {"alpha_v": 0.1, "tau": 0.2}, {"A": 2.0, "B": -1.0, "sigma_angle": 10.0}]):
        obs = jax.random.normal(jax.random.key(i), (2, 16)) * 20
        st, _ = step(cfg.replace(**kw), st, obs, jax.random.key(10 + i))
    assert count["n"] == 1
    assert np.all(np.isfinite(np.asarray(st.w)))


def test_bad_static_fields_raise():
    with pytest.raises(ValueError, match="bogus"):
        ngn.NGNConfig(n_muscles=2, layout="bogus")
    with pytest.raises(ValueError, match="rk4"):
        ngn.NGNConfig(n_muscles=2, trace="rk4")
