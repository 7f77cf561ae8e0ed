"""Issue 7, sessions 3–4: why ELW (arm), KNW and HPU (leg) are not held, rule by rule.

Cheap, no learning (the 16-seed ablation shows the learner adds nothing measurable in 20 or 300 trials, so the
reflex with zero actor weights is what holds or fails). For each limb it prints (Markdown):

1. the target of each hard joint motion in paper and model degrees against the model's range;
2. the muscles with the largest moment arms about it at the NBP (``joint_sweep``);
3. the static balance of the reflex alone at the NBP for each set-point rule: net torque per DoF and the
   diagonal of the reflex stiffness (``reflex_torque``, ``reflex_stiffness``);
4. a reflex-only hold (zero NGN weights, no exploration, judged at 2 s and at 4 s) from the NBP and from
   ``--postures`` postures drawn from the *tuning* evaluation seed ``--seed`` (default 1): fraction held per
   joint and median error at 2 s, fraction holding all five at 2 s and at 4 s;
5. for ELW, the static torque on pro_sup along ELW (other joints at the NBP), sessions 3 and 4.

    python scripts/diagnose_joints.py --out docs/diagnosis_joints.md
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from musclerl.analysis.diagnosis import reflex_stiffness, reflex_torque  # noqa: E402
from musclerl.env import PostureEnv  # noqa: E402
from musclerl.evaluate import eval_postures, make_rollout  # noqa: E402
from musclerl.jaxsetup import enable_compilation_cache  # noqa: E402
from musclerl.limbs.moments import joint_sweep, model_range_paper_deg  # noqa: E402
from musclerl.physics import make_backend  # noqa: E402
from musclerl.presets import preset  # noqa: E402
from musclerl.sweep import build_groups  # noqa: E402
from musclerl.train import AgentSpec  # noqa: E402

HARD = {"right_arm": ("ELW",), "right_leg": ("KNW", "HPU")}
CONFIGS = {  # name -> improved-preset overrides (the session-2 preset first; the preset itself last)
    "static, gain 200 (session 2)": {"l0_rule": "static", "ml_gain": 200.0, "ml_rate": 0.05},
    "static, gain 150": {"l0_rule": "static", "ml_gain": 150.0, "ml_rate": 0.05},
    "balanced, gain 200": {"l0_rule": "balanced", "ml_gain": 200.0, "ml_rate": 0.05},
    "balanced, gain 150 (session 3)": {"l0_rule": "balanced", "ml_gain": 150.0, "ml_rate": 0.05},
    "balanced, gain 100, rate 0.035": {"l0_rule": "balanced", "ml_gain": 100.0, "ml_rate": 0.035},
    "restoring, gain 100, rate 0.035 (session 4)": {"l0_rule": "restoring", "ml_gain": 100.0, "ml_rate": 0.035},
}
S3, S4 = "balanced, gain 150 (session 3)", "restoring, gain 100, rate 0.035 (session 4)"


def _fmt(x, d=2):
    return " ".join(f"{v:+.{d}f}" for v in np.asarray(x, float))


def geometry(limb, lines):
    """Sections 1–2: targets against ranges, the largest moment arms at the NBP."""
    lines += [f"### {limb.name}", "", "| code | target (paper °) | model range (paper °) | sampled (paper °) |"
              " largest moment arms at the NBP (cm/rad, + moves the joint positive) |", "|---|---|---|---|---|"]
    for c in HARD[limb.name]:
        j = limb.codes.index(c)
        lo, hi = model_range_paper_deg(limb, c)
        t = float(limb.table.target[j])
        at = float(np.clip(t, lo + 1e-3, hi - 1e-3))
        r = joint_sweep(limb, c, [at]).moment_arm_cm[0]
        top = np.argsort(-np.abs(r))[:6]
        arms = ", ".join(f"{limb.muscles[i]} {r[i]:+.2f}" for i in top)
        s_lo, s_hi = limb.table.sample_range[j]
        lines.append(f"| {c} | {t:g} | [{lo:.0f}, {hi:.0f}] | [{s_lo:g}, {s_hi:g}] | {arms} |")
    lines.append("")


def statics(limb, groups, lines):
    """Section 3: net reflex torque at the NBP and stiffness diagonal per set-point rule."""
    a0 = float(jax.nn.sigmoid(4.0))
    lines += [f"Reflex alone at the NBP, {limb.name} (model DoFs {', '.join(limb.table.model_joint)}):", "",
              "| config | net torque at the NBP (N·m) | stiffness diagonal (N·m/rad) |", "|---|---|---|"]
    for name, g in groups.items():
        p = jax.tree.map(lambda x: x[0], g.params)
        l0 = np.asarray(p.l0, np.float64)
        q0 = limb.target_qpos[limb.free_qadr]
        net, _ = reflex_torque(limb, l0, p.fcm, a0, q0)
        k = reflex_stiffness(limb, l0, p.fcm, a0)
        lines.append(f"| {name} | {_fmt(net)} | {_fmt(np.diag(k), 1)} |")
    lines.append("")


def holds(limb, groups, seed, n, lines):
    """Section 4: reflex-only holds from the NBP and from tuning postures (judged at 2 s, and all five at 4 s)."""
    lines += [f"Reflex-only hold, {limb.name}, zero weights ({n} postures from tuning seed {seed}); held at 2 s, as in "
              "the task, and the fraction holding all five at 2 s and after a longer 4-s hold:", "",
              "| config | start | held per joint at 2 s (" + " ".join(limb.codes) + ") | mean held | median error (°) |"
              " all five at 2 s / 4 s |", "|---|---|---|---|---|---|"]
    for name, g in groups.items():
        env = PostureEnv(limb, make_backend(limb, "native"), n_envs=n)
        agent = AgentSpec(g.agent.module, g.agent.config)
        p = jax.tree.map(lambda x: x[0], g.params)
        st = g.agent.module.init(g.agent.config, jax.random.PRNGKey(0), n)
        roll = jax.jit(make_rollout(env, agent, seconds=4.0))
        tgt = np.asarray(p.target)
        two = int(round(2.0 / env.control_dt)) - 1
        for start, p0 in (("NBP", jnp.tile(p.target[None], (n, 1))), ("random", eval_postures(env, p, seed, n))):
            _, (ang, _) = roll(p, st, p0, jax.random.PRNGKey(seed))
            err, err4 = np.asarray(ang)[two] - tgt, np.asarray(ang)[-1] - tgt
            held = np.abs(err) <= 5.0
            all4 = (np.abs(err4) <= 5.0).all(1).mean()
            lines.append(f"| {name} | {start} | {' '.join(f'{x:.2f}' for x in held.mean(0))} | "
                         f"{held.sum(1).mean():.2f} | {_fmt(np.median(err, 0), 1)} | {held.all(1).mean():.2f} / "
                         f"{all4:.2f} |")
    lines.append("")


def spare_capacity(limb, paper_deg, j: int, tol: float = 0.02) -> float:
    """Largest extra torque (N·m, model + direction of DoF ``j``) muscles can add at a posture with the others held."""
    from scipy.optimize import lsq_linear

    from musclerl.analysis.diagnosis import holding_load

    at = dataclasses.replace(limb)
    object.__setattr__(at, "target_qpos", np.asarray(limb.paper_to_qpos(paper_deg), np.float64))
    h = holding_load(at)
    p = h["per_muscle"].T

    def ok(extra):
        b = h["required"].copy()
        b[j] += extra
        return float(np.abs(p @ lsq_linear(p, b, bounds=(0.0, 1.0)).x - b).max()) <= tol

    if not ok(0.0):
        return 0.0
    lo, hi = 0.0, float(np.clip(p[j], 0, None).sum())
    for _ in range(16):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


def elw_curve(limb, groups, lines):
    """Section 5: static pro_sup torque along ELW with the reflex (other joints at the NBP), sessions 3 and 4."""
    a0 = float(jax.nn.sigmoid(4.0))
    ps = [jax.tree.map(lambda x: x[0], groups[k].params) for k in (S3, S4)]
    j = limb.codes.index("ELW")
    lines += ["ELW static torque with the reflex alone (+ presses into full pronation, the limit the target sits "
              "on), for the session-3 (`balanced`) and session-4 (`restoring`) presets, and the most pronating torque "
              "*any* activations in [0, 1] can add beyond the load while every other DoF stays balanced (bisection "
              "on a constrained least squares):", "",
              "| ELW (paper °) | reflex torque, session 3 (N·m) | reflex torque, session 4 (N·m) | "
              "spare pronation capacity (N·m) |", "|---|---|---|---|"]
    for elw in (0, 5, 10, 15, 20, 25, 30, 40, 50, 60, 80, 120, 170):
        paper = np.asarray(limb.table.target, np.float64).copy()
        paper[j] = elw
        q = np.asarray(limb.paper_to_qpos(paper), np.float64)[limb.free_qadr]
        tau = [reflex_torque(limb, np.asarray(p.l0, np.float64), p.fcm, a0, q)[0][j] for p in ps]
        lines.append(f"| {elw} | {tau[0]:+.3f} | {tau[1]:+.3f} | {spare_capacity(limb, paper, j):.2f} |")
    lines.append("")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=1, help="tuning evaluation seed for the random postures")
    ap.add_argument("--postures", type=int, default=32)
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args(argv)
    if a.postures < 1:
        print("error: --postures must be >= 1", file=sys.stderr)
        return 2
    enable_compilation_cache()
    lines = ["# Why ELW, KNW and HPU are not held (issue 7, sessions 3 and 4)", "",
             f"Generated by `python scripts/diagnose_joints.py` (tuning seed {a.seed}).", ""]
    for limb_name in HARD:
        groups = {}
        for name, over in CONFIGS.items():
            v = preset("improved", **over)
            groups[name] = build_groups((limb_name,), ("ngn",), ("ml",), (v.ml_variant,), "native", variant=v)[0]
        limb = next(iter(groups.values())).env.limb
        geometry(limb, lines)
        statics(limb, groups, lines)
        holds(limb, groups, a.seed, a.postures, lines)
        if limb_name == "right_arm":
            elw_curve(limb, groups, lines)
    text = "\n".join(lines)
    print(text)
    if a.out:
        a.out.parent.mkdir(parents=True, exist_ok=True)
        a.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
