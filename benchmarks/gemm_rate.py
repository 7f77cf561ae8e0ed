"""XLA CPU's rate on the matrix products a vmapped DDPG learning step is made of (GFLOP/s).

DDPG's networks are one hidden layer of 30 units. A learning step of L learners on minibatches of B = 32
multiplies (L, B, I) by (L, I, J) with I around 50–100 and J = 30. This times such products inside a jitted
``lax.scan``, which is how the trainer runs them, and compares one shared-weight 2-D product of the same
FLOP count. It answers whether the learning step's cost is arithmetic (a FLOP count over this rate)
or overhead.

Run::

    python benchmarks/gemm_rate.py
"""

from __future__ import annotations

import argparse
import time

import jax
import jax.numpy as jnp
import numpy as np


def rate(op, a, w, reps: int) -> float:
    """GFLOP/s of ``op(a, w)`` (2·L·B·I·J FLOP) in a jitted scan of ``reps`` iterations, median of 5."""
    lcount, b, i = a.shape
    j = w.shape[-1]

    def run(a, w):
        body = lambda c, _: (c + op(a + c, w).sum() * 0.0, None)  # noqa: E731  (data dependence, no hoisting)
        return jax.lax.scan(body, jnp.zeros(()), None, length=reps)[0]

    f = jax.jit(run).lower(a, w).compile()
    f(a, w).block_until_ready()
    ts = []
    for _ in range(5):
        t0 = time.perf_counter()
        f(a, w).block_until_ready()
        ts.append(time.perf_counter() - t0)
    return 2 * lcount * b * i * j * reps / float(np.median(ts)) / 1e9


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--learners", type=int, default=30)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--inputs", nargs="+", type=int, default=[50, 70, 100])
    ap.add_argument("--hidden", type=int, default=30)
    ap.add_argument("--reps", type=int, default=1000)
    a = ap.parse_args(argv)
    print("| L x (B x I @ I x J) | batched einsum (GFLOP/s) | one 2-D product, shared weights (GFLOP/s) |")
    print("|---|---|---|")
    for i in a.inputs:
        x = jnp.ones((a.learners, a.batch, i))
        w = jnp.ones((a.learners, i, a.hidden))
        r_b = rate(lambda x, w: jnp.einsum("lbi,lij->lbj", x, w), x, w, a.reps)
        r_2 = rate(lambda x, w: x.reshape(-1, x.shape[-1]) @ w[0], x, w, a.reps)
        print(f"| {a.learners} x ({a.batch} x {i} @ {i} x {a.hidden}) | {r_b:.1f} | {r_2:.1f} |", flush=True)


if __name__ == "__main__":
    main()
