"""A test-only hook that freezes a run at an exact point, so a test can SIGKILL it there.

Set ``MUSCLERL_TEST_PAUSE_AT=<point>:<n>`` (``n`` 1-based, counted in this process) and the process,
on reaching the ``n``-th event of ``point``, prints ``MUSCLERL_PAUSED <point> <n>`` on stdout and sleeps:

- ``step``: the ``n``-th control step of the native physics backend (inside a trial, inside the jit; the
  FFI handler counts and pauses in C++);
- ``checkpoint``: the ``n``-th checkpoint save, after orbax has written every file into its temporary
  directory and before it renames that directory into place (the middle of a checkpoint write).

It sleeps ``MUSCLERL_TEST_PAUSE_SECONDS`` (default 600). Unset (the normal case) it costs one
environment lookup per event and changes no result.
"""

from __future__ import annotations

import os
import time

ENV = "MUSCLERL_TEST_PAUSE_AT"
_counts: dict[str, int] = {}


def armed(point: str) -> bool:
    """True when the hook is set for ``point`` in this process."""
    return os.environ.get(ENV, "").partition(":")[0] == point


def pause_spec(point: str) -> tuple[int, float] | None:
    """``(n, seconds)`` when the hook is set for ``point`` (for code that pauses outside Python), else None."""
    if not armed(point):
        return None
    n = os.environ[ENV].partition(":")[2]
    return int(n or 1), float(os.environ.get("MUSCLERL_TEST_PAUSE_SECONDS", "600"))


def maybe_pause(point: str) -> None:
    """Count one ``point`` event; at the configured one, print the marker and sleep (until killed)."""
    spec = os.environ.get(ENV)
    if not spec:
        return
    name, _, n = spec.partition(":")
    if name != point:
        return
    _counts[point] = _counts.get(point, 0) + 1
    if _counts[point] == int(n or 1):
        print(f"MUSCLERL_PAUSED {point} {_counts[point]}", flush=True)
        time.sleep(float(os.environ.get("MUSCLERL_TEST_PAUSE_SECONDS", "600")))
