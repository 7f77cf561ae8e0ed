"""Checks made before anything compiles: arguments, the run directory, and the run's memory and disk.

``check(args) -> Estimate`` raises ``ValueError`` naming the problem (a bad or conflicting option, an
output directory that holds another run, a checkpoint that does not belong to this configuration, or
a run that would not fit in memory or on disk); the CLI prints it and exits with code 2, having
written nothing. Apart from building the limb models and the shapes of one learner's state
(``jax.eval_shape``: traced, never compiled), nothing runs.

The estimate (bytes): ``state`` = every learner's carry (agent state, replay buffer, kept time
histories), from the shapes; ``logs`` = the per-trial logs (trials x envs); ``scan`` = one trial's
stacked step outputs. Memory = ``BASE_MEMORY`` + ``GROUP_MEMORY`` per (limb, algorithm) group (the
process with JAX, XLA and MuJoCo loaded and each group's graph compiled) + 4 x state + 3 x logs + scan
(carry in and out of the jitted chunk, the host copy, the checkpoint being serialized). The two
constants cover, with margin, the peak RSS measured by ``benchmarks/memory.py`` on a shared 2-core
machine (1 group: 806-837 MiB; the default 4 groups, 12 conditions x 3 seeds: 1,413-1,471 MiB; see
benchmarks/RESULTS.md). Disk = 3
checkpoints (orbax keeps 2, plus the one being written) of state + logs, plus the report files: an upper
bound, since orbax compresses (an empty replay buffer takes almost nothing).
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path

BASE_MEMORY = 896 * 2**20  # bytes, plus GROUP_MEMORY per group: fitted to benchmarks/memory.py (RESULTS.md)
GROUP_MEMORY = 64 * 2**20
CKPT_OVERHEAD = 64 * 2**10  # bytes of orbax metadata per checkpoint (measured: ~20 KiB for one group)
METRICS_ROW = 300  # bytes per metrics.jsonl line (condition, seed, trial)
FIGURE = 400 * 2**10  # bytes per figure, PNG + SVG
SEED_MAX = 2**32 - 1


@dataclass(frozen=True)
class Estimate:
    """Estimated peak memory and disk of a run, in bytes, with what is available (None: unknown)."""

    state: int
    logs: int
    scan: int
    memory: int
    disk: int
    memory_available: int | None
    disk_available: int | None

    def header(self) -> str:
        """One line for the run's header, sizes in MiB."""
        def mib(x):
            return "?" if x is None else f"{x / 2**20:,.2f} MiB"

        return (f"musclerl: estimated peak memory {mib(self.memory)} (available {mib(self.memory_available)}), "
                f"disk {mib(self.disk)} (free {mib(self.disk_available)}); learner state {mib(self.state)}, "
                f"logs {mib(self.logs)}")


def available_memory() -> int | None:
    """Bytes this process may still allocate: ``MemAvailable`` from /proc/meminfo, lowered to the cgroup's
    remaining limit (``memory.max - memory.current``, cgroup v2) inside a limited container; None if unknown."""
    avail = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                avail = int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        cg = Path("/sys/fs/cgroup")
        limit = (cg / "memory.max").read_text().strip()
        if limit != "max":
            left = int(limit) - int((cg / "memory.current").read_text())
            avail = left if avail is None else min(avail, left)
    except (OSError, ValueError):
        pass
    return avail


def available_disk(out: Path) -> int:
    """Free bytes on the file system that will hold ``out`` (its nearest existing ancestor)."""
    p = Path(out).resolve()
    while not p.exists():
        p = p.parent
    return shutil.disk_usage(p).free


def check_arguments(args) -> None:
    """What ``Args.validate`` does not check: repeated values and the seed's range."""
    for name in ("limbs", "algorithms", "fcms", "ml_variants"):
        values = list(getattr(args, name) or ())
        dup = sorted({v for v in values if values.count(v) > 1})
        if dup:
            raise ValueError(f"--{name.replace('_', '-')}: {dup[0]!r} is given more than once")
    if not 0 <= args.seed <= SEED_MAX:
        raise ValueError(f"--seed must be in [0, {SEED_MAX}], got {args.seed}")


def check_out(args, defaults: dict) -> None:
    """The run directory: --overwrite only replaces a run directory; --resume needs this run's checkpoint."""
    from . import checkpoint

    out = Path(args.out)
    if args.overwrite and out.is_dir() and any(out.iterdir()):
        if not ((out / "config.json").exists() or (out / "checkpoints").is_dir()):
            raise ValueError(f"--overwrite: {out} is not a musclerl run directory (no config.json or "
                             "checkpoints/); refusing to delete it")
    if args.resume:
        try:
            checkpoint.check_config(out / "checkpoints", args.run_config(), defaults)
        except checkpoint.CheckpointError as e:
            raise ValueError(f"--resume: {e}") from e


def estimate(args) -> Estimate:
    """Memory and disk the run needs (see the module docstring), from the shapes of one learner's state."""
    import jax
    import numpy as np

    from .sweep import build_groups
    from .train import make_train

    groups = build_groups(args.limbs, args.algorithms, args.fcms, args.resolved_ml_variants(), args.backend,
                          args.envs_per_learner, variant=args.variant(), timestep=args.timestep,
                          integrator=args.integrator)
    state = logs = scan = 0
    n_figures = 1
    for g in groups:
        n = len(g.conditions) * args.seeds
        fns = make_train(g.env, g.agent, args.trials, progress=None)
        one = jax.eval_shape(fns.init, jax.random.PRNGKey(0), jax.tree.map(lambda x: x[0], g.params))
        shared = getattr(g.agent.module, "learner_axes", None)  # fields one copy of which serves all learners
        axes = jax.tree.leaves(one.replace(agent=shared(one.agent)) if shared else jax.tree.map(lambda _: 0, one),
                               is_leaf=lambda x: x is None)
        for x, ax in zip(jax.tree.leaves(one), axes, strict=True):
            state += (1 if ax is None else n) * int(np.prod(x.shape)) * x.dtype.itemsize
        e, j, m = g.env.n_envs, g.env.n_joints, g.env.n_muscles
        logs += n * args.trials * e * 4 * (j + 4)  # final_angle (J) + stabilized, strict, ret, nan_resets
        scan += n * g.env.trial_steps * e * 4 * (j + m)
        n_figures += 1 + len(g.conditions)
    n_learners = sum(len(g.conditions) for g in groups) * args.seeds
    memory = int(BASE_MEMORY + GROUP_MEMORY * len(groups) + 4 * state + 3 * logs + scan)
    disk = int(3 * (state + logs + CKPT_OVERHEAD) + n_learners * args.trials * METRICS_ROW + state
               + n_figures * FIGURE)
    return Estimate(state, logs, scan, memory, disk, available_memory(), available_disk(args.out))


def check_resources(est: Estimate) -> None:
    """Raise ValueError when the estimate exceeds the available memory or free disk."""
    gib = 2**30
    if est.memory_available is not None and est.memory > est.memory_available:
        raise ValueError(f"the run needs about {est.memory / gib:.2f} GiB of memory (learner state "
                         f"{est.state / gib:.2f} GiB, logs {est.logs / gib:.2f} GiB) but only "
                         f"{est.memory_available / gib:.2f} GiB is available (MemAvailable); "
                         "use fewer --seeds, --trials, --envs-per-learner or conditions")
    if est.disk_available is not None and est.disk > est.disk_available:
        raise ValueError(f"the run needs about {est.disk / gib:.2f} GiB of disk (3 checkpoints and the report) "
                         f"but only {est.disk_available / gib:.2f} GiB is free on the file system of --out")


def check(args, defaults: dict | None = None) -> Estimate:
    """All preflight checks for ``args`` (already ``validate()``-d); returns the resource estimate."""
    check_arguments(args)
    check_out(args, defaults if defaults is not None else json.loads(json.dumps(type(args)().run_config())))
    est = estimate(args)
    check_resources(est)
    return est
