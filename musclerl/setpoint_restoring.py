"""The ``restoring`` FCM–ML set-point rule (issue 7): a reflex that pushes a joint motion back onto its range bound.

Where the NBP target of a joint motion sits on the model's range bound (on the myo-sim arm: ELW, full pronation is
``pro_sup``'s limit), the ``balanced`` rule leaves the reflex with no net torque at the target and, along the rest of
that motion's range, a static torque that changes sign: the forearm settles in a second, stable equilibrium about
17–45° away (``docs/diagnosis_joints.md``). The ``restoring`` rule starts from the ``balanced`` set points (solved with
the press below) and re-solves every muscle's set point so that, with the reflex alone,

1. at the NBP the muscles press that joint motion into its bound by ``press`` N·m and balance every other DoF
   (an equality constraint), and
2. along that motion's sampled range (the other joints at the NBP), the static torque points towards the target at
   every sampled angle, by a margin of at least ``goal`` times the joint's torque capacity at the NBP where it can
   (a soft constraint: softplus of the shortfall, summed over the samples).

``restoring_sampled`` (session 5) adds rows to 2: the same angles of that motion with the *other* joints at
:data:`N_OTHERS` postures drawn uniformly from their sampled ranges (an independent NumPy generator, seed
:data:`OTHERS_SEED`), and keeps closer to ``balanced`` (penalty :data:`PENALTY_SAMPLED`). Along the line
through the NBP alone the reflex restores the forearm, but during a trial the shoulder and elbow are still moving,
and there the pronating torque was weaker or reversed.

The unknowns are the set points' relative offsets d_m (l0_m = l_NBP,m / (1 + d_m)), started at the ``balanced``
solution and kept close to it (a quadratic penalty); SLSQP with analytic gradients solves it. The whole call takes
about a second for ``restoring`` and 2–3 s for ``restoring_sampled``, mostly MuJoCo statics at the sampled postures.
The rule reads only muscle lengths and the model's statics (no flexor/extensor labels) and leaves limbs without such
a joint motion (the leg) exactly at their ``balanced`` set points.
"""

from __future__ import annotations

import operator
import warnings

import mujoco
import numpy as np

from .setpoint import bound_press, static_setpoints

PRESS = 0.3  # N·m into the range bound at the NBP
GOAL = 0.05  # wanted restoring torque, as a fraction of the joint's torque capacity at the NBP
SHARPNESS = 200.0  # softplus sharpness of the shortfall (per unit of that fraction)
PENALTY = 1.0  # weight of ||d − d_balanced||²
PENALTY_SAMPLED = 20.0  # the same for ``restoring_sampled`` (tuning postures: 3 and 10–50 alike; 1, 5, 100 worse)
BOUND = 0.2  # the search box of the set points' relative offsets d_m
N_SAMPLES = 37  # angles across the sampled range, plus ±1, 2, 4, 6, 8° around the target
N_OTHERS = 8  # ``restoring_sampled``: postures of the other joints per sampled angle
OTHERS_SEED = 0
MAXITER = 1000  # SLSQP iterations (a solve that converges in fewer is unaffected)
FTOL = 1e-6  # SLSQP's tolerance on the objective


def posture_statics(limb, paper_deg) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """At rest at ``paper_deg`` (J,) paper degrees: muscle lengths (M,) m, per-muscle torque at full activation
    ``P`` (J, M) N·m on the free joint motions (model directions, couplings reduced as in
    :meth:`Limb.free_jacobian`) and the net torque with zero activation (J,) N·m
    (passive − gravity). Net torque at activations u: ``P @ u + base``."""
    m = limb.model
    d = mujoco.MjData(m)
    d.qpos[:] = np.asarray(limb.paper_to_qpos(np.asarray(paper_deg, np.float64)), np.float64)
    d.act[:] = 0.0
    mujoco.mj_forward(m, d)
    jt = limb.free_jacobian(d.qpos[np.asarray(limb.free_qadr)]).T
    lengths, base = d.actuator_length.copy(), jt @ (d.qfrc_actuator + d.qfrc_passive - d.qfrc_bias)
    p = np.zeros((limb.n_joints, m.nu))
    for i in range(m.nu):
        d.act[:] = 0.0
        d.act[m.actuator_actadr[i]] = 1.0
        mujoco.mj_forward(m, d)
        p[:, i] = jt @ (d.qfrc_actuator + d.qfrc_passive - d.qfrc_bias) - base
    return lengths, p, base


def restoring_setpoints(limb, fcm, action0: float, press: float | None = None, goal: float | None = None,
                        return_info: bool = False, others: int = 0):
    """Set points l0 (M,) in metres for the ``restoring`` rule (module docstring); ``fcm`` and ``action0`` as in
    :func:`musclerl.setpoint.static_setpoints`; ``press`` (N·m) and ``goal`` default to :data:`PRESS` and
    :data:`GOAL`. ``others``: postures of the other joints per sampled angle besides the NBP's (0 for
    ``restoring``, :data:`N_OTHERS` for ``restoring_sampled``; with ``others > 0`` the penalty is
    :data:`PENALTY_SAMPLED` instead of :data:`PENALTY`). With ``return_info`` also a dict: ``joints`` (codes
    treated); ``angles`` (paper °) and ``on_line`` (True where the other joints sit at the NBP) of the sampled
    postures; ``margin_nm`` (restoring static torque there, N·m, + = towards the target) for the balanced and the
    solved set points; and the solver's message. Raises RuntimeError if SLSQP fails; warns where the torque on the
    line through the NBP still points away from the target."""
    from scipy.optimize import minimize
    from scipy.special import expit

    try:
        n_others = operator.index(others)
    except TypeError:
        n_others = -1
    if n_others < 0 or isinstance(others, bool):
        raise ValueError(f"restoring_setpoints: others must be an int >= 0, got {others!r}")
    others = n_others

    press = PRESS if press is None else float(press)
    goal = GOAL if goal is None else float(goal)
    l_bal = static_setpoints(limb, fcm, action0, balanced=True, press=press).astype(np.float64)
    joints = np.nonzero(bound_press(limb, 1.0))[0]
    info = {"joints": [limb.codes[j] for j in joints], "angles": [], "margin_nm": {}, "message": "no joint on a bound"}
    if not len(joints):
        return (l_bal.astype(np.float32), info) if return_info else l_bal.astype(np.float32)
    sign, gain, offset = float(fcm.ml_sign), float(fcm.ml_gain), float(fcm.ml_offset)
    l_nbp = np.asarray(limb.l0, np.float64)
    target = np.asarray(limb.table.target, np.float64)
    lo, hi = np.asarray(limb.table.sample_range, np.float64).T
    l_n, p_n, b_n = posture_statics(limb, target)
    scale = np.maximum(np.abs(p_n).sum(1), 1e-9)  # N·m; a DoF no muscle spans only enters the balance
    want = bound_press(limb, press)
    rng = np.random.default_rng(OTHERS_SEED)
    penalty = PENALTY_SAMPLED if others else PENALTY
    rows = []  # (joint, lengths, torque row, base, wanted sign, paper angle, on the line through the NBP)
    for j in joints:
        probe = [target.copy(), target.copy()]
        probe[0][j], probe[1][j] = lo[j] + 0.25 * (hi[j] - lo[j]), lo[j] + 0.75 * (hi[j] - lo[j])
        qa, qb = (np.asarray(limb.paper_to_qpos(x))[limb.free_qadr][j] for x in probe)
        direction = np.sign(qb - qa)  # model direction of increasing paper angle
        near = target[j] + np.array([-8, -6, -4, -2, -1, 1, 2, 4, 6, 8.0])
        for a in np.unique(np.concatenate([np.linspace(lo[j], hi[j], N_SAMPLES), near])):
            if abs(a - target[j]) < 0.5 or not lo[j] <= a <= hi[j]:
                continue
            for k, q in enumerate([target.copy()] + [rng.uniform(lo, hi) for _ in range(others)]):
                q[j] = a
                length, p, b = posture_statics(limb, q)
                rows.append((j, length, p[j], b[j], np.sign(target[j] - a) * direction, a, k == 0))
    jr, lr, pr, br, sr, ar, line = (np.array(x) for x in zip(*rows, strict=True))
    wr = sr / scale[jr]  # (R,) sign over capacity

    def act(length, d):  # activations (..., M) and their derivative with respect to d
        z = sign * (-gain * (length * (1.0 + d) / l_nbp - 1.0) + offset)
        sig = expit(z)
        return action0 * sig, action0 * sig * (1.0 - sig) * sign * (-gain * length / l_nbp)

    def margins(d):
        return wr * (np.sum(pr * act(lr, d)[0], 1) + br)

    def objective(d):
        u, du = act(lr, d)
        m = wr * (np.sum(pr * u, 1) + br)
        x = -SHARPNESS * (m - goal)
        grad = -(expit(x) * wr) @ (pr * du) + 2.0 * penalty * (d - d0)
        return np.sum(np.logaddexp(0.0, x)) / SHARPNESS + penalty * np.sum((d - d0) ** 2), grad

    def balance(d):
        return (p_n @ act(l_n, d)[0] + b_n - want) / scale

    def balance_jac(d):
        return p_n * act(l_n, d)[1][None, :] / scale[:, None]

    d0 = l_nbp / l_bal - 1.0
    if np.abs(d0).max() >= BOUND:
        raise RuntimeError(f"restoring set points on {limb.name}: a balanced set point is {np.abs(d0).max():.2f} in "
                           f"relative length from the NBP length, outside the ±{BOUND} the solve searches (the reflex "
                           f"gain {gain:g} is too small for this rule)")
    res = minimize(objective, d0, jac=True, method="SLSQP", bounds=[(-BOUND, BOUND)] * len(d0),
                   options={"maxiter": MAXITER, "ftol": FTOL},
                   constraints=[{"type": "eq", "fun": balance, "jac": balance_jac}])
    if not res.success:
        raise RuntimeError(f"restoring set points on {limb.name}: SLSQP failed ({res.message})")
    l0 = (l_nbp / (1.0 + res.x)).astype(np.float32)
    m_final = margins(res.x)
    if m_final[line].min() < 0:
        warnings.warn(f"restoring set points on {limb.name}: the static reflex torque still points away from the "
                      f"target somewhere on the line through the NBP (worst "
                      f"{(m_final * scale[jr])[line].min():+.3f} N·m)", stacklevel=2)
    if not return_info:
        return l0
    margin_nm = {"balanced": (margins(d0) * scale[jr]).tolist(), "restoring": (m_final * scale[jr]).tolist()}
    info.update(angles=ar.tolist(), on_line=line.tolist(), message=str(res.message), margin_nm=margin_nm)
    return l0, info


__all__ = ["GOAL", "N_OTHERS", "PRESS", "posture_statics", "restoring_setpoints"]
