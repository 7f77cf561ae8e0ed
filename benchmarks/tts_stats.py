"""Statistics and output for benchmarks/trials_to_stabilize.py (rliable-style, over seeds).

Scores are the joint motions stabilized (0-5) of environment 0 of each learner at a trial; a condition is
one rliable "task" and its seeds are the runs. Intervals are percentile bootstraps with resampling of seeds
*within* each condition (rliable's stratified bootstrap; for one condition it is the plain bootstrap over seeds).
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from musclerl.analysis.stats import iqm, trials_to_stabilize


def stratified_bootstrap_ci(scores: list[np.ndarray], stat, n_boot: int = 2000, level: float = 0.95,
                            seed: int = 0) -> tuple[float, float]:
    """Percentile interval of ``stat(concatenation of scores)`` resampling seeds within each task.

    ``scores``: one 1-D array of per-seed scores per task (condition). Returns (low, high).
    """
    rng = np.random.default_rng(seed)
    boots = np.empty(n_boot)
    for b in range(n_boot):
        boots[b] = stat(np.concatenate([x[rng.integers(0, len(x), len(x))] for x in scores]))
    a = (1 - level) / 2
    return float(np.quantile(boots, a)), float(np.quantile(boots, 1 - a))


def _dist(x: np.ndarray) -> dict:
    ok = x[np.isfinite(x)]
    if not len(ok):
        return dict(n=0, median=None, q25=None, q75=None, min=None)
    q25, med, q75 = np.quantile(ok, [0.25, 0.5, 0.75])
    return dict(n=int(len(ok)), median=float(med), q25=float(q25), q75=float(q75), min=float(ok.min()))


def summarize(label: str, stab: np.ndarray, strict: np.ndarray, reported, paper, n_joints: int = 5) -> dict:
    """Per-condition summary. ``stab``/``strict``: (S, T) stabilized counts (env 0) per seed and trial."""
    stab, strict = np.asarray(stab, np.float64), np.asarray(strict, np.float64)
    tts, tts_s = trials_to_stabilize(stab, n_joints), trials_to_stabilize(strict, n_joints)
    at = {}
    for t in reported:
        x = stab[:, t - 1]
        at[t] = dict(median=float(np.median(x)), iqm=float(iqm(x)), mean=float(x.mean()),
                     all5=float(np.mean(x >= n_joints)),
                     iqm_ci=stratified_bootstrap_ci([x], iqm), median_ci=stratified_bootstrap_ci([x], np.median))
    rate = np.mean(stab >= n_joints, axis=1)  # (S,) each seed's fraction of trials with all five
    return dict(label=label, seeds=stab.shape[0], at=at, paper=paper, tts=tts, tts_strict=tts_s,
                ever5=float(np.isfinite(tts).mean()), ever5_strict=float(np.isfinite(tts_s).mean()),
                final5=float(np.mean(stab[:, -1] >= n_joints)), tts_dist=_dist(tts), tts_strict_dist=_dist(tts_s),
                rate5=float(rate.mean()), rate5_ci=stratified_bootstrap_ci([rate], np.mean))


def _fmt(x) -> str:
    return "—" if x is None else f"{x:.2f}"


def _tts_cell(d: dict, s: int) -> str:
    if not d["n"]:
        return f"never (0/{s})"
    return f"{d['median']:g} [{d['q25']:g}–{d['q75']:g}] ({d['n']}/{s})"


def markdown(rows: list[dict], reported, header: list[str]) -> str:
    """The Markdown report: stabilized counts per reported trial, all-five fractions and trials-to-stabilize."""
    head = " | ".join(f"t{t}" for t in reported)
    out = header + [
        "Per reported trial: median / IQM (stratified-bootstrap 95% CI of the IQM) of joint motions within ±5° "
        "at 2 s over seeds, the paper's single learner in brackets.", "",
        f"| condition | seeds | {head} |", "|---|---|" + "---|" * len(reported)]
    for r in rows:
        cells = []
        for i, t in enumerate(reported):
            a = r["at"][t]
            p = f" [{r['paper'][i]}]" if r["paper"] and i < len(r["paper"]) else ""
            cells.append(f"{_fmt(a['median'])} / {_fmt(a['iqm'])} ({_fmt(a['iqm_ci'][0])}–{_fmt(a['iqm_ci'][1])}){p}")
        out.append(f"| {r['label']} | {r['seeds']} | " + " | ".join(cells) + " |")
    out += ["", "All five joint motions within ±5° at 2 s (strict: within ±5° over the last 0.2 s). *Ever*: the "
            "fraction of seeds that reach it at some trial. *At t…* and *at last trial*: the fraction of seeds that "
            "hold it in that trial (one posture per seed, so it swings from trial to trial). *Trials with all "
            "five*: each seed's fraction of its trials, averaged over seeds (stratified-bootstrap 95% CI). "
            "*Trials-to-stabilize*: the first trial with all five, median [quartiles] over the seeds that reach it "
            "(n/seeds).", "",
            f"| condition | ever all five | ever (strict) | at {' / '.join(f't{t}' for t in reported)} | at last trial "
            "| trials with all five | trials-to-stabilize | strict |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        s = r["seeds"]
        at5 = " / ".join(f"{r['at'][t]['all5']:.2f}" for t in reported)
        out.append(f"| {r['label']} | {r['ever5']:.2f} | {r['ever5_strict']:.2f} | {at5} | {r['final5']:.2f} | "
                   f"{r['rate5']:.2f} ({r['rate5_ci'][0]:.2f}–{r['rate5_ci'][1]:.2f}) | "
                   f"{_tts_cell(r['tts_dist'], s)} | {_tts_cell(r['tts_strict_dist'], s)} |")
    return "\n".join(out) + "\n"


def write_csv(rows: list[dict], reported, path: Path, seeds_path: Path) -> None:
    """Summary CSV (one row per condition and reported trial) and per-seed trials-to-stabilize CSV."""
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["condition", "seeds", "trial", "median", "iqm", "iqm_ci_lo", "iqm_ci_hi", "median_ci_lo",
                    "median_ci_hi", "mean", "all5", "paper", "ever_all5", "ever_all5_strict", "final_all5",
                    "trial_rate_all5", "trial_rate_all5_ci_lo", "trial_rate_all5_ci_hi"])
        for r in rows:
            for i, t in enumerate(reported):
                a = r["at"][t]
                paper = r["paper"][i] if r["paper"] and i < len(r["paper"]) else ""
                w.writerow([r["label"], r["seeds"], t, a["median"], a["iqm"], *a["iqm_ci"], *a["median_ci"], a["mean"],
                            a["all5"], paper, r["ever5"], r["ever5_strict"], r["final5"], r["rate5"], *r["rate5_ci"]])
    with open(seeds_path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["condition", "seed", "trials_to_stabilize", "trials_to_stabilize_strict"])
        for r in rows:
            for s, (a, b) in enumerate(zip(r["tts"], r["tts_strict"], strict=True)):
                w.writerow([r["label"], s, "" if np.isnan(a) else int(a), "" if np.isnan(b) else int(b)])


def figure(rows: list[dict], reported, n_trials: int, path: Path) -> None:
    """Left: fraction of seeds stabilized (all five) by trial t (ECDF of trials-to-stabilize). Right: IQM with
    95% CI at the last reported trial, the paper's value as a cross."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(13, max(4, 0.28 * len(rows) + 1.5)))
    t = np.arange(1, n_trials + 1)
    for r in rows:
        x = r["tts"]
        a.step(t, [(x <= k).mean() for k in t], where="post", label=r["label"], lw=1)
    a.set_xlabel("trial")
    a.set_ylabel("fraction of seeds with all five within ±5° by then")
    a.set_xscale("log")
    a.set_ylim(-0.02, 1.02)
    a.legend(fontsize=6, loc="upper left")
    last = reported[-1]
    y = np.arange(len(rows))
    for i, r in enumerate(rows):
        s = r["at"][last]
        b.plot([s["iqm_ci"][0], s["iqm_ci"][1]], [i, i], color="C0", lw=2)
        b.plot(s["iqm"], i, "o", color="C0")
        if r["paper"] and len(r["paper"]) == len(reported):
            b.plot(r["paper"][-1], i, "x", color="C3", ms=8)
    b.set_yticks(y, [r["label"] for r in rows], fontsize=7)
    b.invert_yaxis()
    b.set_xlim(-0.2, 5.2)
    b.set_xlabel(f"joint motions within ±5° at trial {last}: IQM, 95% CI (x = paper)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
