"""Checkpoints of a sweep with orbax-checkpoint: atomic, checksummed, with the run's config alongside.

A checkpoint holds the carry (every learner's state and the kept time histories), the per-trial logs
so far and the number of trials done. Orbax writes each one into a temporary directory
(``<step>.orbax-checkpoint-tmp*``) and renames it into place when every file is written, so a
temporary directory (a run killed mid-write) is never taken for a checkpoint; the next save removes it.
After the rename we add ``<step>/musclerl_manifest.json`` (size and SHA-256 of every file).
``restore`` refuses a checkpoint whose files do not match their manifest (truncated, altered), that
belongs to a different configuration, or that cannot be read, with a message naming the checkpoint
and what is wrong. A step without a manifest (written before manifests existed, or killed between
the rename and the manifest) is complete but unverifiable: it is used with a warning.

Each checkpoint also records its array format (``format/``, ``{"version": FORMAT_VERSION}``). Version 1 (no
``format`` item: written before it existed) stored the ACRL–NGN actor weights basis-major, (K, M); version 2 stores
them muscle-major, (M, K) (:class:`musclerl.agents.ngn.NGNState`). ``restore`` reads either.
"""

from __future__ import annotations

import hashlib
import json
import os
import warnings
from pathlib import Path

import jax
import numpy as np
import orbax.checkpoint as ocp

from . import testhooks

MANIFEST = "musclerl_manifest.json"
FORMAT_VERSION = 2
_FORMAT = "format"
TMP_SUFFIX = ocp.path.atomicity.TMP_DIR_SUFFIX  # orbax's temporary directories: "<step>.orbax-checkpoint-tmp*"


class CheckpointError(RuntimeError):
    """A checkpoint is missing, corrupt, or belongs to another configuration."""


class _PausingTemporaryPath(ocp.path.atomicity.AtomicRenameTemporaryPath):
    """Orbax's atomic-rename path with the test hook just before the rename (``checkpoint:N``)."""

    async def finalize(self):
        testhooks.maybe_pause("checkpoint")
        await super().finalize()


def _manager(directory: Path, read_only: bool = False) -> ocp.CheckpointManager:
    # ``read_only`` managers only read (they neither create, clean up nor collect old steps); orbax's own
    # read_only flag is not used because it logs three warnings per call.
    options = ocp.CheckpointManagerOptions(
        max_to_keep=2, create=not read_only, cleanup_tmp_directories=not read_only,
        temporary_path_class=_PausingTemporaryPath if testhooks.armed("checkpoint") else None,
    )
    return ocp.CheckpointManager(directory.resolve(), options=options)


def _files(step_dir: Path) -> dict[str, tuple[int, str]]:
    out = {}
    for f in sorted(step_dir.rglob("*")):
        if f.is_file() and f.name != MANIFEST:
            out[f.relative_to(step_dir).as_posix()] = (f.stat().st_size, hashlib.sha256(f.read_bytes()).hexdigest())
    return out


def _write_manifest(step_dir: Path) -> None:
    tmp = step_dir / (MANIFEST + ".tmp")
    tmp.write_text(json.dumps({k: {"size": s, "sha256": h} for k, (s, h) in _files(step_dir).items()}, indent=1))
    with open(tmp, "rb+") as f:
        os.fsync(f.fileno())
    os.replace(tmp, step_dir / MANIFEST)


def verify(directory: Path, step: int) -> bool:
    """Check every file of checkpoint ``step`` against its manifest: True if it matches, False if there is
    no manifest; raises CheckpointError naming the file that is missing, truncated, altered or unexpected."""
    step_dir = Path(directory) / str(step)
    where = f"checkpoint {step_dir}"
    if not (step_dir / MANIFEST).exists():
        return False
    try:
        manifest = json.loads((step_dir / MANIFEST).read_text())
    except (OSError, ValueError) as e:
        raise CheckpointError(f"{where} has no readable manifest ({MANIFEST}): {e}") from e
    have = _files(step_dir)
    for name, rec in manifest.items():
        if name not in have:
            raise CheckpointError(f"{where} is damaged: file {name} is missing")
        size, digest = have[name]
        if size != rec["size"]:
            raise CheckpointError(f"{where} is damaged: file {name} has {size} bytes, {rec['size']} were written "
                                  "(truncated or altered)")
        if digest != rec["sha256"]:
            raise CheckpointError(f"{where} is damaged: file {name} fails its SHA-256 checksum (altered)")
    extra = sorted(set(have) - set(manifest))
    if extra:
        raise CheckpointError(f"{where} is damaged: unexpected file(s) {', '.join(extra)}")
    return True


def save(directory: Path, trials_done: int, carry, logs, config: dict) -> None:
    """Write checkpoint ``trials_done``: orbax's atomic save, then the manifest that marks it complete."""
    with _manager(directory) as mgr:
        mgr.save(
            trials_done,
            args=ocp.args.Composite(
                state=ocp.args.StandardSave({"carry": carry, "logs": logs}),
                config=ocp.args.JsonSave(config),
                **{_FORMAT: ocp.args.JsonSave({"version": FORMAT_VERSION})},
            ),
        )
        mgr.wait_until_finished()
    _write_manifest(Path(directory) / str(trials_done))


def complete_steps(directory: Path) -> list[int]:
    """Steps (trials done) of the complete checkpoints in ``directory``, ascending; temporaries excluded."""
    if not Path(directory).exists():
        return []
    with _manager(directory, read_only=True) as mgr:
        return sorted(mgr.all_steps())


def latest(directory: Path) -> int | None:
    """The trials done by the newest complete checkpoint, or None."""
    steps = complete_steps(directory)
    return steps[-1] if steps else None


def _newest(directory: Path) -> int:
    step = latest(directory)
    if step is None:
        raise CheckpointError(f"no complete checkpoint in {directory}")
    if not verify(directory, step):
        warnings.warn(f"checkpoint {directory}/{step} has no {MANIFEST} (written before checksums, or killed just "
                      "before writing it): its files cannot be verified", stacklevel=3)
    return step


def stored_config(directory: Path) -> tuple[int, dict]:
    """``(step, config)`` of the newest complete checkpoint, after checking its files (reads no arrays)."""
    step = _newest(directory)
    try:
        with _manager(directory, read_only=True) as mgr:
            return step, mgr.restore(step, args=ocp.args.Composite(config=ocp.args.JsonRestore()))["config"]
    except Exception as e:  # orbax raises a variety of errors on damaged files
        raise CheckpointError(f"checkpoint {directory}/{step} is unreadable: {e}") from e


def check_config(directory: Path, config: dict, defaults: dict | None = None) -> int:
    """Raise CheckpointError unless the newest checkpoint was written by ``config``; return its step.

    Keys absent from the stored config (options added after the checkpoint was written) take their
    value from ``defaults``: a dict, or a function of the stored config that returns one.
    """
    step, stored = stored_config(directory)
    defaults = defaults(stored) if callable(defaults) else defaults
    stored = {**json.loads(json.dumps(defaults or {})), **stored}
    config = json.loads(json.dumps(config))
    if stored != config:
        keys = sorted(k for k in set(stored) | set(config) if stored.get(k) != config.get(k))
        raise CheckpointError(f"checkpoint {directory}/{step} was written by a different configuration (differs in: "
                              f"{', '.join(keys)})")
    return step


def format_version(directory: Path, step: int) -> int:
    """The array format of checkpoint ``step`` (module docstring): 1 if it has no ``format`` item."""
    if not (Path(directory) / str(step) / _FORMAT).exists():
        return 1
    try:
        with _manager(directory, read_only=True) as mgr:
            record = mgr.restore(step, args=ocp.args.Composite(**{_FORMAT: ocp.args.JsonRestore()}))[_FORMAT]
        version = int(record["version"])
    except Exception as e:
        raise CheckpointError(f"checkpoint {directory}/{step} has an unreadable format record: {e}") from e
    if version > FORMAT_VERSION:
        raise CheckpointError(f"checkpoint {directory}/{step} has format version {version}, newer than this musclerl "
                              f"reads ({FORMAT_VERSION}): upgrade musclerl")
    return version


def _ngn_weights_swapped(tree):
    """``tree`` with the last two axes of every NGN actor weight array swapped (format 1 ↔ 2)."""
    from .agents.ngn import NGNState

    def swap(x):
        if isinstance(x, jax.ShapeDtypeStruct):
            return jax.ShapeDtypeStruct(x.shape[:-2] + x.shape[-1:] + x.shape[-2:-1], x.dtype)
        return np.swapaxes(np.asarray(x), -1, -2)

    return jax.tree.map(lambda n: n.replace(w=swap(n.w)) if isinstance(n, NGNState) else n, tree,
                        is_leaf=lambda n: isinstance(n, NGNState))


def restore(directory: Path, template_carry, template_logs, config: dict, defaults: dict | None = None):
    """Load the newest checkpoint into the shapes of the templates: ``(trials_done, carry, logs)``.

    Raises CheckpointError if there is none, if its files fail their checksums, if its stored config
    differs from ``config`` (naming the differing keys), or if its arrays cannot be read.
    """
    step = check_config(directory, config, defaults)
    version = format_version(directory, step)
    abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, {"carry": template_carry, "logs": template_logs})
    if version < 2:
        abstract = _ngn_weights_swapped(abstract)
    try:
        with _manager(directory, read_only=True) as mgr:
            state = mgr.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(abstract)))["state"]
    except Exception as e:
        raise CheckpointError(f"checkpoint {directory}/{step} is corrupt or does not match this run: {e}") from e
    if version < 2:
        state = _ngn_weights_swapped(state)
    leaves = jax.tree.leaves(state)
    if any(not np.all(np.isfinite(np.asarray(x))) for x in leaves if np.issubdtype(np.asarray(x).dtype, np.floating)):
        raise CheckpointError(f"checkpoint {directory}/{step} holds non-finite learner state")
    return step, state["carry"], state["logs"]
