"""MuJoCo C physics called from inside the jitted graph.

``jax.pure_callback`` with ``vmap_method="expand_dims"`` hands the whole batch to one host call. The
host keeps one float64 ``MjData`` per environment and steps them on a thread pool (MuJoCo releases
the GIL). Each control step is pipelined so that it costs exactly ``n_substeps`` physics steps:

    [step2 ; (step1 ; step2) x (n-1)] ; round state to float32 ; step1 -> lengths at the new state

``mj_step1`` (positions, velocities, tendons, sensors) computed at the end of one call is reused by
the first ``mj_step2`` of the next call whenever the incoming state equals the state returned last
time (bit for bit in float32); otherwise the data is set from the input and ``mj_step1`` recomputed.
Because the returned state is rounded to float32 *before* that ``mj_step1``, both paths give identical
results, so outputs never depend on the cache. The solver warm start is zeroed at the start of every
control step for the same reason.

MuJoCo C resets a diverging simulation by itself (``mj_checkPos/Vel/Acc``); the backend detects that by
its clock (and non-finite or > 1e10 inputs by MuJoCo's own rule) and returns NaN, so the environment
layer counts and resets it like any other divergence.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from .base import BLOWUP, CONTROL_DT, PhysState, n_substeps_for

F32 = np.float32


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
    """MuJoCo C behind ``jax.pure_callback``: float64 on the host, float32 in the graph."""

    name = "native"

    def __init__(self, model: mujoco.MjModel, control_dt: float = CONTROL_DT, nthread: int | None = None):
        self.model = _check_length_sensors(model)
        self.n_substeps = n_substeps_for(model.opt.timestep, control_dt)
        self.nthread = nthread or max(1, min(os.cpu_count() or 1, 8))
        self._datas: list[mujoco.MjData] = []
        self._views: list[tuple] = []  # cached (qpos, qvel, act, ctrl, qacc_warmstart, sensordata) views
        self._seen: list[np.ndarray] | None = None  # float32 (qpos, qvel, act, time) returned last, per env
        self._valid = np.zeros(0, bool)  # the data's mj_step1 results belong to _seen
        self._pool: ThreadPoolExecutor | None = None
        self._lock = threading.Lock()

    # ---- host side -------------------------------------------------------------------------------
    def _grow(self, b: int) -> None:
        m = self.model
        while len(self._datas) < b:
            d = mujoco.MjData(m)
            self._datas.append(d)
            self._views.append((d.qpos, d.qvel, d.act, d.ctrl, d.qacc_warmstart, d.sensordata))
        if self._seen is None or self._seen[0].shape[0] < b:
            self._seen = [np.zeros((b, m.nq), F32), np.zeros((b, m.nv), F32), np.zeros((b, m.na), F32),
                          np.zeros((b,), F32)]
            self._valid = np.zeros(b, bool)

    def _run_chunk(self, idx, q, v, a, t, u, hit, out, advance: bool) -> None:
        m, nsub = self.model, self.n_substeps
        step1, step2 = mujoco.mj_step1, mujoco.mj_step2
        oq, ov, oa, ol, ot = out
        for i in idx:
            d = self._datas[i]
            dq, dv, da, dc, dw, ds = self._views[i]
            if not hit[i]:
                dq[:], dv[:], da[:], d.time = q[i], v[i], a[i], float(t[i])
                if advance:
                    step1(m, d)
            if advance:
                dw[:] = 0.0
                dc[:] = u[i]
                step2(m, d)
                for _ in range(nsub - 1):
                    step1(m, d)
                    step2(m, d)
            oq[i], ov[i], oa[i], ot[i] = dq, dv, da, d.time
            dq[:], dv[:], da[:], d.time = oq[i], ov[i], oa[i], float(ot[i])  # round the state to float32
            step1(m, d)
            ol[i] = ds

    def _host(self, qpos, qvel, act, time, ctrl, advance: bool):
        # Under vmap (expand_dims) unbatched arguments arrive with size-1 axes: broadcast them.
        lead = np.broadcast_shapes(qpos.shape[:-1], qvel.shape[:-1], act.shape[:-1], time.shape, ctrl.shape[:-1])
        flat = [np.broadcast_to(x, lead + x.shape[-1:]).reshape(-1, x.shape[-1]) for x in (qpos, qvel, act, ctrl)]
        q, v, a, u = flat
        t = np.broadcast_to(time, lead).reshape(-1)
        b = t.shape[0]
        m = self.model
        out = [np.empty((b, m.nq), F32), np.empty((b, m.nv), F32), np.empty((b, m.na), F32),
               np.empty((b, m.nu), F32), np.empty((b,), F32)]
        # MuJoCo's own rule (mj_checkPos/Vel): non-finite or > 1e10 inputs are divergences.
        bad_in = ~(np.all(np.isfinite(q) & (np.abs(q) <= BLOWUP), 1) & np.all(np.isfinite(v) & (np.abs(v) <= BLOWUP), 1)
                   & np.all(np.isfinite(a), 1))
        with self._lock:
            self._grow(b)
            sq, sv, sa, st = (x[:b] for x in self._seen)
            hit = self._valid[:b] & np.all(sq == q, 1) & np.all(sv == v, 1) & np.all(sa == a, 1) & (st == t)
            hit &= advance
            todo = np.nonzero(~bad_in)[0]
            n = min(self.nthread, len(todo))
            if n <= 1:
                self._run_chunk(todo, q, v, a, t, u, hit, out, advance)
            else:
                if self._pool is None:
                    self._pool = ThreadPoolExecutor(self.nthread, thread_name_prefix="musclerl-mujoco")
                futures = [self._pool.submit(self._run_chunk, c, q, v, a, t, u, hit, out, advance)
                           for c in np.array_split(todo, n)]
                for f in futures:
                    f.result()
            # MuJoCo resets a diverging simulation to the model's defaults and time 0: catch it by the clock.
            expect = t + (self.n_substeps * m.opt.timestep if advance else 0.0)
            reset = bad_in | (np.abs(out[4].astype(np.float64) - expect) > 0.5 * m.opt.timestep)
            for x in out[:4]:
                x[reset] = np.nan
            out[4][reset] = np.nan
            self._valid[:b] = ~reset
            for s_, o in zip(self._seen, out[:3] + out[4:], strict=True):
                s_[:b] = o
        return tuple(o.reshape(lead + o.shape[1:]) for o in out)

    # ---- graph side ------------------------------------------------------------------------------
    def _call(self, qpos, qvel, act, time, ctrl, advance: bool):
        shapes = (
            jax.ShapeDtypeStruct(qpos.shape, jnp.float32),
            jax.ShapeDtypeStruct(qvel.shape, jnp.float32),
            jax.ShapeDtypeStruct(act.shape, jnp.float32),
            jax.ShapeDtypeStruct(act.shape[:-1] + (self.model.nu,), jnp.float32),
            jax.ShapeDtypeStruct(time.shape, jnp.float32),
        )
        return jax.pure_callback(
            lambda *x: self._host(*x, advance=advance), shapes, qpos, qvel, act, time, ctrl,
            vmap_method="expand_dims",
        )

    def init(self, qpos: jax.Array) -> PhysState:
        """Rest state at ``qpos`` (B, nq) radians with zero velocity and activation; lengths computed."""
        qpos = jnp.asarray(qpos, jnp.float32)
        b = qpos.shape[:-1]
        qvel = jnp.zeros(b + (self.model.nv,), jnp.float32)
        act = jnp.zeros(b + (self.model.na,), jnp.float32)
        time = jnp.zeros(b, jnp.float32)
        ctrl = jnp.zeros(b + (self.model.nu,), jnp.float32)
        q, v, a, length, t = self._call(qpos, qvel, act, time, ctrl, advance=False)
        return PhysState(qpos=q, qvel=v, act=a, length=length, time=t)

    def step(self, state: PhysState, ctrl: jax.Array) -> PhysState:
        """One control step: ``n_substeps`` MuJoCo steps with excitation ``ctrl`` (B, M) held."""
        q, v, a, length, t = self._call(
            state.qpos, state.qvel, state.act, state.time, jnp.asarray(ctrl, jnp.float32), advance=True
        )
        return PhysState(qpos=q, qvel=v, act=a, length=length, time=t)
