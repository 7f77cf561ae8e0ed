"""Choose the physics substep: integration error of the limb models against a fine-step reference.

For each limb, 8 random initial postures (uniform in the joint-motion table's ``sample_range``, fixed
seed) are simulated for 2.0 s with plain MuJoCo C (``mj_step`` loop, float64, one ``MjData``), under
two excitation patterns: a fixed random constant excitation per muscle in [0, 0.3] and zero
excitation (passive, under gravity). The reference is ``dt = 0.0005 s`` with the Euler integrator
(the models' default; ``--ref-integrator rk4`` for a more accurate one); each candidate ``dt`` (and
integrator) is compared with it on the five free joint angles (model convention, degrees) sampled
every 0.01 s. A run *diverged* when its state went
non-finite or MuJoCo raised an instability warning (``d.warning[mjWARN_BADQACC/BADQPOS/BADQVEL]``,
after which MuJoCo silently resets the data).

Rule: the recommended substep is the largest dt whose max error stays under ``--tol`` (0.5 deg)
with no divergence, for every limb.

Run (about a minute on a 2-core CPU)::

    python benchmarks/substep.py                       # prints the Markdown table
    python benchmarks/substep.py --append-results benchmarks/RESULTS.md
"""

from __future__ import annotations

import argparse
import copy
import datetime
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
from common import machine

from musclerl.jaxsetup import enable_compilation_cache

enable_compilation_cache()

from musclerl.limbs import load_limb  # noqa: E402

INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}
UNSTABLE = (
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
)
SAMPLE_DT = 0.01


def simulate(
    model: mujoco.MjModel, qpos0: np.ndarray, ctrl: np.ndarray, free_qadr: np.ndarray, duration: float
):
    """Plain ``mj_step`` loop from rest at ``qpos0``; returns (free angles (T, 5) deg, diverged, warnings)."""
    dt = model.opt.timestep
    every = round(SAMPLE_DT / dt)
    n_samples = round(duration / SAMPLE_DT)
    d = mujoco.MjData(model)
    d.qpos[:] = qpos0
    d.ctrl[:] = ctrl
    out = np.empty((n_samples, len(free_qadr)))
    finite = True
    for k in range(n_samples):
        for _ in range(every):
            mujoco.mj_step(model, d)
        out[k] = d.qpos[free_qadr]
        finite = finite and bool(np.all(np.isfinite(d.qpos)) and np.all(np.isfinite(d.qvel)))
    warnings = {
        mujoco.mjtWarning(i).name: int(d.warning[i].number)
        for i in range(len(d.warning))
        if d.warning[i].number
    }
    unstable = any(d.warning[int(w)].number for w in UNSTABLE)
    return np.rad2deg(out), (not finite) or unstable, warnings


def model_for(limb: str, dt: float, integrator: str) -> tuple[mujoco.MjModel, object]:
    """The limb model at substep ``dt`` with ``integrator`` (a copy when the option changes)."""
    L = load_limb(limb, "all", timestep=dt)
    m = L.model
    if m.opt.integrator != INTEGRATORS[integrator]:
        m = copy.deepcopy(m)
        m.opt.integrator = INTEGRATORS[integrator]
    return m, L


def run_limb(
    limb: str,
    dts: list[float],
    integrators: list[str],
    n_postures: int,
    seed: int,
    duration: float,
    ref_dt: float,
    ref_integrator: str = "euler",
):
    """Error rows for one limb: one per (integrator, dt), all against ``ref_integrator`` at ``ref_dt``."""
    L = load_limb(limb, "all", timestep=ref_dt)
    rng = np.random.default_rng(seed)
    lo, hi = L.table.sample_range[:, 0], L.table.sample_range[:, 1]
    paper = rng.uniform(lo, hi, size=(n_postures, L.n_joints))
    qpos = np.asarray(L.paper_to_qpos(paper), np.float64)
    active = rng.uniform(0.0, 0.3, size=L.n_muscles)
    patterns = {"active": active, "passive": np.zeros(L.n_muscles)}
    runs = [(p, name, c) for p in range(n_postures) for name, c in patterns.items()]

    def trajectories(m):
        t0 = time.perf_counter()
        res = [simulate(m, qpos[p], c, L.free_qadr, duration) for p, _, c in runs]
        return res, time.perf_counter() - t0

    ref_model, _ = model_for(limb, ref_dt, ref_integrator)
    ref, ref_s = trajectories(ref_model)
    if any(r[1] for r in ref):
        print(f"WARNING: the {limb} reference run diverged: {[r[2] for r in ref if r[1]]}", file=sys.stderr)
    rows = []
    configs = [(integ, dt) for integ in integrators for dt in dts]
    configs = [(i, dt) for i, dt in configs if dt != ref_dt]
    # Agreement of the other integrators (and of the models' Euler) with the reference at the fine step.
    configs += [(i, ref_dt) for i in dict.fromkeys(["euler", *integrators]) if i != ref_integrator]
    for integ, dt in configs:
        m, _ = model_for(limb, dt, integ)
        res, secs = trajectories(m)
        err = np.stack([np.abs(r[0] - ref_r[0]) for r, ref_r in zip(res, ref, strict=True)])  # (R, T, 5)
        # Steady error where the reference itself is well-defined: diverged runs are reported separately.
        per_run_max = err.reshape(len(runs), -1).max(axis=1)
        worst = int(np.argmax(per_run_max))
        worst_joint = L.codes[int(np.argmax(err[worst].max(axis=0)))]
        by_pattern = {
            name: float(err[[i for i, r in enumerate(runs) if r[1] == name]].max()) for name in patterns
        }
        diverged = [i for i, r in enumerate(res) if r[1]]
        warn = {}
        for r in res:
            for k, v in r[2].items():
                warn[k] = warn.get(k, 0) + v
        rows.append(
            dict(
                limb=limb,
                integrator=integ,
                dt=dt,
                max=float(err.max()),
                median=float(np.median(err)),
                p95=float(np.percentile(err, 95)),
                max_active=by_pattern["active"],
                max_passive=by_pattern["passive"],
                worst=f"{worst_joint} (posture {runs[worst][0]}, {runs[worst][1]})",
                n_diverged=len(diverged),
                n_runs=len(runs),
                warnings=warn,
                seconds=secs,
                ref_seconds=ref_s,
                steps_per_s=len(runs) * round(duration / dt) / secs,
            )
        )
    return rows


def markdown(rows, tol: float) -> str:
    head = (
        "| limb | integrator | dt (s) | max err (deg) | median err (deg) | p95 (deg) "
        "| max active / passive (deg) "
        "| worst run | diverged | MuJoCo warnings | pass (< {tol}°) |"
    ).replace("{tol}", f"{tol:g}")
    lines = [head, "|" + "---|" * 11]
    for r in rows:
        ok = r["max"] < tol and r["n_diverged"] == 0
        warn = ", ".join(f"{k.removeprefix('mjWARN_')}×{v}" for k, v in r["warnings"].items()) or "none"
        lines.append(
            f"| {r['limb']} | {r['integrator']} | {r['dt']:g} | {r['max']:.3f} | {r['median']:.4f} "
            f"| {r['p95']:.3f} | {r['max_active']:.3f} / {r['max_passive']:.3f} | {r['worst']} "
            f"| {r['n_diverged']}/{r['n_runs']} "
            f"| {warn} | {'yes' if ok else 'no'} |"
        )
    return "\n".join(lines)


def recommend(rows, tol: float, ref_dt: float) -> dict[str, float | None]:
    """Largest dt (> ref) per integrator that passes for every limb, or None."""
    out = {}
    for integ in dict.fromkeys(r["integrator"] for r in rows):
        dts = sorted({r["dt"] for r in rows if r["integrator"] == integ and r["dt"] > ref_dt}, reverse=True)
        out[integ] = next(
            (
                dt
                for dt in dts
                if all(
                    r["max"] < tol and r["n_diverged"] == 0
                    for r in rows
                    if r["integrator"] == integ and r["dt"] == dt
                )
            ),
            None,
        )
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--limbs", nargs="+", default=["right_arm", "right_leg"])
    ap.add_argument("--dts", nargs="+", type=float, default=[0.002, 0.005, 0.01])
    ap.add_argument(
        "--integrators", nargs="+", default=["euler", "implicitfast", "rk4"], choices=list(INTEGRATORS)
    )
    ap.add_argument("--ref-dt", type=float, default=0.0005)
    ap.add_argument("--ref-integrator", default="euler", choices=list(INTEGRATORS))
    ap.add_argument("--postures", type=int, default=8)
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--tol", type=float, default=0.5, help="max abs joint-angle error allowed, degrees")
    ap.add_argument(
        "--append-results", type=Path, default=None, help="append the section to this Markdown file"
    )
    args = ap.parse_args(argv)

    rows = []
    for limb in args.limbs:
        rows += run_limb(
            limb,
            args.dts,
            args.integrators,
            args.postures,
            args.seed,
            args.duration,
            args.ref_dt,
            args.ref_integrator,
        )
    table = markdown(rows, args.tol)
    rec = recommend(rows, args.tol, args.ref_dt)
    rec_txt = "; ".join(f"{k}: {f'{v:g} s' if v else 'none passes'}" for k, v in rec.items())
    speed = "; ".join(
        f"{r['limb']} {r['integrator']} dt={r['dt']:g}: {r['steps_per_s']:,.0f}"
        for r in rows
        if r["dt"] == min(args.dts)
    )
    cmd = "python " + " ".join(["benchmarks/substep.py", *(argv if argv is not None else sys.argv[1:])])
    section = "\n".join(
        [
            "## Physics substep (benchmarks/substep.py)",
            "",
            f"- Command: `{cmd}`",
            f"- Machine: {machine()}; MuJoCo {mujoco.__version__}; date {datetime.date.today().isoformat()}",
            f"- {args.postures} postures (uniform in sample_range, seed {args.seed}) × 2 excitations "
            f"(constant U[0, 0.3] per muscle, and zero = passive), {args.duration:g} s, errors of the 5 free "
            "joint angles "
            f"(model convention, deg) every 0.01 s against {args.ref_integrator} at dt = {args.ref_dt:g} s.",
            "",
            table,
            "",
            f"Largest dt with max error < {args.tol:g}° and no divergence on every limb — {rec_txt}.",
            f"(Bare mj_step steps/s at the smallest candidate dt: {speed}.)",
            "",
        ]
    )
    print(section)
    if args.append_results:
        with open(args.append_results, "a") as f:
            f.write("\n" + section)
    return rows


if __name__ == "__main__":
    main()
