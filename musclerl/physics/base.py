"""The physics-backend interface shared by the MJX, native (MuJoCo C) and Warp backends."""

from __future__ import annotations

from typing import Any, Protocol

import jax
import jax.numpy as jnp
from flax import struct

CONTROL_DT = 0.01  # s, the paper's control period
BLOWUP = 1e10  # MuJoCo's own divergence threshold (mjMAXVAL)


@struct.dataclass
class PhysState:
    """Batched physics state. Shapes: (B, nq), (B, nv), (B, M), (B, M), (B,).

    ``qpos``/``qvel`` in the model's units (rad, rad/s for the hinge joints), ``act`` the muscle
    activations in [0, 1], ``length`` the musculotendon lengths (m) *at this state*, ``time`` (s).
    ``data`` holds backend-specific extras (the warm ``mjx.Data`` for MJX), or None.
    """

    qpos: jax.Array
    qvel: jax.Array
    act: jax.Array
    length: jax.Array
    time: jax.Array
    data: Any = None


class Backend(Protocol):
    """A batched, jit-traceable physics backend for one limb.

    ``init(qpos)`` starts every environment at rest with zero activation from ``qpos`` (B, nq);
    ``step(state, ctrl)`` advances one control step (``n_substeps`` physics steps of
    ``model.opt.timestep``) holding the muscle excitations ``ctrl`` (B, M) in [0, 1] constant.
    """

    name: str
    n_substeps: int

    def init(self, qpos: jax.Array) -> PhysState: ...

    def step(self, state: PhysState, ctrl: jax.Array) -> PhysState: ...


def n_substeps_for(timestep: float, control_dt: float = CONTROL_DT) -> int:
    """Physics substeps per control step; the timestep must divide the control period."""
    n = round(control_dt / timestep)
    if n < 1 or abs(n * timestep - control_dt) > 1e-9:
        raise ValueError(f"physics timestep {timestep} s does not divide the control period {control_dt} s")
    return n


def diverged(state: PhysState) -> jax.Array:
    """Per-environment divergence flag (B,): NaN, inf or |x| > 1e10 in qpos, qvel or act (MuJoCo's rule)."""

    def bad(x):
        return jnp.any(~jnp.isfinite(x) | (jnp.abs(x) > BLOWUP), axis=-1)

    return bad(state.qpos) | bad(state.qvel) | bad(state.act)
