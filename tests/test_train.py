"""The trainer on a tiny run: traced once, deterministic, seeds differ, logs shaped as documented."""

import jax
import numpy as np
import pytest

from musclerl.agents import ddpg, ngn
from musclerl.env import PostureEnv
from musclerl.feedback import make_fcm, stack_fcms
from musclerl.limbs import load_limb
from musclerl.physics import make_backend
from musclerl.train import AgentSpec, make_train


@pytest.fixture(scope="module")
def setup():
    lb = load_limb("right_arm", "paper")
    env = PostureEnv(lb, make_backend(lb, "native"), n_envs=2, trial_seconds=0.1)
    fcms = stack_fcms(*[make_fcm(k, lb.n_muscles, 5, ml_variant="reflex") for k in ("ml", "none")])
    return env, jax.vmap(env.default_params)(fcms)


@pytest.mark.parametrize("algorithm", ["ngn", "td3"])
def test_tiny_sweep(setup, algorithm):
    env, params = setup
    if algorithm == "ngn":
        agent = AgentSpec(ngn, ngn.NGNConfig(n_muscles=env.n_muscles))
    else:
        agent = AgentSpec(ddpg, ddpg.DDPGConfig(obs_dim=env.obs_dim, n_muscles=env.n_muscles, td3=True,
                                                buffer_size=16, batch_size=8))
    traces = []
    fns = make_train(env, agent, n_trials=3, history_trials=(1, 3))

    def counted(key, p):
        traces.append(1)
        carry, logs = fns.train(key, p, 3)
        return logs, carry.hist

    run = jax.jit(jax.vmap(jax.vmap(counted, in_axes=(0, None)), in_axes=(None, 0)))
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    logs, hist = run(keys, params)
    logs2, _ = run(keys, params)
    assert len(traces) == 1
    np.testing.assert_array_equal(np.asarray(logs.final_angle), np.asarray(logs2.final_angle))
    assert logs.stabilized.shape == (2, 2, 3, 2)  # (condition, seed, trial, env)
    assert hist.angle.shape == (2, 2, 2, env.trial_steps, 2, 5)
    # different seeds start from different postures
    first = np.asarray(hist.angle[0, :, 0, 0])
    assert not np.allclose(first[0], first[1])
    assert np.isfinite(np.asarray(logs.ret)).all()
    assert (np.asarray(logs.stabilized) <= 5).all()
    assert (np.asarray(logs.stabilized_strict) <= np.asarray(logs.stabilized)).all()


def test_chunks_equal_one_run(setup):
    """Trials 0-1 then 2-3 from the carried state equal trials 0-3 in one call (what resume relies on)."""
    env, params = setup
    fns = make_train(env, AgentSpec(ngn, ngn.NGNConfig(n_muscles=env.n_muscles)), n_trials=4)
    p = jax.tree.map(lambda x: x[0], params)
    key = jax.random.PRNGKey(3)
    _, whole = jax.jit(lambda k: fns.train(k, p, 4))(key)
    run2 = jax.jit(lambda c, t0: fns.run(c, key, p, t0, 2))
    c, first = run2(fns.init(key, p), 0)
    _, second = run2(c, 2)
    got = np.concatenate([np.asarray(first.final_angle), np.asarray(second.final_angle)])
    np.testing.assert_array_equal(got, np.asarray(whole.final_angle))
