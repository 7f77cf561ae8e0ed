"""``jax.random.uniform`` for small per-step draws, bit for bit, as one fused elementwise kernel.

On CPU, JAX lowers the Threefry-2x32 hash as a rolled five-iteration ``while`` loop. For the few hundred
numbers a control step draws (E environments × M muscles × learners), the loop's per-iteration thunks and
carry copies cost about 70 µs per step on this project's 2-core CPU — a fifth of the whole NGN learning step.
:func:`fused_uniform` computes the same hash unrolled from plain ``uint32`` adds, rotations and xors, which
XLA fuses into a single kernel, and converts the bits to floats exactly as ``jax.random.uniform`` does.

It applies to Threefry keys (typed ``jax.random.key`` or raw ``PRNGKey`` data) under JAX's default
partitionable counter layout (``jax_threefry_partitionable``); for any other key implementation or setting it
calls ``jax.random.uniform`` itself. ``tests/test_fastrandom.py`` checks the identity against JAX.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

_ROT = ((13, 15, 26, 6), (17, 29, 16, 24))
_PARITY = np.uint32(0x1BD11BDA)


def _rotl(x: jax.Array, r: int) -> jax.Array:
    return (x << np.uint32(r)) | (x >> np.uint32(32 - r))


def threefry2x32(k1: jax.Array, k2: jax.Array, x1: jax.Array, x2: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The Threefry-2x32 hash (20 rounds) of counters (x1, x2) under key (k1, k2); all uint32, broadcasting."""
    ks = (k1, k2, k1 ^ k2 ^ _PARITY)
    x = [x1 + ks[0], x2 + ks[1]]
    for i in range(5):
        for r in _ROT[i % 2]:
            x[0] = x[0] + x[1]
            x[1] = _rotl(x[1], r) ^ x[0]
        x[0] = x[0] + ks[(i + 1) % 3]
        x[1] = x[1] + ks[(i + 2) % 3] + np.uint32(i + 1)
    return x[0], x[1]


def _threefry_data(key: jax.Array) -> jax.Array | None:
    """The (2,) uint32 Threefry key data of ``key``, or None when ``key`` is not a Threefry key."""
    if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
        if "threefry" not in str(jax.random.key_impl(key)):
            return None
        return jax.random.key_data(key)
    if key.dtype != jnp.uint32 or key.shape != (2,) or "threefry" not in str(jax.config.jax_default_prng_impl):
        return None
    return key


def fused_uniform(key: jax.Array, shape: tuple[int, ...], minval: float = 0.0, maxval: float = 1.0) -> jax.Array:
    """U[minval, maxval) float32 draws of ``shape``: exactly ``jax.random.uniform(key, shape, jnp.float32, minval,
    maxval)`` (scalar bounds).

    ``key``: one Threefry key (typed, or raw (2,) uint32 data). Falls back to ``jax.random.uniform`` for other
    keys, for JAX's non-partitionable Threefry layout, and for more than 2³² numbers.
    """
    shape = tuple(int(d) for d in shape)
    data = _threefry_data(key)
    size = math.prod(shape)
    lo, hi = np.float32(minval), np.float32(maxval)
    if data is None or not jax.config.jax_threefry_partitionable or size >= 2**32:
        return jax.random.uniform(key, shape, jnp.float32, lo, hi)
    counts = jax.lax.iota(jnp.uint32, size).reshape(shape)
    b1, b2 = threefry2x32(data[0], data[1], jnp.zeros_like(counts), counts)
    bits = b1 ^ b2
    one = np.array(1.0, np.float32).view(np.uint32)
    floats = jax.lax.bitcast_convert_type((bits >> np.uint32(32 - 23)) | one, jnp.float32) - np.float32(1.0)
    return jnp.maximum(lo, floats * (hi - lo) + lo)


def fused_normal(key: jax.Array, shape: tuple[int, ...]) -> jax.Array:
    """Standard-normal float32 draws of ``shape``: exactly ``jax.random.normal(key, shape, jnp.float32)``
    (√2 · erfinv of a uniform draw on (−1, 1), as JAX computes it); same keys and fallbacks as
    :func:`fused_uniform`."""
    lo = np.nextafter(np.float32(-1.0), np.float32(0.0), dtype=np.float32)
    return np.float32(np.sqrt(2)) * jax.lax.erf_inv(fused_uniform(key, shape, lo, 1.0))


__all__ = ["fused_normal", "fused_uniform", "threefry2x32"]
