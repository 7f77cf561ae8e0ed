"""ACRL–NGN: Doya-style continuous-time actor–critic on a normalized Gaussian network (SPEC §3).

Pure JAX over ``flax.struct`` pytrees. Everything here is a pure function of
``(config, state, ...)`` so it jits once and vmaps over a stacked batch of configs (hyper-parameter
sweeps) as well as over environments.

Observation layout (float32, leading batch dims allowed), D = 2·J + 2·M::

    obs = [dθ (J, deg), dθ̇ (J, deg/s), Δl (M, dimensionless), u (M, activation)]

with dθ = θ_target − θ and dθ̇ = −θ̇ (target velocity 0). The NGN only reads the first 2·J entries.

Bases (paper Eq. 3): ``B_i(s) = exp(−Σ_k ((s_k − c_ik)/σ_k)²)``, ``b_i = B_i / Σ_l B_l``. The Gaussian
factorises over each grid's two axes, so b is computed as the outer product of a softmax over the angle
centres and one over the velocity centres (each subtracting its maximum): exact, and states far from every
centre stay finite and normalised.

* ``shared_grid`` (SPEC literal reading): one ``grid×grid`` lattice of ``(dθ, dθ̇)`` centres; centre i
  is applied to every joint motion jointly, i.e. its 2J-D centre is ``(cθ_i,…,cθ_i, cθ̇_i,…,cθ̇_i)``.
  K = grid².
* ``per_joint``: one ``grid×grid`` lattice per joint motion over ``(dθ_j, dθ̇_j)``, normalised within
  each joint, features concatenated (K = J·grid²; Σ_i b_i = J). V and a_m are then sums over joints.

Critic ``V(s) = Σ_i v_i b_i(s)``, actor ``a_m(s) = Σ_i w_im b_i(s)`` (Eqs. 1–2). The agent's action is
the activation *fraction* ``sig(−A(a_m + σ(s) n_m) − B)`` in [0, 1] with ``σ(s) = exp(−0.5 V(s))`` and
``n_m ~ U(0, 1)`` (Eq. 9 without u_max; the environment multiplies by the FCM's u_max).

Learning (Eqs. 4–7), one step of length Δt = ``dt`` per call of :func:`update`:

1. TD error ``δ = r·(Δt if reward_dt else 1) + (1 − Δt/τ)·V(s') − V(s)``.
2. Trace first, with the basis of the *current* state s = s(t):
   ``exact``: ``e ← e·exp(−Δt/κ) + κ(1 − exp(−Δt/κ))·b(s)`` (ė = −e/κ + b solved exactly with b held
   constant over the step); ``euler``: ``e ← e + Δt(−e/κ + b(s))``.
3. Then ``Δv = α_V δ e`` (with the updated trace) and ``Δw_im = α_a δ n_m exp(−0.5 V(s)) b_i(s)``.
   With E environments per learner, Δv and Δw are averaged over environments; traces are per env.
4. The trace of an env whose transition ended a trial (``done``) is reset to 0 *after* the update.
   ``done`` is treated as a time-limit boundary: V(s') is still bootstrapped, so ``next_obs`` must be
   the true successor of ``obs`` (pre-reset).
"""

from __future__ import annotations

import flax.struct
import jax
import jax.numpy as jnp

from .fastrandom import fused_uniform

_LAYOUTS = ("shared_grid", "per_joint")
_TRACES = ("exact", "euler")


@flax.struct.dataclass(kw_only=True)
class NGNConfig:
    """ACRL–NGN hyper-parameters.

    Static fields (part of the jit cache key): ``n_muscles`` M, ``n_joints`` J, ``layout``
    ("shared_grid" | "per_joint"), ``grid`` (centres per axis), ``reward_dt`` (scale r by Δt in δ),
    ``trace`` ("exact" | "euler").

    Array fields (pytree leaves; a stacked batch vmaps): ``A``, ``B`` (sigmoid constants),
    ``sigma_angle`` (deg), ``sigma_vel`` (deg/s), ``span_angle`` (deg; centres in [−span, span]),
    ``span_vel`` (deg/s), ``tau`` (s, TD time constant), ``kappa`` (s, trace time constant),
    ``alpha_v``, ``alpha_a`` (learning rates), ``dt`` (s, control step).

    Exploration (issue 7 variants; the defaults are the paper's): the perturbation is
    ``σ(s)·(n − noise_offset)`` with ``n ~ U(0, 1)`` and ``σ(s) = explore_gain·exp(−0.5·V(s)/value_scale)``.
    ``noise_offset = 0.5`` centres the noise; ``value_scale`` normalises V by its range.
    """

    n_muscles: int = flax.struct.field(pytree_node=False)
    n_joints: int = flax.struct.field(pytree_node=False, default=5)
    layout: str = flax.struct.field(pytree_node=False, default="shared_grid")
    grid: int = flax.struct.field(pytree_node=False, default=12)
    reward_dt: bool = flax.struct.field(pytree_node=False, default=False)
    trace: str = flax.struct.field(pytree_node=False, default="exact")
    A: float = 1.0
    B: float = -4.0
    sigma_angle: float = 26.5
    sigma_vel: float = 163.6
    span_angle: float = 70.0
    span_vel: float = 300.0
    tau: float = 0.05
    kappa: float = 0.05
    alpha_v: float = 0.3
    alpha_a: float = 0.11
    dt: float = 0.01
    noise_offset: float = 0.0
    value_scale: float = 1.0
    explore_gain: float = 1.0

    def __post_init__(self):
        if self.layout not in _LAYOUTS:
            raise ValueError(f"unknown NGN layout {self.layout!r}; expected one of {_LAYOUTS}")
        if self.trace not in _TRACES:
            raise ValueError(f"unknown NGN trace discretisation {self.trace!r}; expected one of {_TRACES}")

    @property
    def n_basis(self) -> int:
        """K: grid² for ``shared_grid``, J·grid² for ``per_joint``."""
        g2 = self.grid * self.grid
        return g2 if self.layout == "shared_grid" else self.n_joints * g2


def stack_configs(*configs: NGNConfig) -> NGNConfig:
    """Stack configs (identical static fields) into one config with float32 leaves of shape (N,).

    The result can be passed to ``jax.vmap(f)(stacked)``.
    """
    return jax.tree.map(lambda *xs: jnp.asarray(xs, jnp.float32), *configs)


def as_arrays(config: NGNConfig) -> NGNConfig:
    """Return ``config`` with every array field cast to a float32 ``jnp`` scalar (stable jit keys)."""
    return jax.tree.map(lambda x: jnp.asarray(x, jnp.float32), config)


@flax.struct.dataclass
class NGNState:
    """Learner state: critic weights ``v`` (K,), actor weights ``w`` (M, K) (``w[m, i]`` = w_im), traces ``e`` (E, K).

    ``w`` is stored muscle-major, (M, K): the actor's contraction over K and its rank-1 update then run along the
    longer, contiguous axis (issue 8). Checkpoints written before this layout stored (K, M); :mod:`musclerl.checkpoint`
    converts them on restore.
    """

    v: jax.Array
    w: jax.Array
    e: jax.Array


def init(config: NGNConfig, key: jax.Array, n_envs: int = 1) -> NGNState:
    """Zero-initialised state (SPEC decision: weights start at 0). ``key`` is unused but kept for API parity.

    Returns NGNState with v (K,), w (M, K), e (n_envs, K), all float32 zeros.
    """
    del key
    k = config.n_basis
    return NGNState(
        v=jnp.zeros((k,), jnp.float32),
        w=jnp.zeros((config.n_muscles, k), jnp.float32),
        e=jnp.zeros((n_envs, k), jnp.float32),
    )


def centres(config: NGNConfig) -> tuple[jax.Array, jax.Array]:
    """Centres of one grid: (cθ (G², deg), cθ̇ (G², deg/s)); index i = ia·G + iv (angle major)."""
    lin = jnp.linspace(-1.0, 1.0, config.grid, dtype=jnp.float32)
    ca = jnp.asarray(config.span_angle, jnp.float32) * lin
    cv = jnp.asarray(config.span_vel, jnp.float32) * lin
    ca, cv = jnp.meshgrid(ca, cv, indexing="ij")
    return ca.reshape(-1), cv.reshape(-1)


def _axis_logits(config: NGNConfig, obs: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Log-basis terms per grid axis: α (..., J, G) over the angle centres, β (..., J, G) over the velocity ones.

    log B_i = α[ia] + β[iv] with i = ia·G + iv (per joint; summed over joints for ``shared_grid``): the Gaussian
    factorises over the two axes of each grid, so the G² bases need only 2·G squared distances per joint.
    """
    j = config.n_joints
    obs = jnp.asarray(obs, jnp.float32)
    lin = jnp.linspace(-1.0, 1.0, config.grid, dtype=jnp.float32)
    za = (obs[..., :j, None] - config.span_angle * lin) / config.sigma_angle  # (..., J, G)
    zv = (obs[..., j : 2 * j, None] - config.span_vel * lin) / config.sigma_vel
    return -(za * za), -(zv * zv)


def log_bases(config: NGNConfig, obs: jax.Array) -> jax.Array:
    """Unnormalised log-bases log B_i(s). obs (..., D) → (..., G²) for shared_grid, (..., J, G²) per_joint."""
    la, lv = _axis_logits(config, obs)
    if config.layout == "shared_grid":
        la, lv = la.sum(axis=-2), lv.sum(axis=-2)
    return (la[..., :, None] + lv[..., None, :]).reshape(*la.shape[:-1], -1)


def basis(config: NGNConfig, obs: jax.Array) -> jax.Array:
    """Normalised bases b(s). obs (..., D) [deg, deg/s, ...] → (..., K), float32.

    shared_grid: Σ_i b_i = 1. per_joint: each joint's block of G² sums to 1 (features concatenated).
    Since log B_i = α[ia] + β[iv], b_i = softmax(α)[ia] · softmax(β)[iv] exactly; each softmax subtracts its
    maximum (logsumexp), so states far from every centre never underflow to 0/0.
    """
    la, lv = _axis_logits(config, obs)
    if config.layout == "shared_grid":
        la, lv = la.sum(axis=-2), lv.sum(axis=-2)
    b = jax.nn.softmax(la, axis=-1)[..., :, None] * jax.nn.softmax(lv, axis=-1)[..., None, :]
    lead = b.shape[:-3] if config.layout == "per_joint" else b.shape[:-2]
    return b.reshape(*lead, -1)


def features(config: NGNConfig, obs: jax.Array) -> jax.Array:
    """What :func:`act` and :func:`update` compute from an observation: the bases b(s), (..., D) → (..., K).

    A trainer that computes them once per state and hands them to both (``features=`` / ``next_features=``)
    gets the same numbers and a cheaper step: b(s') is b of the next step's s, and XLA then reads b from the
    loop carry instead of recomputing its softmaxes per actor weight inside the update's loop (issue 8).
    """
    return basis(config, obs)


def value(config: NGNConfig, state: NGNState, obs: jax.Array) -> jax.Array:
    """Critic V(s) = Σ_i v_i b_i(s). obs (..., D) → (...,)."""
    return basis(config, obs) @ state.v


def actor(config: NGNConfig, state: NGNState, obs: jax.Array) -> jax.Array:
    """Actor a_m(s) = Σ_i w_im b_i(s). obs (..., D) → (..., M)."""
    return basis(config, obs) @ state.w.T


def draw_noise(config: NGNConfig, key: jax.Array, n_envs: int) -> jax.Array:
    """The exploration draw n ~ U(0, 1), (n_envs, M) float32, that :func:`act` makes from ``key``.

    The trainer draws a whole trial's worth at once (``vmap`` over the step keys) and passes each step's
    draw to :func:`act` as ``noise``: the same numbers as drawing inside the step, but materialised once
    (drawn inside the step, XLA fuses the hash into the actor update and recomputes it per basis function).
    """
    return fused_uniform(key, (n_envs, config.n_muscles))


def act(
    config: NGNConfig, state: NGNState, obs: jax.Array, key: jax.Array, explore: bool | jax.Array = True,
    noise: jax.Array | None = None, features: jax.Array | None = None,
) -> tuple[jax.Array, dict]:
    """Activation fractions for a batch of envs.

    Args:
      obs: (E, D) observations. key: PRNG key. explore: if False the σ(s)·n_m term is zero (and the
        recorded noise is zero, so a following :func:`update` leaves w unchanged); may be traced.
      noise: optional (E, M) :func:`draw_noise` for ``key``, drawn beforehand (then ``key`` is not used).
      features: optional (E, K) :func:`features` of ``obs``, computed beforehand (not checked).
    Returns:
      action (E, M) in [0, 1] = sig(−A(a_m + σ n_m) − B), and aux dict with ``noise`` (E, M) = n − noise_offset,
      n ~ U(0,1) (zero if not exploring), ``basis`` (E, K), ``value`` (E,) V(s), ``sigma`` (E,) σ(s),
      ``actor`` (E, M) a_m(s).
    """
    b = basis(config, obs) if features is None else features
    v = b @ state.v
    a = jnp.einsum("ek,mk->em", b, state.w)
    sigma = exploration_scale(config, v)
    # Without a pre-drawn ``noise``, JAX's own draw (the same numbers): inside a caller's step loop the fused one
    # would be fused into the actor update and recomputed per basis function.
    n = jax.random.uniform(key, a.shape, jnp.float32) if noise is None else noise
    noise = n - config.noise_offset
    noise = jnp.where(jnp.asarray(explore), noise, jnp.zeros_like(noise))
    action = jax.nn.sigmoid(-config.A * (a + sigma[..., None] * noise) - config.B)
    return action, {"noise": noise, "basis": b, "value": v, "sigma": sigma, "actor": a}


def exploration_scale(config: NGNConfig, v: jax.Array) -> jax.Array:
    """σ(s) = explore_gain · exp(−0.5 · V(s) / value_scale); the paper's exp(−0.5 V) by default. (E,) → (E,)."""
    return config.explore_gain * jnp.exp(-0.5 * v / config.value_scale)


def td_error(config: NGNConfig, reward: jax.Array, v_s: jax.Array, v_next: jax.Array) -> jax.Array:
    """δ = r·(Δt if reward_dt else 1) + (1 − Δt/τ)·V(s') − V(s). All (E,) → (E,)."""
    r = reward * config.dt if config.reward_dt else reward
    return r + (1.0 - config.dt / config.tau) * v_next - v_s


def trace_step(config: NGNConfig, e: jax.Array, b: jax.Array) -> jax.Array:
    """One step of ė = −e/κ + b over Δt with b held constant. e, b (E, K) → (E, K).

    exact: e·exp(−Δt/κ) + κ(1 − exp(−Δt/κ))·b;  euler: e + Δt(−e/κ + b).
    """
    if config.trace == "exact":
        decay = jnp.exp(-config.dt / config.kappa)
        return e * decay + config.kappa * (1.0 - decay) * b
    return e + config.dt * (-e / config.kappa + b)


def update(
    config: NGNConfig,
    state: NGNState,
    obs: jax.Array,
    action: jax.Array,
    aux: dict,
    reward: jax.Array,
    next_obs: jax.Array,
    done: jax.Array,
    next_features: jax.Array | None = None,
) -> tuple[NGNState, dict]:
    """One actor–critic learning step from E transitions (s, a, r, s').

    Args:
      obs, next_obs: (E, D) states s(t), s(t+Δt) (next_obs pre-reset). action: (E, M), unused (the
        actor update uses the exploration noise ``aux["noise"]``; kept for API parity with DDPG).
      aux: the dict returned by :func:`act` for ``obs`` with the same config (its ``noise``; its ``basis``, if
        present, is reused as b(s) without being checked).
      reward: (E,) r(s(t)). done: (E,) bool. next_features: optional (E, K) :func:`features` of ``next_obs``,
        computed beforehand (not checked).
    Order: δ (with the pre-update weights) → trace e ← step(e, b(s)) → v += α_V·mean_E(δ e),
      w += α_a·mean_E(δ σ(s) b(s) ⊗ n) (n as recorded: centred if noise_offset ≠ 0) →
      traces of done envs reset to 0.
    Returns:
      (new state, info) with info ``td_error`` (E,) and ``value`` (E,) V(s).
    """
    del action
    b = aux["basis"] if "basis" in aux else basis(config, obs)  # (E, K), as act computed it for obs
    v_s = b @ state.v
    v_next = (basis(config, next_obs) if next_features is None else next_features) @ state.v
    delta = td_error(config, reward, v_s, v_next)  # (E,)
    e = trace_step(config, state.e, b)
    n_env = b.shape[0]
    dv = config.alpha_v * jnp.einsum("e,ek->k", delta, e) / n_env
    coef = delta * exploration_scale(config, v_s)  # (E,)
    dw = config.alpha_a * jnp.einsum("e,ek,em->mk", coef, b, aux["noise"]) / n_env
    e = jnp.where(jnp.asarray(done, bool)[:, None], 0.0, e)
    new = NGNState(v=state.v + dv, w=state.w + dw, e=e)
    return new, {"td_error": delta, "value": v_s}


__all__ = [
    "NGNConfig",
    "NGNState",
    "act",
    "actor",
    "as_arrays",
    "basis",
    "centres",
    "draw_noise",
    "exploration_scale",
    "features",
    "init",
    "log_bases",
    "stack_configs",
    "td_error",
    "trace_step",
    "update",
    "value",
]
