"""The trainer: ``make_train(...) -> train(keys, env_params)``, the whole run inside one jit.

Trials are a ``lax.scan``; the 2-s control loop inside a trial is a ``lax.scan``; learners (seeds) and
conditions (FCMs) are ``vmap`` axes. The learner is updated online at every control step (NGN) or
from its replay buffer (DDPG/TD3). Per-trial logs come back as arrays; full time histories are kept
only for the trials listed in ``history_trials`` (1-based, as the paper counts them).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import jax
import jax.numpy as jnp
from flax import struct

from .env import EnvParams, PostureEnv

HISTORY_TRIALS = (1, 2, 3, 20, 300)
STABLE_DEG = 5.0
STRICT_SECONDS = 0.2


@struct.dataclass
class TrialLog:
    """Per-trial results, leading axis = trial. Angles in degrees (paper convention)."""

    final_angle: jax.Array  # (T, E, J)
    stabilized: jax.Array  # (T, E) joint motions within ±5° at 2 s
    stabilized_strict: jax.Array  # (T, E) within ±5° over the last 0.2 s
    ret: jax.Array  # (T, E) undiscounted return
    nan_resets: jax.Array  # (T, E)


@struct.dataclass
class History:
    """Time histories of the logged trials: angle (H, S, E, J) degrees, excitation u (H, S, E, M)."""

    angle: jax.Array
    u: jax.Array


@dataclass(frozen=True)
class AgentSpec:
    """An algorithm module (``init``/``act``/``update``) with its static configuration."""

    module: ModuleType
    config: Any

    def init(self, key, n_envs):
        return self.module.init(self.config, key, n_envs)

    def act(self, state, obs, key, explore=True):
        return self.module.act(self.config, state, obs, key, explore)

    def update(self, state, obs, action, aux, reward, next_obs, done):
        return self.module.update(self.config, state, obs, action, aux, reward, next_obs, done)


def make_train(
    env: PostureEnv,
    agent: AgentSpec,
    n_trials: int,
    history_trials: Sequence[int] = HISTORY_TRIALS,
    progress: Callable[[Any], None] | None = None,
):
    """Build ``train(key, params) -> (agent_state, TrialLog, History)`` for one learner.

    ``key`` is one PRNG key, ``params`` one ``EnvParams``; vmap the result over seeds and conditions.
    ``progress(trial_index)`` (host function) is called after every trial from inside the graph.
    """
    hist_idx = jnp.asarray([t - 1 for t in history_trials if t <= n_trials] or [0], jnp.int32)
    n_hist = int(hist_idx.shape[0])
    steps = env.trial_steps
    strict_steps = max(1, int(round(STRICT_SECONDS / env.control_dt)))

    def run_trial(params: EnvParams, agent_state, key):
        k_reset, k_steps = jax.random.split(key)
        s0 = env.reset(params, k_reset)

        def control_step(carry, k):
            s, a_state, ret = carry
            action, aux = agent.act(a_state, s.obs, k)
            s2 = env.step(params, s, action)
            a_state, _ = agent.update(a_state, s.obs, action, aux, s2.reward, s2.obs, s2.done)
            return (s2, a_state, ret + s2.reward), (s2.angle, s2.u)

        carry0 = (s0, agent_state, jnp.zeros(env.n_envs))
        (s, agent_state, ret), (angle, u) = jax.lax.scan(control_step, carry0, jax.random.split(k_steps, steps))
        within = jnp.abs(params.target - angle) <= STABLE_DEG  # (S, E, J)
        log = TrialLog(
            final_angle=s.angle,
            stabilized=jnp.sum(within[-1], axis=-1),
            stabilized_strict=jnp.sum(jnp.all(within[-strict_steps:], axis=0), axis=-1),
            ret=ret,
            nan_resets=s.nan_resets,
        )
        return agent_state, log, angle, u

    def train(key: jax.Array, params: EnvParams):
        k_init, k_trials = jax.random.split(key)
        agent_state = agent.init(k_init, env.n_envs)
        hist0 = History(
            angle=jnp.zeros((n_hist, steps, env.n_envs, env.n_joints)),
            u=jnp.zeros((n_hist, steps, env.n_envs, env.n_muscles)),
        )

        def trial(carry, inp):
            agent_state, hist = carry
            t, k = inp
            agent_state, log, angle, u = run_trial(params, agent_state, k)
            hit = hist_idx == t
            slot = jnp.argmax(hit)
            keep = jnp.any(hit)
            hist = History(
                angle=hist.angle.at[slot].set(jnp.where(keep, angle, hist.angle[slot])),
                u=hist.u.at[slot].set(jnp.where(keep, u, hist.u[slot])),
            )
            if progress is not None:
                jax.debug.callback(progress, t)
            return (agent_state, hist), log

        trials = (jnp.arange(n_trials, dtype=jnp.int32), jax.random.split(k_trials, n_trials))
        (agent_state, hist), logs = jax.lax.scan(trial, (agent_state, hist0), trials)
        return agent_state, logs, hist

    return train


class Progress:
    """Host-side progress printer: trials done for a named group, elapsed time and ETA.

    Called once per trial per vmapped learner; prints at most every ``every`` seconds.
    """

    def __init__(self, name: str, n_trials: int, n_learners: int, every: float = 5.0, printer=print):
        self.name, self.n_trials, self.n_learners, self.every = name, n_trials, n_learners, every
        self.calls, self.start, self.last, self.printer = 0, None, 0.0, printer

    def __call__(self, t) -> None:
        now = time.monotonic()
        if self.start is None:
            self.start = now
        self.calls += 1
        done = self.calls / self.n_learners
        if now - self.last >= self.every or done >= self.n_trials:
            self.last = now
            elapsed = now - self.start
            eta = elapsed / max(done, 1e-9) * (self.n_trials - done)
            self.printer(
                f"[{self.name}] trial {int(done)}/{self.n_trials}  elapsed {elapsed:6.1f}s  eta {max(eta, 0):6.1f}s",
                flush=True,
            )
