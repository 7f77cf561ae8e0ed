"""Physics throughput of the backends inside a jitted ``lax.scan``, against a bare MuJoCo C loop.

For each limb, backend and batch size B, a ``jax.jit``-ed ``lax.scan`` over ``--steps`` control steps
of ``backend.step`` (constant random excitation, random initial postures) is compiled once (the
compile time is reported; with the persistent compilation cache on, a second run hits the cache)
and run ``--repeats`` times (``block_until_ready``). Throughput is counted in *useful* physics
steps: ``B * steps * n_substeps / seconds``. In the same run, interleaved with every timed repeat, a bare
single-thread ``mj_step`` loop (one ``MjData``, ctrl set, same compiled model) runs the same number
of physics steps as one batch-1 scan; the reported ratio is median(backend) / median(bare).

Target: native at B = 64 >= 1.6x the bare loop (a 2-core machine allows at most 2x).

``--profile`` additionally times one native control step in the host function alone and inside the
jitted scan, which isolates the ``pure_callback`` boundary's cost.

Run::

    python benchmarks/throughput.py                                   # native + mjx, all limbs
    python benchmarks/throughput.py --backends native --batches 1 16 64 256 --profile
    python benchmarks/throughput.py --out /tmp/throughput.json --append-results benchmarks/RESULTS.md
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import datetime
import json
import sys
import time
from pathlib import Path

from musclerl.jaxsetup import enable_compilation_cache

enable_compilation_cache()

import jax  # noqa: E402
import jax.numpy as jnp  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402
from common import machine  # noqa: E402

from musclerl.limbs import load_limb  # noqa: E402
from musclerl.physics import make_backend  # noqa: E402

INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}


def limb_for(name: str, timestep: float, integrator: str):
    """The limb at ``timestep``; with another integrator, a copy whose model has it set."""
    L = load_limb(name, "all", timestep=timestep)
    if L.model.opt.integrator != INTEGRATORS[integrator]:
        m = copy.deepcopy(L.model)
        m.opt.integrator = INTEGRATORS[integrator]
        L = dataclasses.replace(L, model=m)
    return L


def inputs(L, batch: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    lo, hi = L.table.sample_range[:, 0], L.table.sample_range[:, 1]
    qpos = np.asarray(L.paper_to_qpos(rng.uniform(lo, hi, size=(batch, L.n_joints))), np.float32)
    ctrl = rng.uniform(0.0, 0.5, size=(batch, L.n_muscles)).astype(np.float32)
    return qpos, ctrl


class Bare:
    """Single-thread ``mj_step`` loop on one MjData, restarted from the same state each run."""

    def __init__(self, model, qpos, ctrl):
        self.m, self.d = model, mujoco.MjData(model)
        self.qpos, self.ctrl = np.asarray(qpos, np.float64), np.asarray(ctrl, np.float64)

    def run(self, nstep: int) -> float:
        m, d = self.m, self.d
        mujoco.mj_resetData(m, d)
        d.qpos[:], d.ctrl[:] = self.qpos, self.ctrl
        step = mujoco.mj_step
        t0 = time.perf_counter()
        for _ in range(nstep):
            step(m, d)
        return time.perf_counter() - t0


def bench(L, backend: str, batch: int, steps: int, repeats: int) -> dict:
    be = make_backend(L, backend)
    n_sub = be.n_substeps
    qpos, ctrl = inputs(L, batch)
    bare = Bare(L.model, qpos[0], ctrl[0])
    u = jnp.asarray(ctrl)

    @jax.jit
    def rollout(state, u):
        return jax.lax.scan(lambda s, _: (be.step(s, u), None), state, None, length=steps)[0]

    st = jax.block_until_ready(be.init(jnp.asarray(qpos)))
    t0 = time.perf_counter()
    compiled = rollout.lower(st, u).compile()
    compile_s = time.perf_counter() - t0
    out = jax.block_until_ready(compiled(st, u))  # warm-up (thread pool, first callback)
    n_nan = int(np.sum(~np.isfinite(np.asarray(out.qpos)).any(-1)))
    secs, bare_secs = [], []
    n_phys = steps * n_sub
    for _ in range(repeats):
        bare_secs.append(bare.run(n_phys))
        t0 = time.perf_counter()
        jax.block_until_ready(compiled(st, u))
        secs.append(time.perf_counter() - t0)
    med, bare_med = float(np.median(secs)), float(np.median(bare_secs))
    sps, bare_sps = batch * n_phys / med, n_phys / bare_med
    return dict(
        limb=L.name,
        backend=backend,
        batch=batch,
        steps=steps,
        n_substeps=n_sub,
        timestep=float(L.model.opt.timestep),
        integrator=int(L.model.opt.integrator),
        compile_s=compile_s,
        seconds=secs,
        bare_seconds=bare_secs,
        steps_per_s=sps,
        bare_steps_per_s=bare_sps,
        ratio=sps / bare_sps,
        diverged_envs=n_nan,
        nthread=getattr(be, "nthread", None),
    )


def _median_time(fn, repeats: int) -> float:
    fn()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def profile_native(L, batch: int, calls: int, repeats: int) -> list[tuple[str, float]]:
    """Split one native control step at ``batch``: host function alone vs inside a jitted scan (s)."""
    be = make_backend(L, "native")
    qpos, ctrl = inputs(L, batch)
    st = be.init(jnp.asarray(qpos))
    state = [np.asarray(x) for x in (st.qpos, st.qvel, st.act, st.time)]
    u = np.asarray(ctrl, np.float32)

    def host():
        nonlocal state
        q, v, a, _, t = be._host(*state, u, advance=True)
        state = [q, v, a, t]

    @jax.jit
    def scan(st):
        return jax.lax.scan(lambda s, _: (be.step(s, jnp.asarray(u)), None), st, None, length=calls)[0]

    jax.block_until_ready(scan(st))
    t_host = _median_time(lambda: [host() for _ in range(calls)], repeats) / calls
    t_scan = _median_time(lambda: jax.block_until_ready(scan(st)), repeats) / calls
    return [
        ("host function alone (n_substeps physics steps per env, thread pool)", t_host),
        ("inside a jitted lax.scan (adds the pure_callback boundary)", t_scan),
    ]


def markdown(rows) -> str:
    lines = [
        "| limb | backend | B | ctrl steps | n_sub | compile (s) | median (s) | physics steps/s "
        "| bare 1-thread steps/s | ratio | diverged envs |",
        "|" + "---|" * 11,
    ]
    for r in rows:
        lines.append(
            f"| {r['limb']} | {r['backend']} | {r['batch']} | {r['steps']} | {r['n_substeps']} "
            f"| {r['compile_s']:.1f} | {np.median(r['seconds']):.3f} | {r['steps_per_s']:,.0f} "
            f"| {r['bare_steps_per_s']:,.0f} | {r['ratio']:.2f}x | {r['diverged_envs']} |"
        )
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--limbs", nargs="+", default=["right_arm", "right_leg"])
    ap.add_argument("--backends", nargs="+", default=["native", "mjx"])
    ap.add_argument("--batches", nargs="+", type=int, default=[1, 16, 64, 256])
    ap.add_argument("--steps", type=int, default=100, help="control steps per timed scan")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument(
        "--mjx-batches", nargs="+", type=int, default=[1, 16], help="batches for mjx (slow on CPU)"
    )
    ap.add_argument("--mjx-steps", type=int, default=20, help="control steps per scan for mjx")
    ap.add_argument("--timestep", type=float, default=0.005, help="physics substep (s)")
    ap.add_argument("--integrator", default="euler", choices=list(INTEGRATORS))
    ap.add_argument("--target-batch", type=int, default=64)
    ap.add_argument("--target", type=float, default=1.6)
    ap.add_argument(
        "--profile", action="store_true", help="split the native callback's time at --target-batch"
    )
    ap.add_argument("--out", type=Path, default=None, help="write all measurements as JSON")
    ap.add_argument(
        "--append-results", type=Path, default=None, help="append the section to this Markdown file"
    )
    args = ap.parse_args(argv)

    rows, profiles = [], {}
    for limb in args.limbs:
        L = limb_for(limb, args.timestep, args.integrator)
        for backend in args.backends:
            mjx = backend != "native"
            for batch in args.mjx_batches if mjx else args.batches:
                r = bench(L, backend, batch, args.mjx_steps if mjx else args.steps, args.repeats)
                print(
                    f"{limb} {backend} B={batch}: {r['steps_per_s']:,.0f} steps/s, "
                    f"bare {r['bare_steps_per_s']:,.0f}"
                    f", ratio {r['ratio']:.2f}x, compile {r['compile_s']:.1f} s",
                    file=sys.stderr,
                    flush=True,
                )
                rows.append(r)
        if args.profile and "native" in args.backends:
            profiles[limb] = profile_native(L, args.target_batch, calls=20, repeats=args.repeats)

    cmd = "python " + " ".join(["benchmarks/throughput.py", *(argv if argv is not None else sys.argv[1:])])
    verdict = []
    for r in rows:
        if r["backend"] == "native" and r["batch"] == args.target_batch:
            ok = "meets" if r["ratio"] >= args.target else "MISSES"
            verdict.append(
                f"{r['limb']}: native@{args.target_batch} = {r['ratio']:.2f}x bare ({ok} {args.target:g}x)"
            )
    parts = [
        "## Physics throughput (benchmarks/throughput.py)",
        "",
        f"- Command: `{cmd}`",
        f"- Machine: {machine()}, no GPU; JAX {jax.__version__} ({jax.default_backend()}), MuJoCo "
        f"{mujoco.__version__}; date {datetime.date.today().isoformat()}",
        f"- Substep {args.timestep:g} s ({args.integrator}); "
        "physics steps/s = B x ctrl steps x n_sub / median "
        f"of {args.repeats} runs; bare = single-thread mj_step loop, timed interleaved with each run.",
        "",
        markdown(rows),
        "",
        "Target: " + ("; ".join(verdict) if verdict else "(native at the target batch not measured)") + ".",
        "",
    ]
    for limb, prof in profiles.items():
        parts += [
            f"Native callback profile, {limb}, B = {args.target_batch} (ms per control step):",
            "",
            "| part | ms |",
            "|---|---|",
        ]
        parts += [f"| {name} | {1e3 * s:.2f} |" for name, s in prof]
        parts.append("")
    section = "\n".join(parts)
    print(section)
    if args.out:
        args.out.write_text(
            json.dumps(dict(rows=rows, profiles=profiles, command=cmd, machine=machine()), indent=1)
        )
    if args.append_results:
        with open(args.append_results, "a") as f:
            f.write("\n" + section)
    return rows


if __name__ == "__main__":
    main()
