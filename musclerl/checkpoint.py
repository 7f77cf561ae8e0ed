"""Checkpoints of a sweep with orbax-checkpoint: atomic, with the run's config stored alongside.

A checkpoint holds the carry (every learner's state and the kept time histories), the per-trial logs
so far and the number of trials done. ``restore`` refuses a checkpoint written by a different
configuration, or one that cannot be read, with a message saying which.
"""

from __future__ import annotations

import json
from pathlib import Path

import jax
import numpy as np
import orbax.checkpoint as ocp


class CheckpointError(RuntimeError):
    """A checkpoint is missing, corrupt, or belongs to another configuration."""


def _manager(directory: Path) -> ocp.CheckpointManager:
    options = ocp.CheckpointManagerOptions(max_to_keep=2, create=True)
    return ocp.CheckpointManager(directory.resolve(), options=options)


def save(directory: Path, trials_done: int, carry, logs, config: dict) -> None:
    """Write checkpoint ``trials_done`` (atomic: orbax renames a finished temporary directory)."""
    with _manager(directory) as mgr:
        mgr.save(
            trials_done,
            args=ocp.args.Composite(
                state=ocp.args.StandardSave({"carry": carry, "logs": logs}),
                config=ocp.args.JsonSave(config),
            ),
        )
        mgr.wait_until_finished()


def latest(directory: Path) -> int | None:
    """The trials done by the newest complete checkpoint, or None."""
    if not directory.exists():
        return None
    with _manager(directory) as mgr:
        return mgr.latest_step()


def restore(directory: Path, template_carry, template_logs, config: dict, defaults: dict | None = None):
    """Load the newest checkpoint into the shapes of the templates: ``(trials_done, carry, logs)``.

    Raises CheckpointError if there is none, if its stored config differs from ``config`` (naming the
    differing keys), or if its files cannot be read. Keys absent from the stored config (options added
    after the checkpoint was written) take their value from ``defaults``.
    """
    step = latest(directory)
    if step is None:
        raise CheckpointError(f"no complete checkpoint in {directory}")
    try:
        with _manager(directory) as mgr:
            stored = mgr.restore(step, args=ocp.args.Composite(config=ocp.args.JsonRestore()))["config"]
    except Exception as e:  # orbax raises a variety of errors on damaged files
        raise CheckpointError(f"checkpoint {directory}/{step} is unreadable: {e}") from e
    stored = {**json.loads(json.dumps(defaults or {})), **stored}
    if stored != json.loads(json.dumps(config)):
        keys = sorted(k for k in set(stored) | set(config) if stored.get(k) != config.get(k))
        raise CheckpointError(f"checkpoint {directory}/{step} was written by a different configuration (differs in: "
                              f"{', '.join(keys)})")
    abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, {"carry": template_carry, "logs": template_logs})
    try:
        with _manager(directory) as mgr:
            state = mgr.restore(step, args=ocp.args.Composite(state=ocp.args.StandardRestore(abstract)))["state"]
    except Exception as e:
        raise CheckpointError(f"checkpoint {directory}/{step} is corrupt or does not match this run: {e}") from e
    leaves = jax.tree.leaves(state)
    if any(not np.all(np.isfinite(np.asarray(x))) for x in leaves if np.issubdtype(np.asarray(x).dtype, np.floating)):
        raise CheckpointError(f"checkpoint {directory}/{step} holds non-finite learner state")
    return step, state["carry"], state["logs"]
