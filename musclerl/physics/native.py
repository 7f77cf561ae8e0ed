"""MuJoCo C physics called from inside the jitted graph.

``jax.pure_callback`` with ``vmap_method="expand_dims"`` hands the whole batch to one host call,
which runs ``mujoco.rollout`` over the batch on a persistent thread pool. The callback rolls out
``n_substeps + 1`` steps and keeps the state after ``n_substeps``: the extra step's sensors give the
musculotendon lengths *at the new state* (MuJoCo records sensors before integrating).

MuJoCo C resets a diverging simulation by itself (``mj_checkPos/Vel/Acc``); the backend reports such
an environment as NaN so that the environment layer detects, counts and resets it like any other.
"""

from __future__ import annotations

import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import rollout

from .base import CONTROL_DT, PhysState, n_substeps_for

_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


def _check_length_sensors(model: mujoco.MjModel) -> mujoco.MjModel:
    """``model`` must carry exactly one ``actuatorpos`` sensor per actuator (limbs add them)."""
    ok = model.nsensor == model.nu and all(
        model.sensor_type[i] == mujoco.mjtSensor.mjSENS_ACTUATORPOS and model.sensor_objid[i] == i
        for i in range(model.nu)
    )
    if not ok:
        raise ValueError("the native backend needs a model with one actuatorpos sensor per actuator, in order")
    return model


class NativeBackend:
    """MuJoCo C (``mujoco.rollout``) behind ``jax.pure_callback``; float64 on the host, float32 out."""

    name = "native"

    def __init__(self, model: mujoco.MjModel, control_dt: float = CONTROL_DT, nthread: int | None = None):
        self.model = _check_length_sensors(model)
        self.n_substeps = n_substeps_for(model.opt.timestep, control_dt)
        self.nthread = nthread or max(1, min(os.cpu_count() or 1, 8))
        self._roll = None
        self._datas = None
        m = self.model
        self._nstate = mujoco.mj_stateSize(m, _STATE)
        d = mujoco.MjData(m)
        probe = np.zeros(self._nstate)
        d.time, d.qpos[:], d.qvel[:], d.act[:] = 1.0, 2.0, 3.0, 4.0
        mujoco.mj_getState(m, d, probe, _STATE)
        self._i_time = int(np.nonzero(probe == 1.0)[0][0])
        self._i_qpos = np.nonzero(probe == 2.0)[0]
        self._i_qvel = np.nonzero(probe == 3.0)[0]
        self._i_act = np.nonzero(probe == 4.0)[0]
        self._template = np.zeros(self._nstate)
        mujoco.mj_getState(m, mujoco.MjData(m), self._template, _STATE)

    def _pool(self):
        if self._roll is None:
            self._roll = rollout.Rollout(nthread=self.nthread)
            self._datas = [mujoco.MjData(self.model) for _ in range(self.nthread)]
        return self._roll

    def _host_step(self, qpos, qvel, act, time, ctrl, nstep):
        # Under vmap (expand_dims) unbatched arguments arrive with size-1 axes: broadcast them.
        lead = np.broadcast_shapes(qpos.shape[:-1], qvel.shape[:-1], act.shape[:-1], time.shape, ctrl.shape[:-1])
        qpos, qvel, act, ctrl = (np.broadcast_to(x, lead + x.shape[-1:]) for x in (qpos, qvel, act, ctrl))
        time = np.broadcast_to(time, lead)
        b = int(np.prod(lead)) if lead else 1
        x0 = np.tile(self._template, (b, 1))
        x0[:, self._i_time] = np.asarray(time, np.float64).reshape(b)
        x0[:, self._i_qpos] = np.asarray(qpos, np.float64).reshape(b, -1)
        x0[:, self._i_qvel] = np.asarray(qvel, np.float64).reshape(b, -1)
        x0[:, self._i_act] = np.asarray(act, np.float64).reshape(b, -1)
        u = np.asarray(ctrl, np.float64).reshape(b, 1, -1)
        u = np.broadcast_to(u, (b, nstep, u.shape[-1]))
        state, sens = self._pool().rollout(self.model, self._datas, x0, u, nstep=nstep)
        # state[k] is the state after k+1 steps; sens[k] was recorded before step k+1 integrated.
        if nstep > 1:
            last, length = state[:, nstep - 2], sens[:, nstep - 1]
            expect = x0[:, self._i_time] + (nstep - 1) * self.model.opt.timestep
        else:
            last, length = x0, sens[:, 0]
            expect = x0[:, self._i_time]
        reset = np.abs(last[:, self._i_time] - expect) > 0.5 * self.model.opt.timestep
        out_q = last[:, self._i_qpos]
        out_q[reset] = np.nan
        f32 = np.float32
        return (
            out_q.reshape(*lead, -1).astype(f32),
            last[:, self._i_qvel].reshape(*lead, -1).astype(f32),
            last[:, self._i_act].reshape(*lead, -1).astype(f32),
            length.reshape(*lead, -1).astype(f32),
            last[:, self._i_time].reshape(lead).astype(f32),
        )

    def _call(self, qpos, qvel, act, time, ctrl, nstep):
        shapes = (
            jax.ShapeDtypeStruct(qpos.shape, jnp.float32),
            jax.ShapeDtypeStruct(qvel.shape, jnp.float32),
            jax.ShapeDtypeStruct(act.shape, jnp.float32),
            jax.ShapeDtypeStruct(act.shape, jnp.float32),
            jax.ShapeDtypeStruct(time.shape, jnp.float32),
        )
        return jax.pure_callback(
            lambda *a: self._host_step(*a, nstep=nstep), shapes, qpos, qvel, act, time, ctrl,
            vmap_method="expand_dims",
        )

    def init(self, qpos: jax.Array) -> PhysState:
        """Rest state at ``qpos`` (B, nq) radians with zero velocity and activation; lengths computed."""
        qpos = jnp.asarray(qpos, jnp.float32)
        b = qpos.shape[:-1]
        qvel = jnp.zeros(b + (self.model.nv,), jnp.float32)
        act = jnp.zeros(b + (self.model.na,), jnp.float32)
        time = jnp.zeros(b, jnp.float32)
        # One step of a zero-length rollout is not possible: a single step from the state, whose
        # sensors (recorded before integrating) are the lengths at ``qpos``.
        _, _, _, length, _ = self._call(qpos, qvel, act, time, jnp.zeros(act.shape, jnp.float32), nstep=1)
        return PhysState(qpos=qpos, qvel=qvel, act=act, length=length, time=time)

    def step(self, state: PhysState, ctrl: jax.Array) -> PhysState:
        """One control step: ``n_substeps`` MuJoCo steps with excitation ``ctrl`` (B, M) held."""
        q, v, a, length, t = self._call(
            state.qpos, state.qvel, state.act, state.time, jnp.asarray(ctrl, jnp.float32), nstep=self.n_substeps + 1
        )
        return PhysState(qpos=q, qvel=v, act=a, length=length, time=t)
