"""DDPG / TD3 and replay buffer: probe environments with known answers (bsuite/rejax style), no MuJoCo."""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from musclerl.agents import ddpg, replay

N_ENVS = 8


def _config(td3: bool, **kw) -> ddpg.DDPGConfig:
    base = dict(
        obs_dim=1,
        n_muscles=1,
        buffer_size=256,
        batch_size=32,
        td3=td3,
        actor_lr=1e-3,
        critic_lr=1e-2,
        tau=0.05,
        learning_starts=256,  # = buffer_size (the default); explicit so every probe shares one compile
    )
    base.update(kw)
    return ddpg.DDPGConfig(**base)


@functools.partial(jax.jit, static_argnames="n_steps")
def _run(config, probe, key, n_steps):
    """One-state probe, obs always 1, reward ``c - scale * mean((a - a_target)^2)``.

    ``probe`` (data, so every probe shares one compile per static config) holds ``c``, ``scale``,
    ``a_target`` and ``terminal`` (1 cuts bootstrapping every step). Returns (final state, per-step infos
    stacked over steps, initial state).
    """
    obs = jnp.ones((N_ENVS, config.obs_dim), jnp.float32)
    term = jnp.broadcast_to(probe["terminal"], (N_ENVS,))
    done = jnp.zeros((N_ENVS,), jnp.float32)
    k_init, k_loop = jax.random.split(key)
    state = ddpg.init(config, k_init, N_ENVS)

    def body(state, key):
        action, aux = ddpg.act(config, state, obs, key)
        reward = probe["c"] - probe["scale"] * jnp.mean((action - probe["a_target"]) ** 2, axis=-1)
        return ddpg.update(config, state, obs, action, aux, reward, obs, done, terminal=term)

    final, infos = jax.lax.scan(body, state, jax.random.split(k_loop, n_steps))
    return final, infos, state


def _train(config, c=1.0, scale=0.0, a_target=0.7, terminal=False, n_steps=1500, seed=0):
    probe = {
        k: jnp.float32(v) for k, v in dict(c=c, scale=scale, a_target=a_target, terminal=terminal).items()
    }
    return _run(config, probe, jax.random.key(seed), n_steps)


@pytest.mark.parametrize("td3", [False, True], ids=["ddpg", "td3"])
def test_constant_reward_value(td3):
    """r = 1 forever, gamma = 0.9, no terminals: Q -> 1 / (1 - gamma) = 10 for every action."""
    config = _config(td3, gamma=0.9)
    state, info, _ = _train(config, c=1.0)
    assert bool(info["learning"][-1])
    obs = jnp.ones((5, 1))
    acts = jnp.linspace(0.0, 1.0, 5)[:, None]
    q = ddpg.q_values(config, state, obs, acts)
    np.testing.assert_allclose(np.asarray(q), 10.0, rtol=0.1)


@pytest.mark.parametrize("td3", [False, True], ids=["ddpg", "td3"])
def test_action_dependent_reward(td3):
    """r = -(a - 0.7)^2, one state, terminal every step (gamma = 0): a* -> 0.7 and Q(s, a*) -> 0."""
    config = _config(td3, gamma=0.0, noise_std=0.1)  # exploration near a* sharpens Q there
    state, _, _ = _train(config, c=0.0, scale=1.0, a_target=0.7, terminal=True)
    obs = jnp.ones((1, 1))
    a_star, _ = ddpg.act(config, state, obs, jax.random.key(1), explore=False)
    assert abs(float(a_star[0, 0]) - 0.7) < 0.1
    q = ddpg.q_values(config, state, obs, a_star)
    assert np.all(np.abs(np.asarray(q)) < 0.05)


def test_replay_wraparound_and_sampling():
    buf = replay.init(capacity=5, obs_dim=2, act_dim=1)

    def batch(start, n):
        v = jnp.arange(start, start + n, dtype=jnp.float32)
        return v[:, None].repeat(2, 1), v[:, None], v, v[:, None].repeat(2, 1) + 0.5, jnp.zeros(n)

    buf = replay.add_batch(buf, *batch(0, 3))
    assert int(buf.size) == 3 and int(buf.ptr) == 3
    s = replay.sample(buf, jax.random.key(0), 200)
    assert set(np.asarray(s["reward"]).tolist()) == {0.0, 1.0, 2.0}
    np.testing.assert_array_equal(s["obs"][:, 0], s["reward"])
    np.testing.assert_array_equal(s["next_obs"][:, 1], s["reward"] + 0.5)

    buf = replay.add_batch(buf, *batch(3, 4))  # 7 written into 5 slots: 5, 6 overwrite 0, 1
    assert int(buf.size) == 5 and int(buf.ptr) == 2
    np.testing.assert_array_equal(buf.reward, [5.0, 6.0, 2.0, 3.0, 4.0])
    buf = replay.add_batch(buf, *batch(7, 2))
    assert int(buf.size) == 5 and int(buf.ptr) == 4
    s = replay.sample(buf, jax.random.key(1), 500)
    assert set(np.asarray(s["reward"]).tolist()) == {4.0, 5.0, 6.0, 7.0, 8.0}
    np.testing.assert_array_equal(s["action"][:, 0], s["reward"])

    with pytest.raises(ValueError):
        replay.add_batch(buf, *batch(0, 6))


def test_replay_vmaps_over_learners():
    bufs = jax.vmap(lambda _: replay.init(4, 1, 1))(jnp.arange(3))
    r = jnp.arange(6, dtype=jnp.float32).reshape(3, 2)
    bufs = jax.vmap(replay.add_batch)(bufs, r[..., None], r[..., None], r, r[..., None], jnp.zeros((3, 2)))
    s = jax.vmap(replay.sample, in_axes=(0, 0, None))(bufs, jax.random.split(jax.random.key(0), 3), 50)
    for i in range(3):
        assert set(np.asarray(s["reward"][i]).tolist()) == {2.0 * i, 2.0 * i + 1}


@pytest.mark.parametrize("td3", [False, True], ids=["ddpg", "td3"])
def test_vmap_over_seeds_and_single_trace(td3):
    """Two independent learners with different actor_lr diverge; the jitted update traces once."""
    # learning_starts=None: the default, buffer_size = 16 = 2 calls of 8 envs.
    cfg_a = _config(td3, actor_lr=1e-3, buffer_size=16, learning_starts=None)
    cfg_b = _config(td3, actor_lr=1e-1, buffer_size=16, learning_starts=None)
    cfgs = ddpg.stack_configs(cfg_a, cfg_b)
    keys = jnp.stack([jax.random.key(0), jax.random.key(0)])  # same seed: only the lr differs
    states = jax.vmap(ddpg.init, in_axes=(0, 0, None))(cfgs, keys, N_ENVS)
    traces = []

    def step(cfg, state, key):
        traces.append(1)
        obs = jnp.ones((N_ENVS, 1))
        action, aux = ddpg.act(cfg, state, obs, key)
        r = -jnp.sum((action - 0.7) ** 2, -1)
        return ddpg.update(cfg, state, obs, action, aux, r, obs, jnp.zeros(N_ENVS))

    step_v = jax.jit(jax.vmap(step, in_axes=(0, 0, None)))
    for i in range(6):
        states, info = step_v(cfgs, states, jax.random.key(i))
    assert len(traces) == 1
    assert info["learning"].shape == (2,) and bool(info["learning"].all())
    k0 = jax.tree.leaves(states.actor)[0]
    assert k0.shape[0] == 2
    assert not np.allclose(k0[0], k0[1])
    assert int(states.step[0]) == 5 and int(states.buffer.size[0]) == 16

    # Learner 0 of the vmapped pair matches the same learner run alone.
    single = ddpg.init(cfg_a, jax.random.key(0), N_ENVS)
    step_1 = jax.jit(step)
    for i in range(6):
        single, _ = step_1(cfg_a, single, jax.random.key(i))
    for a, b in zip(jax.tree.leaves(single.actor), jax.tree.leaves(states.actor), strict=True):
        np.testing.assert_allclose(a, b[0], rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("td3", [False, True], ids=["ddpg", "td3"])
def test_no_learning_before_learning_starts(td3):
    """Parameters, noise and step stay put until size >= learning_starts (default: buffer full)."""
    config = _config(td3, learning_starts=10**9)
    state, info, init_state = _train(config)
    for name in ("actor", "actor_target", "critic", "critic_target", "actor_opt", "critic_opt"):
        for a, b in zip(
            jax.tree.leaves(getattr(init_state, name)), jax.tree.leaves(getattr(state, name)), strict=True
        ):
            np.testing.assert_array_equal(a, b)
    assert int(state.step) == 0 and not bool(info["learning"].any())
    assert float(state.noise_std) == pytest.approx(config.noise_std)
    assert int(state.buffer.size) == config.buffer_size

    # learning_starts = buffer_size = 256 = 32 steps of 8 envs: first learning step is index 31.
    config = _config(td3)
    state, info, _ = _train(config)
    learning = np.asarray(info["learning"])
    assert not learning[:31].any() and learning[31:].all()
    assert int(state.step) == 1500 - 31
    assert float(state.noise_std) == pytest.approx(
        config.noise_std * config.noise_decay ** (1500 - 31), rel=1e-3
    )


def test_act_bounds_and_explore_flag():
    config = _config(False)
    state = ddpg.init(config, jax.random.key(0), N_ENVS)
    obs = jax.random.normal(jax.random.key(1), (100, 1))
    a, aux = ddpg.act(config, state, obs, jax.random.key(2))
    assert a.shape == (100, 1) and bool(((a >= 0) & (a <= 1)).all())
    assert not np.allclose(a, aux["mean"])
    a_det, _ = jax.jit(ddpg.act)(config, state, obs, jax.random.key(2), False)
    np.testing.assert_array_equal(a_det, aux["mean"])
