"""Test helper: a jitted rollout of a physics backend under constant excitation."""

import jax


def scan_rollout(backend, q0, ctrl, steps):
    """``steps`` control steps from rest at ``q0`` (B, nq) with ``ctrl`` (B, M) held: (qpos, length) per step."""

    @jax.jit
    def run(q0):
        def body(s, _):
            s = backend.step(s, ctrl)
            return s, (s.qpos, s.length)

        return jax.lax.scan(body, backend.init(q0), None, length=steps)[1]

    return run(q0)
