"""MJX physics (``impl="jax"``, runs anywhere JAX does, differentiable) and MJX-Warp (NVIDIA GPUs)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import mujoco

from .base import CONTROL_DT, PhysState, n_substeps_for


class MJXBackend:
    """Batched MJX physics: ``vmap`` over environments of ``n_substeps`` ``mjx.step`` calls.

    The model's options (timestep, integrator, disable flags) are fixed before ``put_model``, as
    MJX ignores later changes. Musculotendon lengths are recomputed at the new state
    (kinematics -> com_pos -> tendon -> transmission) so they match the native backend.
    """

    def __init__(self, model: mujoco.MjModel, control_dt: float = CONTROL_DT, impl: str = "jax"):
        from mujoco import mjx

        self._mjx = mjx
        self.name = "mjx" if impl == "jax" else impl
        self.impl = impl
        self.model = model
        self.n_substeps = n_substeps_for(model.opt.timestep, control_dt)
        self.mx = mjx.put_model(model, impl=impl)
        # MJX-Warp's make_data takes only the host MjModel (it sizes Warp's buffers from it).
        self._d0 = mjx.make_data(model if impl == "warp" else self.mx, impl=impl)
        if impl == "warp":
            # MJX-Warp has no ``transmission``: a muscle's length is its tendon's length times its gear.
            if not all(t == mujoco.mjtTrn.mjTRN_TENDON for t in model.actuator_trntype):
                raise ValueError("the warp backend needs every actuator to act through a tendon")
            self._trn_tendon = jnp.asarray(model.actuator_trnid[:, 0])
            self._trn_gear = jnp.asarray(model.actuator_gear[:, 0], jnp.float32)

    def _lengths(self, d):
        mjx = self._mjx
        d = mjx.kinematics(self.mx, d)
        d = mjx.com_pos(self.mx, d)
        d = mjx.tendon(self.mx, d)
        if self.impl == "warp":
            return d.ten_length[..., self._trn_tendon] * self._trn_gear
        d = mjx.transmission(self.mx, d)
        return d.actuator_length

    def _one(self, qpos, qvel, act, time, ctrl):
        d = self._d0.replace(qpos=qpos, qvel=qvel, act=act, time=time, ctrl=ctrl)
        d = jax.lax.fori_loop(0, self.n_substeps, lambda _, x: self._mjx.step(self.mx, x), d)
        return d.qpos, d.qvel, d.act, self._lengths(d), d.time

    def init(self, qpos: jax.Array) -> PhysState:
        """Rest state at ``qpos`` (B, nq) radians, zero velocity and activation; lengths computed."""
        qpos = jnp.asarray(qpos, jnp.float32)
        b = qpos.shape[:-1]
        qvel = jnp.zeros(b + (self.model.nv,), jnp.float32)
        act = jnp.zeros(b + (self.model.na,), jnp.float32)
        flat = qpos.reshape(-1, self.model.nq)
        length = jax.vmap(lambda q: self._lengths(self._d0.replace(qpos=q)))(flat).reshape(b + (self.model.nu,))
        return PhysState(qpos=qpos, qvel=qvel, act=act, length=length, time=jnp.zeros(b, jnp.float32))

    def step(self, state: PhysState, ctrl: jax.Array) -> PhysState:
        """One control step: ``n_substeps`` MJX steps with excitation ``ctrl`` (B, M) held."""
        q, v, a, length, t = jax.vmap(self._one)(state.qpos, state.qvel, state.act, state.time, ctrl)
        return PhysState(qpos=q, qvel=v, act=a, length=length, time=t)
