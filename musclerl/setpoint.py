"""FCM–ML set points l_m0 that account for the gravity load at the NBP (issue 7, ``l0_rule``).

The paper takes l_m0 as each muscle's length at the NBP (``nbp``). With the stretch-reflex FCM–ML, a
muscle at its set point is almost silent (u_max = sig(−5) ≈ 0.007), so under gravity the limb sags
until the anti-gravity muscles are stretched enough to carry the load. Four rules move the set points,
using nothing but muscle lengths and the model's physics (no flexor/extensor labels):

* ``static`` (:func:`static_setpoints`): the minimum-effort activations that hold the NBP at rest are
  solved from the muscles' torques at full activation (:func:`static_activations`), and each set point
  is placed so that the reflex ceiling alone supplies that activation at the NBP. Deterministic.
* ``balanced`` (:func:`static_setpoints` with ``balanced=True``): as ``static``, but every muscle's resting
  activation (the reflex ceiling at its set point) is inside the solve, so the reflex alone puts no net torque
  on the NBP. Measured: this is what lets the reflex hold knee rotation (KNW) and hip rotation (HPU).
* ``restoring`` (:mod:`musclerl.setpoint_restoring`): as ``balanced``, but a joint motion whose target sits on its
  range bound (:func:`bound_press`; the arm's ELW) is pressed into the bound at the NBP and its static reflex
  torque is made to point back to the target over its whole sampled range.
* ``settled`` (:func:`loaded_setpoints`): ``l0 ← l0 · (l_NBP / l_eq)^η`` iterated, with l_eq the lengths
  after a reflex-only hold from the NBP (zero actor weights, no exploration). Measured: it does not
  converge on the myo-sim limbs (the gain-500 reflex limit-cycles), so it is kept only for comparison.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from .agents import ngn
from .env import EnvParams, PostureEnv
from .evaluate import make_rollout
from .physics import make_backend
from .train import AgentSpec


def _hold_fns(env: PostureEnv, seconds: float):
    """Jitted ``hold(params) -> (angle (S, J) deg, length (M,) m)`` from the NBP with zero NGN weights."""
    cfg = ngn.NGNConfig(n_muscles=env.n_muscles, n_joints=env.n_joints)
    agent = AgentSpec(ngn, cfg)
    state = ngn.init(cfg, jax.random.PRNGKey(0), env.n_envs)
    roll = make_rollout(env, agent, seconds, record=lambda s: s.angle[0])

    def hold(params: EnvParams):
        final, angle = roll(params, state, params.target[None, :], jax.random.PRNGKey(0))
        return angle, final.phys.length[0]

    return jax.jit(hold)


def loaded_setpoints(
    env: PostureEnv, params: EnvParams, iterations: int = 6, seconds: float = 3.0, eta: float = 1.0
) -> tuple[np.ndarray, list[dict]]:
    """Set points l0 (M,) in metres whose reflex-only hold settles at the NBP, and the iteration log.

    ``params`` must carry the FCM–ML used in training (its sign and gain set the reflex). Runs on a
    one-environment copy of ``env`` on the native backend (MuJoCo C). Each log entry gives the
    iteration, the mean |θ − target| over the last 0.5 s per joint (degrees) and the largest set-point
    change (relative). Raises ValueError if the hold diverges.
    """
    one = PostureEnv(env.limb, make_backend(env.limb, "native", env.control_dt), n_envs=1)
    hold = _hold_fns(one, seconds)
    l_nbp = np.asarray(env.limb.l0, np.float64)
    l0 = np.asarray(params.l0, np.float64).copy()
    tail = max(1, int(round(0.5 / one.control_dt)))
    log = []
    for it in range(iterations + 1):
        p = params.replace(l0=jnp.asarray(l0, jnp.float32))
        angle, length = jax.device_get(hold(p))
        if not (np.all(np.isfinite(angle)) and np.all(np.isfinite(length))):
            raise ValueError(f"set-point hold diverged at iteration {it} on {env.limb.name}")
        err = np.abs(np.asarray(angle[-tail:]) - np.asarray(params.target)).mean(0)
        entry = {"iteration": it, "abs_error_deg": err.round(2).tolist()}
        if it == iterations:
            log.append(entry)
            break
        new = l0 * (l_nbp / np.asarray(length, np.float64)) ** eta
        entry["max_rel_change"] = float(np.max(np.abs(new / l0 - 1.0)))
        log.append(entry)
        l0 = new
    return l0.astype(np.float32), log




def bound_press(limb, press: float, tol_deg: float = 1.0) -> np.ndarray:
    """Extra holding torque (J,) N·m, model directions: ``press`` into the range bound of each DoF whose NBP target
    lies within ``tol_deg`` degrees of that bound (0 elsewhere). Uses only the model's joint ranges."""
    q = np.rad2deg(np.asarray(limb.target_qpos, np.float64)[np.asarray(limb.free_qadr)])
    lo, hi = np.asarray(limb.model_range_deg, np.float64).T
    return float(press) * ((q >= hi - tol_deg).astype(float) - (q <= lo + tol_deg).astype(float))


def static_activations(limb, ridge: float = 1e-3, lower: float = 0.0,
                       extra: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-effort activations (M,) in [lower, 1] whose active torques hold the NBP at rest, and the residual.

    Solves ``min ||P u − τ||² + (ridge·s)² ||u − lower||²`` with ``lower ≤ u ≤ 1`` (``scipy.optimize.lsq_linear``;
    ``lower`` is a baseline activation every muscle keeps, 0 by default), where
    P (J, M) holds each muscle's torque at full activation on the free DoFs (N·m), τ (J,) the torque the
    muscles must add to the passive forces to cancel gravity (:func:`musclerl.analysis.diagnosis.holding_load`)
    plus ``extra`` (J,) N·m if given (see :func:`bound_press`), and s the largest |P| entry.
    Returns ``(u, residual)``, residual (J,) N·m = P u − τ.
    """
    from scipy.optimize import lsq_linear

    from .analysis.diagnosis import holding_load

    h = holding_load(limb)
    p = h["per_muscle"].T  # (J, M)
    s = float(np.abs(p).max())
    a = np.vstack([p, ridge * s * np.eye(p.shape[1])])
    if not 0.0 <= lower < 1.0:
        raise ValueError(f"static_activations: lower must be in [0, 1), got {lower!r}")
    req = h["required"] + (0.0 if extra is None else np.asarray(extra, np.float64))
    b = np.concatenate([req, np.full(p.shape[1], ridge * s * lower)])
    u = lsq_linear(a, b, bounds=(lower, 1.0)).x
    return u, p @ u - req


def static_setpoints(limb, fcm, action0: float, floor: float | None = None, balanced: bool = False,
                     press: float = 0.0) -> np.ndarray:
    """Set points l0 (M,) in metres at which the FCM–ML ceiling alone supplies the NBP-holding activations.

    With the agent's zero-weight action ``action0`` (sig(−B) = sig(4) for the NGN), a muscle at length l gets
    u = action0 · sig(sign·(−gain·Δl + offset)), Δl = l/l0 − 1. Each muscle's set point is chosen so that at the
    NBP this equals its minimum-effort holding activation u*_m (:func:`static_activations`), floored at the
    ceiling the paper's set point gives (``floor``; default the FCM's value at Δl = 0), so muscles that hold
    nothing keep l0 = l_NBP. Uses only muscle lengths and the model's statics: no flexor/extensor labels.

    ``balanced`` (the ``balanced`` rule): the floor enters the solve instead of being applied after it. The
    activations are the minimum-effort ones *above a common baseline* ``u_b`` that hold the NBP
    (:func:`static_activations` with ``lower = u_b``), so the reflex's resting co-contraction is part of the
    balance and the reflex alone puts no net torque on the NBP. ``u_b`` is the reflex's rest activation
    ``action0 · floor`` where that balance is feasible, else the largest baseline at which it is
    (:func:`balanced_baseline`); muscles then rest at ``u_b``, their set points slightly beyond the NBP length.
    Without it (``static``) the muscles kept at the floor add an unbalanced torque (measured at the NBP with the
    reflex of gain 200, offset 2: leg 16 N·m on knee rotation, 56 N·m on hip flexion; arm 0.3 N·m supinating the
    forearm, 5.5 N·m on shoulder elevation).

    ``press`` (N·m; used by the ``restoring`` rule): the balance asks for ``press`` more torque into the range bound on
    every DoF whose NBP target sits on that bound (:func:`bound_press`; on the myo-sim arm, full pronation), so the
    reflex holds that joint against its limit instead of balancing it there with no restoring torque.
    """
    extra = bound_press(limb, press) if press else None
    sign, gain, offset = float(fcm.ml_sign), float(fcm.ml_gain), float(fcm.ml_offset)
    rest = 1.0 / (1.0 + np.exp(-sign * offset))
    floor = rest if floor is None else floor
    if balanced:
        base = balanced_baseline(limb, action0 * floor, extra=extra)
        u_star, _ = static_activations(limb, lower=base, extra=extra)
        floor = base / action0
    else:
        u_star, _ = static_activations(limb, extra=extra)
    ceil = np.clip(u_star / action0, floor, 0.999)
    logit = np.log(ceil / (1.0 - ceil))
    dl = (offset - sign * logit) / gain  # solves sign·(−gain·Δl + offset) = logit
    return (np.asarray(limb.l0, np.float64) / (1.0 + dl)).astype(np.float32)


def balanced_baseline(limb, cap: float, tol: float = 0.02, iterations: int = 20,
                      extra: np.ndarray | None = None) -> float:
    """The largest common baseline activation in [0, ``cap``] at which the NBP balance is still feasible.

    Feasible: :func:`static_activations` with ``lower`` = baseline leaves every residual within ``tol`` N·m.
    Bisection (``iterations`` halvings); returns ``cap`` when that is feasible and 0 when nothing above 0 is.
    """
    def ok(b):
        return float(np.abs(static_activations(limb, lower=b, extra=extra)[1]).max()) <= tol

    if ok(cap):
        return float(cap)
    lo, hi = 0.0, float(cap)
    for _ in range(iterations):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


__all__ = ["balanced_baseline", "bound_press", "loaded_setpoints", "static_activations", "static_setpoints"]
