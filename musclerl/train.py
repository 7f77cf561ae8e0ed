"""The trainer: ``make_train(...) -> TrainFns(init, run)``; a run (or a checkpoint-sized chunk) is one jit.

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
import numpy as np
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

    @property
    def has_features(self) -> bool:
        """Whether the module computes per-state features that ``act`` and ``update`` can be handed."""
        return hasattr(self.module, "features")

    def features(self, obs):
        """The module's ``features(config, obs)``; call only where :attr:`has_features`."""
        return self.module.features(self.config, obs)

    def act(self, state, obs, key, explore=True, noise=None, features=None):
        kw = {} if noise is None else {"noise": noise}
        if features is not None:
            kw["features"] = features
        return self.module.act(self.config, state, obs, key, explore, **kw)

    def step_inputs(self, key, steps: int, n_envs: int, explore=True):
        """Scan inputs for ``steps`` control steps: ``(keys (S,), noise (S, E, M) or None)``.

        ``noise`` is the module's ``draw_noise`` for every step key, drawn at once before the step loop (the
        same numbers ``act`` would draw from each key); None for a module without ``draw_noise`` and when
        ``explore`` is the Python value False (nothing to draw).
        """
        keys = jax.random.split(key, steps)
        draw = getattr(self.module, "draw_noise", None) if explore is not False else None
        noise = None if draw is None else jax.vmap(lambda k: draw(self.config, k, n_envs))(keys)
        return keys, noise

    def update(self, state, obs, action, aux, reward, next_obs, done, next_features=None):
        kw = {} if next_features is None else {"next_features": next_features}
        return self.module.update(self.config, state, obs, action, aux, reward, next_obs, done, **kw)


@struct.dataclass
class Carry:
    """What a run carries from trial to trial: the learner and the kept time histories."""

    agent: Any
    hist: History


@dataclass(frozen=True)
class TrainFns:
    """``init(key, params) -> Carry`` and ``run(carry, key, params, t0, n) -> (Carry, TrialLog)``.

    ``run`` executes trials ``t0 .. t0+n-1`` (0-based; ``n`` static). Trial ``t`` draws its randomness
    from ``fold_in(key, t)``, so a run split into chunks (checkpoints, resume) gives exactly the
    same results as one uninterrupted run.
    """

    init: Callable
    run: Callable

    def train(self, key, params, n_trials: int):
        """The whole run in one call: ``(Carry, TrialLog)``."""
        return self.run(self.init(key, params), key, params, 0, n_trials)


def make_train(
    env: PostureEnv,
    agent: AgentSpec,
    n_trials: int,
    history_trials: Sequence[int] = HISTORY_TRIALS,
    progress: Callable[[Any], None] | None = None,
) -> TrainFns:
    """Build the training functions for one learner (vmap them over seeds and conditions).

    ``progress(trial_index)`` (a host function) is called after every trial from inside the graph;
    under ``vmap`` it receives the batch of indices.
    """
    hist_idx = jnp.asarray([t - 1 for t in history_trials if t <= n_trials] or [0], jnp.int32)
    n_hist = int(hist_idx.shape[0])
    steps = env.trial_steps
    strict_steps = max(1, int(round(STRICT_SECONDS / env.control_dt)))

    def run_trial(params: EnvParams, agent_state, key):
        k_reset, k_steps = jax.random.split(key)
        s0 = env.reset(params, k_reset)

        # The features of s (NGN: the bases b(s)) are computed once, as those of s' one step before, and carried:
        # the numbers act and update would compute, without XLA recomputing them inside the update's loops (issue 8).
        feats = agent.features if agent.has_features else (lambda obs: None)

        def control_step(carry, xs):
            s, a_state, ret, f = carry
            k, noise = xs
            action, aux = agent.act(a_state, s.obs, k, noise=noise, features=f)
            s2 = env.step(params, s, action)
            f2 = feats(s2.obs)
            a_state, _ = agent.update(a_state, s.obs, action, aux, s2.reward, s2.obs, s2.done, next_features=f2)
            return (s2, a_state, ret + s2.reward, f2), (s2.angle, s2.u)

        carry0 = (s0, agent_state, jnp.zeros(env.n_envs), feats(s0.obs))
        xs = agent.step_inputs(k_steps, steps, env.n_envs)
        (s, agent_state, ret, _), (angle, u) = jax.lax.scan(control_step, carry0, xs)
        within = jnp.abs(params.target - angle) <= STABLE_DEG  # (S, E, J)
        log = TrialLog(
            final_angle=s.angle,
            stabilized=jnp.sum(within[-1], axis=-1),
            stabilized_strict=jnp.sum(jnp.all(within[-strict_steps:], axis=0), axis=-1),
            ret=ret,
            nan_resets=s.nan_resets,
        )
        return agent_state, log, angle, u

    def init(key: jax.Array, params: EnvParams) -> Carry:
        del params
        return Carry(
            agent=agent.init(jax.random.fold_in(key, 2**31 - 1), env.n_envs),  # disjoint from trial keys
            hist=History(
                angle=jnp.zeros((n_hist, steps, env.n_envs, env.n_joints)),
                u=jnp.zeros((n_hist, steps, env.n_envs, env.n_muscles)),
            ),
        )

    def run(carry: Carry, key: jax.Array, params: EnvParams, t0, n: int):
        def trial(c: Carry, t):
            agent_state, log, angle, u = run_trial(params, c.agent, jax.random.fold_in(key, t))
            hit = hist_idx == t
            slot, keep = jnp.argmax(hit), jnp.any(hit)
            hist = History(
                angle=c.hist.angle.at[slot].set(jnp.where(keep, angle, c.hist.angle[slot])),
                u=c.hist.u.at[slot].set(jnp.where(keep, u, c.hist.u[slot])),
            )
            if progress is not None:
                jax.debug.callback(progress, t)
            return Carry(agent=agent_state, hist=hist), log

        return jax.lax.scan(trial, carry, t0 + jnp.arange(n, dtype=jnp.int32))

    return TrainFns(init=init, run=run)


class Progress:
    """Host-side progress printer: trials done for a named group, elapsed time and ETA.

    Called after each trial with the trial index (or, under vmap, the batch of indices); prints at
    most every ``every`` seconds, and when the last trial is done.
    """

    def __init__(self, name: str, n_trials: int, every: float = 5.0, printer=print):
        self.name, self.n_trials, self.every = name, n_trials, every
        self.start, self.first, self.last, self.printer = None, 0, 0.0, printer

    def __call__(self, t) -> None:
        now = time.monotonic()
        done = int(np.max(np.asarray(t))) + 1
        if self.start is None:
            self.start, self.first = now, done - 1
        if now - self.last >= self.every or done >= self.n_trials:
            self.last = now
            elapsed = now - self.start
            eta = elapsed / max(done - self.first, 1e-9) * (self.n_trials - done)
            self.printer(
                f"[{self.name}] trial {int(done)}/{self.n_trials}  elapsed {elapsed:6.1f}s  eta {max(eta, 0):6.1f}s",
                flush=True,
            )
