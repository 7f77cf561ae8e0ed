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
    train = make_train(env, agent, n_trials=3, history_trials=(1, 3))

    def counted(key, p):
        traces.append(1)
        return train(key, p)

    run = jax.jit(jax.vmap(jax.vmap(counted, in_axes=(0, None)), in_axes=(None, 0)))
    keys = jax.random.split(jax.random.PRNGKey(0), 2)
    _, logs, hist = run(keys, params)
    _, logs2, hist2 = run(keys, params)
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
