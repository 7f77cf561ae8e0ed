"""NGN learning overhead over bare physics, measured interleaved in one process (issue 8).

For each limb: ``--rounds`` times, the bare native backend stepping 30 environments for 200 control steps
(``throughput.bench``, median of 5) and then one 30-learner ACRL–NGN training trial (``e2e.bench_train``,
median of 7). Overhead = median(bare steps/s) / median(train steps/s) − 1. Run it in two checkouts, one
after the other, to compare code versions on the same (noisy) machine::

    python benchmarks/ngn_overhead.py --limbs right_arm right_leg --rounds 3
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from musclerl.jaxsetup import enable_compilation_cache  # noqa: E402


def measure(limb: str, rounds: int, learners: int = 30) -> dict:
    """Interleaved bare/train physics steps/s for ``limb`` over ``rounds``; see the module docstring."""
    import e2e
    import throughput

    lb = throughput.make_train_limb(limb, "native")
    bare, train = [], []
    for _ in range(rounds):
        bare.append(throughput.bench(lb, "native", learners, 200, 5)["steps_per_s"])
        train.append(e2e.bench_train(limb, "ngn", "native", learners, 1, 7, "online")["steps_per_s"])
    return {"limb": limb, "bare_sps": bare, "train_sps": train,
            "overhead": float(np.median(bare) / np.median(train) - 1.0)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limbs", nargs="+", default=["right_arm", "right_leg"])
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args(argv)
    if a.rounds < 1:
        print("error: --rounds must be >= 1", file=sys.stderr)
        return 2
    enable_compilation_cache()
    for limb in a.limbs:
        r = measure(limb, a.rounds)
        print(json.dumps(r))
        print(f"{limb}: train {np.median(r['train_sps']):,.0f} steps/s, bare {np.median(r['bare_sps']):,.0f}, "
              f"overhead {100 * r['overhead']:+.0f}%", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
