"""The C allocator's thresholds, set once so that NumPy's large temporaries do not page-fault.

Every NumPy operation of the batched paths makes a new array of a chunk's size (16 384
fragments of float64 are 128 KiB; the lines' candidates are up to 700 KiB). With glibc's
defaults an allocation of 128 KiB or more is served by ``mmap`` and returned by ``munmap`` when
freed, or, once the dynamic threshold has risen, from the heap, whose top is given back to the
system whenever more than twice that threshold is free (``mallopt(3)``: M_MMAP_THRESHOLD,
M_TRIM_THRESHOLD). Either way the next temporary touches fresh pages, and each first touch is a
page fault. Measured on the lines benchmark scene alone (2026-12-17, this project's 2-core
machine; docs/performance.md, "The C allocator"): 3 400 minor faults per render and 30 ms,
against 5 faults and 13 ms with the thresholds below; the other triangle scenes took 500-1 600
faults per render.

:func:`tune` raises both thresholds with ``mallopt`` (glibc only; a no-op elsewhere):

* M_MMAP_THRESHOLD 32 MiB (glibc's own upper bound for the dynamic threshold on 64-bit
  systems): allocations below it come from the heap and are reused;
* M_TRIM_THRESHOLD 256 MiB: the heap keeps up to that much freed memory at its top instead
  of returning it at every free.

The price is memory the process keeps after a render (at most about the trim threshold more
than before, and what the heap's fragmentation holds); tracemalloc's peak (``conform bench``)
is unchanged. It is process-wide, like ``render``'s pause of the cyclic garbage collector, so it
is skipped where the user chose: ``RENDERER_MALLOC=default`` in the environment, or any of
glibc's own ``MALLOC_MMAP_THRESHOLD_`` / ``MALLOC_TRIM_THRESHOLD_`` variables set. Nothing
here changes a value the renderer computes, only where its arrays live.
"""

from __future__ import annotations

import ctypes
import os
import sys

# mallopt(3) parameters (glibc malloc.h)
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD = 32 << 20
TRIM_THRESHOLD = 256 << 20
OPT_OUT = "RENDERER_MALLOC"
_USER_SET = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_")

_state: str | None = None


def tune() -> str:
    """Set the thresholds once per process; returns what happened: ``"tuned"``, ``"opted out"``
    (the environment chose), or ``"unavailable"`` (no glibc ``mallopt``)."""
    global _state
    if _state is None:
        _state = _apply()
    return _state


def _apply() -> str:
    if os.environ.get(OPT_OUT, "").strip().lower() == "default" or any(v in os.environ for v in _USER_SET):
        return "opted out"
    if not sys.platform.startswith("linux"):
        return "unavailable"
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return "unavailable"
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    # mallopt returns 1 on success (glibc); musl's stub returns 0
    if mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD) != 1 or mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD) != 1:
        return "unavailable"
    return "tuned"


__all__ = ["tune", "OPT_OUT", "MMAP_THRESHOLD", "TRIM_THRESHOLD"]
