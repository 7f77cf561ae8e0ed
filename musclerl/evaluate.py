"""Evaluate a fixed learner (no learning, no exploration) from given initial postures.

Used for the train/evaluation split of issue 7 (a trained learner from fresh postures), for the
reflex-only diagnosis (zero weights), the set-point rule in :mod:`musclerl.setpoint` and the posture
simulations in :mod:`musclerl.sim`.
"""

from __future__ import annotations

from collections.abc import Callable

import jax
import jax.numpy as jnp
import numpy as np

from .env import EnvParams, PostureEnv
from .train import STABLE_DEG, STRICT_SECONDS, AgentSpec


def make_rollout(
    env: PostureEnv,
    agent: AgentSpec,
    seconds: float = 2.0,
    explore: bool = False,
    record: Callable | None = None,
    include_initial: bool = False,
) -> Callable:
    """``rollout(params, agent_state, paper_deg, key) -> (final EnvState, trace)`` for ``env.n_envs`` postures.

    ``paper_deg`` (E, J) initial postures in the paper's convention (degrees), started at rest. The
    learner acts with ``explore`` (default off) and does not learn. ``record(state)`` picks what is kept
    after every control step (default ``(angle (E, J) deg, u (E, M))``), stacked along a leading axis of
    S = seconds / control step entries, or S + 1 with ``include_initial`` (the t = 0 state first).
    """
    steps = int(round(seconds / env.control_dt))
    record = record or (lambda s: (s.angle, s.u))

    def rollout(params: EnvParams, agent_state, paper_deg, key):
        s0 = env.reset_to(params, paper_deg)

        def step(s, xs):
            k, noise = xs
            action, _ = agent.act(agent_state, s.obs, k, explore, noise=noise)
            s2 = env.step(params, s, action)
            return s2, record(s2)

        s, trace = jax.lax.scan(step, s0, agent.step_inputs(key, steps, env.n_envs, explore))
        if include_initial:
            trace = jax.tree.map(lambda f, x: jnp.concatenate([f[None], x], 0), record(s0), trace)
        return s, trace

    return rollout


def stabilized_counts(angle: np.ndarray, target: np.ndarray, control_dt: float) -> dict[str, np.ndarray]:
    """Joint motions within ±5° of ``target`` at the end (``final``) and over the last 0.2 s (``strict``).

    ``angle`` (..., S, E, J) degrees; ``target`` (J,) degrees. Returns counts (..., E) and
    ``per_joint`` (..., E, J) booleans (final).
    """
    within = np.abs(np.asarray(target) - np.asarray(angle)) <= STABLE_DEG
    n_strict = max(1, int(round(STRICT_SECONDS / control_dt)))
    final = within[..., -1, :, :]
    strict = np.all(within[..., -n_strict:, :, :], axis=-3)
    return {"final": final.sum(-1), "strict": strict.sum(-1), "per_joint": final}


def eval_postures(env: PostureEnv, params: EnvParams, seed: int, n: int) -> jnp.ndarray:
    """``n`` initial postures (n, J) drawn uniformly in the sampled ranges from evaluation seed ``seed``.

    Evaluation seeds are folded with a tag so they never coincide with the training sweep's keys.
    """
    key = jax.random.fold_in(jax.random.PRNGKey(seed), 0x5EED_E7A1 % (2**31))
    return jax.random.uniform(key, (n, env.n_joints), minval=params.sample_lo, maxval=params.sample_hi)
