"""JAX process set-up shared by scripts, benchmarks and tests."""

from __future__ import annotations

import os
from pathlib import Path


def enable_compilation_cache(path: str | os.PathLike | None = None) -> Path:
    """Turn on JAX's persistent compilation cache (default ``~/.cache/musclerl/jax``).

    The directory may be overridden with ``MUSCLERL_JAX_CACHE``. Returns the directory used.
    """
    import jax

    cache = Path(path or os.environ.get("MUSCLERL_JAX_CACHE", Path.home() / ".cache" / "musclerl" / "jax"))
    cache.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(cache))
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)
    return cache
