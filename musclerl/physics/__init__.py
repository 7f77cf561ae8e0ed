"""Physics backends behind one batched, jit-traceable interface (see ``base.Backend``)."""

from __future__ import annotations

import jax

from .base import BLOWUP, CONTROL_DT, Backend, PhysState, diverged, n_substeps_for

BACKENDS = ("auto", "native", "mjx", "warp")


def warp_available() -> bool:
    """True when MuJoCo Warp (``mujoco_warp`` + ``warp-lang``) imports."""
    try:
        import mujoco_warp  # noqa: F401
        import warp  # noqa: F401
    except Exception:
        return False
    return True


def resolve_backend(name: str) -> str:
    """Map "auto" to "native" on CPU and to "warp" (or "mjx") on a GPU; validate the name."""
    if name not in BACKENDS:
        raise ValueError(f"unknown physics backend {name!r}; known: {list(BACKENDS)}")
    if name != "auto":
        return name
    if jax.default_backend() == "gpu":
        return "warp" if warp_available() else "mjx"
    return "native"


def make_backend(limb, name: str = "auto", control_dt: float = CONTROL_DT) -> Backend:
    """The physics backend ``name`` for ``limb`` (a ``musclerl.limbs.Limb``)."""
    name = resolve_backend(name)
    if name == "native":
        from .native import NativeBackend

        return NativeBackend(limb.model, control_dt)
    if name == "warp" and not warp_available():
        raise ValueError("backend 'warp' needs MuJoCo Warp: pip install 'musclerl[warp]' on a machine with CUDA")
    from .mjx_backend import MJXBackend

    return MJXBackend(limb.model, control_dt, impl="jax" if name == "mjx" else "warp")


__all__ = [
    "BACKENDS", "BLOWUP", "CONTROL_DT", "Backend", "PhysState", "diverged", "make_backend", "n_substeps_for",
    "resolve_backend", "warp_available",
]
