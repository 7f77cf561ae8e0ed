"""The Table 2 sweep: every (algorithm, limb) group, FCMs and seeds vmapped, under one jit."""

from __future__ import annotations

from dataclasses import dataclass

import jax
import numpy as np

from .agents import ddpg, ngn
from .env import PostureEnv
from .feedback import ja_matrix, make_fcm, stack_fcms
from .limbs import load_limb
from .physics import make_backend
from .train import AgentSpec, Progress, make_train

ALGORITHMS = ("ngn", "ddpg", "td3")
FCMS = ("ml", "ja", "none")


@dataclass(frozen=True)
class Group:
    """One (limb, algorithm) group: its env, agent and the stacked FCM conditions."""

    limb: str
    algorithm: str
    env: PostureEnv
    agent: AgentSpec
    conditions: tuple[tuple[str, str], ...]  # (fcm, variant) per condition axis entry
    params: object


def make_agent(algorithm: str, env: PostureEnv, reward_dt: bool = False) -> AgentSpec:
    """The agent for ``algorithm`` ("ngn" | "ddpg" | "td3") sized for ``env``."""
    if algorithm == "ngn":
        return AgentSpec(ngn, ngn.NGNConfig(n_muscles=env.n_muscles, n_joints=env.n_joints, reward_dt=reward_dt))
    if algorithm in ("ddpg", "td3"):
        cfg = ddpg.DDPGConfig(obs_dim=env.obs_dim, n_muscles=env.n_muscles, td3=algorithm == "td3")
        return AgentSpec(ddpg, cfg)
    raise ValueError(f"unknown algorithm {algorithm!r}; known: {list(ALGORITHMS)}")


def build_groups(limbs, algorithms, fcms, ml_variants, backend="auto", envs_per_learner=1, muscles="paper",
                 ja_sign=1.0, reward_dt=False) -> list[Group]:
    """Environments, agents and stacked FCM params for every (limb, algorithm) pair."""
    groups = []
    for limb_name in limbs:
        limb = load_limb(limb_name, muscles)
        env = PostureEnv(limb, make_backend(limb, backend), n_envs=envs_per_learner)
        coef, _ = ja_matrix(limb_name, limb.muscles, limb.codes)
        conds, fcm_params = [], []
        for f in fcms:
            for v in ml_variants if f == "ml" else ("-",):
                conds.append((f, v))
                fcm_params.append(make_fcm(f, limb.n_muscles, limb.n_joints, ml_variant=v if f == "ml" else "printed",
                                           ja_coef=coef, ja_sign=ja_sign))
        params = jax.vmap(env.default_params)(stack_fcms(*fcm_params))
        for alg in algorithms:
            groups.append(Group(limb_name, alg, env, make_agent(alg, env, reward_dt), tuple(conds), params))
    return groups


def make_sweep(groups: list[Group], n_trials: int, n_seeds: int, progress: bool = True):
    """One jitted function ``sweep(key) -> {(limb, alg): (TrialLog, History)}`` over all groups."""
    fns = []
    for g in groups:
        prog = Progress(f"{g.limb}/{g.algorithm}", n_trials, n_seeds * len(g.conditions)) if progress else None
        train = make_train(g.env, g.agent, n_trials, progress=prog)
        over_seeds = jax.vmap(train, in_axes=(0, None))
        fns.append(jax.vmap(over_seeds, in_axes=(None, 0)))

    @jax.jit
    def sweep(key):
        out = {}
        for i, (g, fn) in enumerate(zip(groups, fns, strict=True)):
            keys = jax.random.split(jax.random.fold_in(key, i), n_seeds)
            _, logs, hist = fn(keys, g.params)
            out[f"{g.limb}/{g.algorithm}"] = (logs, hist)
        return out

    return sweep


def to_numpy(tree):
    """Device arrays -> NumPy, for writing results."""
    return jax.tree.map(np.asarray, tree)
