"""``scripts/train.py`` / ``musclerl-train``: run the Table 2 sweep and write the run directory."""

from __future__ import annotations

import csv
import dataclasses
import json
import platform
import subprocess
import sys
import time
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path

from .limbs import LIMBS
from .physics import BACKENDS

PAPER_TABLE2 = {  # (limb, algorithm, fcm) -> stabilized joint motions at trials 1, 2, 3, 20, 300
    ("right_arm", "ngn", "ml"): (3, 5, 5, 5, 5), ("right_arm", "ngn", "ja"): (1, 0, 1, 1, 0),
    ("right_arm", "ngn", "none"): (0, 1, 0, 1, 1), ("right_arm", "ddpg", "ml"): (1, 1, 4, 2, 4),
    ("right_arm", "ddpg", "ja"): (1, 0, 1, 0, 1), ("right_arm", "ddpg", "none"): (1, 0, 0, 1, 0),
    ("right_leg", "ngn", "ml"): (3, 4, 3, 0, 4), ("right_leg", "ngn", "ja"): (2, 2, 1, 1, 2),
    ("right_leg", "ngn", "none"): (0, 0, 0, 0, 0), ("right_leg", "ddpg", "ml"): (3, 1, 1, 0, 4),
    ("right_leg", "ddpg", "ja"): (1, 1, 2, 1, 2), ("right_leg", "ddpg", "none"): (1, 0, 0, 0, 0),
}
REPORTED = (1, 2, 3, 20, 300)


@dataclass
class Args:
    """Train ACRL-NGN / DDPG / TD3 with feedback control models on the myo-sim arm and leg."""

    limbs: tuple[str, ...] = ("right_arm", "right_leg")
    """Limbs to train: right_arm, right_leg."""
    algorithms: tuple[str, ...] = ("ngn", "ddpg")
    """Algorithms: ngn (ACRL-NGN), ddpg, td3."""
    fcms: tuple[str, ...] = ("ml", "ja", "none")
    """Feedback control models: ml (muscle length), ja (joint angle), none."""
    ml_variants: tuple[str, ...] = ("printed", "reflex")
    """FCM-ML variants (SPEC 2): printed = sig(-500 dl + 5), reflex = sig(500 dl - 5)."""
    seeds: int = 4
    """Independent learners per condition."""
    trials: int = 300
    """Trials (2-s episodes from random postures) per learner."""
    envs_per_learner: int = 1
    """Parallel initial postures feeding one learner (1 as in the paper)."""
    backend: str = "auto"
    """Physics backend: auto, native (MuJoCo C), mjx, warp."""
    seed: int = 0
    """Master PRNG seed; condition i, learner s uses fold_in(seed, i) split into seeds."""
    out: Path = Path("runs/table2")
    """Run directory (must be new, or hold this run's checkpoints with --resume)."""
    overwrite: bool = False
    """Replace an existing run directory."""
    resume: bool = False
    """Continue the run in --out from its newest checkpoint (same configuration required)."""
    checkpoint_every: int = 50
    """Trials between checkpoints (orbax, atomic) under <out>/checkpoints."""

    def run_config(self) -> dict:
        """The arguments that determine the results (what a checkpoint must match)."""
        skip = {"out", "overwrite", "resume", "checkpoint_every"}
        return {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(self).items()
                if k not in skip}

    def validate(self) -> None:
        """Raise ValueError naming the first bad argument (before anything compiles)."""
        from .sweep import ALGORITHMS, FCMS

        def check(name, values, known):
            if not values:
                raise ValueError(f"--{name.replace('_', '-')} needs at least one value")
            for v in values:
                if v not in known:
                    raise ValueError(f"--{name.replace('_', '-')}: unknown value {v!r}; known: {list(known)}")

        check("limbs", self.limbs, LIMBS)
        check("algorithms", self.algorithms, ALGORITHMS)
        check("fcms", self.fcms, FCMS)
        check("ml_variants", self.ml_variants, ("printed", "reflex"))
        for name in ("seeds", "trials", "envs_per_learner", "checkpoint_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"--{name.replace('_', '-')} must be >= 1, got {getattr(self, name)}")
        if self.backend not in BACKENDS:
            raise ValueError(f"--backend: unknown value {self.backend!r}; known: {list(BACKENDS)}")
        if self.resume and self.overwrite:
            raise ValueError("--resume and --overwrite conflict: resuming keeps the run directory")
        if self.resume and not (self.out / "checkpoints").exists():
            raise ValueError(f"--resume: {self.out} holds no checkpoints")
        if self.out.exists() and not self.out.is_dir():
            raise ValueError(f"--out: {self.out} is not a directory")
        if self.out.exists() and any(self.out.iterdir()) and not (self.overwrite or self.resume):
            raise ValueError(f"--out: {self.out} already holds a run; pass --resume, --overwrite or another directory")


def _versions() -> dict:
    pk = ("jax", "jaxlib", "mujoco", "mujoco-mjx", "myo-sim", "flax", "optax", "orbax-checkpoint", "brax", "numpy")
    out = {p: metadata.version(p) for p in pk}
    out["python"] = platform.python_version()
    try:
        out["git_commit"] = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                                           cwd=Path(__file__).parent, check=False).stdout.strip() or None
    except OSError:
        out["git_commit"] = None
    return out


def write_results(args: Args, groups, results, wall: float) -> None:
    """config.json, metrics.jsonl, table2.csv and table2.md under ``args.out``."""
    import numpy as np

    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    cfg = {k: (str(v) if isinstance(v, Path) else v) for k, v in dataclasses.asdict(args).items()}
    (out / "config.json").write_text(json.dumps({"args": cfg, "versions": _versions(), "wall_seconds": wall}, indent=2))
    rows, summary = [], []
    with open(out / "metrics.jsonl", "w") as mj:
        for g in groups:
            logs, _ = results[f"{g.limb}/{g.algorithm}"]
            for c, (fcm, variant) in enumerate(g.conditions):
                for s in range(args.seeds):
                    for t in range(args.trials):
                        rec = {"limb": g.limb, "algorithm": g.algorithm, "fcm": fcm, "variant": variant, "seed": s,
                               "trial": t + 1, "stabilized": int(logs.stabilized[c, s, t, 0]),
                               "stabilized_strict": int(logs.stabilized_strict[c, s, t, 0]),
                               "return": float(logs.ret[c, s, t, 0]), "nan_resets": int(logs.nan_resets[c, s, t, 0]),
                               "final_angle": np.round(logs.final_angle[c, s, t, 0], 3).tolist()}
                        mj.write(json.dumps(rec) + "\n")
                        if t + 1 in REPORTED:
                            rows.append({k: rec[k] for k in ("limb", "algorithm", "fcm", "variant", "seed", "trial",
                                                             "stabilized", "stabilized_strict", "nan_resets")})
                st = logs.stabilized[c, :, :, 0]
                med = [float(np.median(st[:, t - 1])) if t <= args.trials else None for t in REPORTED]
                paper = PAPER_TABLE2.get((g.limb, "ddpg" if g.algorithm == "td3" else g.algorithm, fcm))
                summary.append((g.limb, g.algorithm, fcm, variant, med, paper if g.algorithm != "td3" else None))
    with open(out / "table2.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    lines = [f"# Table 2 — joint motions within ±5° at 2 s (median over {args.seeds} seeds; paper in brackets)", "",
             "| limb | algorithm | FCM | variant | " + " | ".join(f"t{t}" for t in REPORTED) + " |",
             "|---|---|---|---|" + "---|" * len(REPORTED)]
    for limb, alg, fcm, var, med, paper in summary:
        cells = [("—" if m is None else f"{m:g}") + (f" [{paper[i]}]" if paper else "") for i, m in enumerate(med)]
        lines.append(f"| {limb} | {alg} | {fcm} | {var} | " + " | ".join(cells) + " |")
    lines += ["", f"Wall time {wall:.0f} s, backend {args.backend}, {args.trials} trials."]
    (out / "table2.md").write_text("\n".join(lines) + "\n")
    hist = {}
    for g in groups:
        h = results[f"{g.limb}/{g.algorithm}"][1]
        key = f"{g.limb}__{g.algorithm}"
        hist[f"{key}__angle"], hist[f"{key}__u"] = h.angle, h.u
    np.savez_compressed(out / "histories.npz", **hist, trials=np.array([t for t in REPORTED if t <= args.trials]))


def main(argv=None) -> int:
    """Parse arguments, validate them, run the sweep (with checkpoints) and write the run directory."""
    import tyro

    args = tyro.cli(Args, args=argv)
    try:
        args.validate()
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    from .jaxsetup import enable_compilation_cache

    enable_compilation_cache()
    import shutil

    import jax
    import numpy as np

    from . import checkpoint
    from .sweep import Sweep, build_groups, to_numpy

    if args.overwrite and args.out.exists():
        shutil.rmtree(args.out)
    t0 = time.monotonic()
    groups = build_groups(args.limbs, args.algorithms, args.fcms, args.ml_variants, args.backend,
                          args.envs_per_learner)
    sweep = Sweep(groups, args.trials, args.seeds, args.seed)
    n_cond = sum(len(g.conditions) for g in groups)
    print(f"musclerl: {len(groups)} groups, {n_cond} conditions x {args.seeds} seeds x {args.trials} trials",
          flush=True)
    carry = sweep.init()
    shapes = jax.eval_shape(lambda c: sweep._run(c, 0, args.trials)[1], carry)
    logs = jax.tree.map(lambda s: np.zeros(s.shape, s.dtype), shapes)
    done, ckpt_dir, config = 0, args.out / "checkpoints", args.run_config()
    if args.resume:
        try:
            done, carry, logs = checkpoint.restore(ckpt_dir, carry, logs, config)
        except checkpoint.CheckpointError as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        logs = to_numpy(logs)
        print(f"resuming after trial {done}", flush=True)
    while done < args.trials:
        n = min(args.checkpoint_every, args.trials - done)
        carry, chunk = sweep.run(carry, done, n)
        chunk = to_numpy(chunk)
        for name in logs:
            for field in ("final_angle", "stabilized", "stabilized_strict", "ret", "nan_resets"):
                getattr(logs[name], field)[:, :, done:done + n] = getattr(chunk[name], field)
        done += n
        checkpoint.save(ckpt_dir, done, carry, logs, config)
    wall = time.monotonic() - t0
    results = {name: (logs[name], to_numpy(carry[name].hist)) for name in logs}
    write_results(args, groups, results, wall)
    print((args.out / "table2.md").read_text())
    print(f"wrote {args.out}/ in {wall:.0f} s")
    return 0
