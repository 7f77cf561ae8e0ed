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

The unknowns are the set points' relative offsets d_m (l0_m = l_NBP,m / (1 + d_m)), started at the ``balanced``
solution and kept close to it (a quadratic penalty); SLSQP solves it in about a second. The rule reads only muscle
lengths and the model's statics (no flexor/extensor labels) and leaves limbs without such a joint motion (the leg)
exactly at their ``balanced`` set points.
"""

from __future__ import annotations

import warnings

import mujoco
import numpy as np

from .setpoint import bound_press, static_setpoints

PRESS = 0.3  # N·m into the range bound at the NBP
GOAL = 0.05  # wanted restoring torque, as a fraction of the joint's torque capacity at the NBP
SHARPNESS = 200.0  # softplus sharpness of the shortfall (per unit of that fraction)
PENALTY = 1.0  # weight of ||d − d_balanced||²
BOUND = 0.2  # the search box of the set points' relative offsets d_m
N_SAMPLES = 37  # angles across the sampled range, plus ±1, 2, 4, 6, 8° around the target


def posture_statics(limb, paper_deg) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """At rest at ``paper_deg`` (J,) paper degrees: muscle lengths (M,) m, per-muscle torque at full activation
    ``P`` (J, M) N·m on the free DoFs (model directions) and the net torque with zero activation (J,) N·m
    (passive − gravity). Net torque at activations u: ``P @ u + base``."""
    m = limb.model
    d = mujoco.MjData(m)
    d.qpos[:] = np.asarray(limb.paper_to_qpos(np.asarray(paper_deg, np.float64)), np.float64)
    d.act[:] = 0.0
    mujoco.mj_forward(m, d)
    dof = np.asarray(limb.free_dadr)
    lengths, base = d.actuator_length.copy(), (d.qfrc_actuator + d.qfrc_passive - d.qfrc_bias)[dof].copy()
    p = np.zeros((len(dof), m.nu))
    for i in range(m.nu):
        d.act[:] = 0.0
        d.act[m.actuator_actadr[i]] = 1.0
        mujoco.mj_forward(m, d)
        p[:, i] = (d.qfrc_actuator + d.qfrc_passive - d.qfrc_bias)[dof] - base
    return lengths, p, base


def restoring_setpoints(limb, fcm, action0: float, press: float | None = None, goal: float | None = None,
                        return_info: bool = False):
    """Set points l0 (M,) in metres for the ``restoring`` rule (module docstring); ``fcm`` and ``action0`` as in
    :func:`musclerl.setpoint.static_setpoints`; ``press`` (N·m) and ``goal`` default to :data:`PRESS` and
    :data:`GOAL`. With ``return_info`` also a dict: ``joints`` (codes treated),
    ``angles`` (paper °), ``margin_nm`` (restoring static torque at those angles, N·m, + = towards the target)
    for the balanced and the solved set points, and the solver's message. Raises RuntimeError if SLSQP fails."""
    from scipy.optimize import minimize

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
    rows = []  # (joint, lengths, torque row, base, wanted sign, paper angle)
    for j in joints:
        probe = [target.copy(), target.copy()]
        probe[0][j], probe[1][j] = lo[j] + 0.25 * (hi[j] - lo[j]), lo[j] + 0.75 * (hi[j] - lo[j])
        qa, qb = (np.asarray(limb.paper_to_qpos(x))[limb.free_qadr][j] for x in probe)
        direction = np.sign(qb - qa)  # model direction of increasing paper angle
        near = target[j] + np.array([-8, -6, -4, -2, -1, 1, 2, 4, 6, 8.0])
        for a in np.unique(np.concatenate([np.linspace(lo[j], hi[j], N_SAMPLES), near])):
            if abs(a - target[j]) < 0.5 or not lo[j] <= a <= hi[j]:
                continue
            q = target.copy()
            q[j] = a
            length, p, b = posture_statics(limb, q)
            rows.append((j, length, p[j], b[j], np.sign(target[j] - a) * direction, a))

    def act(length, d):
        return action0 / (1.0 + np.exp(-sign * (-gain * (length * (1.0 + d) / l_nbp - 1.0) + offset)))

    def margins(d):
        return np.array([s * (p @ act(length, d) + b) / scale[j] for j, length, p, b, s, _ in rows])

    def objective(d):
        return np.sum(np.logaddexp(0.0, -SHARPNESS * (margins(d) - goal))) / SHARPNESS + PENALTY * np.sum((d - d0) ** 2)

    d0 = l_nbp / l_bal - 1.0
    if np.abs(d0).max() >= BOUND:
        raise RuntimeError(f"restoring set points on {limb.name}: a balanced set point is {np.abs(d0).max():.2f} in "
                           f"relative length from the NBP length, outside the ±{BOUND} the solve searches (the reflex "
                           f"gain {gain:g} is too small for this rule)")
    res = minimize(objective, d0, method="SLSQP", bounds=[(-BOUND, BOUND)] * len(d0), options={"maxiter": 300},
                   constraints=[{"type": "eq", "fun": lambda d: (p_n @ act(l_n, d) + b_n - want) / scale}])
    if not res.success:
        raise RuntimeError(f"restoring set points on {limb.name}: SLSQP failed ({res.message})")
    l0 = (l_nbp / (1.0 + res.x)).astype(np.float32)
    short = margins(res.x).min()
    if short < 0:
        warnings.warn(f"restoring set points on {limb.name}: the static reflex torque still points away from the "
                      f"target somewhere (worst {short * scale[joints].min():+.3f} N·m)", stacklevel=2)
    if not return_info:
        return l0
    js = np.array([r[0] for r in rows])
    margin_nm = {"balanced": (margins(d0) * scale[js]).tolist(), "restoring": (margins(res.x) * scale[js]).tolist()}
    info.update(angles=[float(r[5]) for r in rows], message=str(res.message), margin_nm=margin_nm)
    return l0, info


__all__ = ["GOAL", "PRESS", "posture_statics", "restoring_setpoints"]
