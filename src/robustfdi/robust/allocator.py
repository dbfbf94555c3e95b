"""Keep the batched kernels' temporaries on the heap (glibc), once per process.

The batched μ code (:func:`robustfdi.robust.mu.mussv`) creates many short-lived arrays of
0.1–2 MB (e.g. 1000 complex 4×4 matrices are 256 kB).  glibc's ``malloc`` serves blocks
above its mmap threshold (128 kB at start) by ``mmap`` and returns them at ``free``, and it
trims free memory above its trim threshold at the top of the heap back to the system, so
each call page-faults the same memory in again: 900 faults per complex ``mussv`` on 1000
frequencies and 14 000–18 000 (56–68 ms of system time) per mixed one were measured here,
and a page fault costs far more on a loaded virtual machine than the arithmetic it serves.

glibc raises both thresholds by itself when a block that came from ``mmap`` is freed (to
that block's size, and the trim threshold to twice that; the "dynamic mmap threshold" of
``mallopt(3)``).  :func:`warm_allocator` frees one such block of :data:`WARM_BYTES` (never
touched, so it costs two system calls and no page faults), after which blocks up to that size
come from the heap and up to twice that stays mapped.  That is the state a long numpy
session reaches on its own after freeing any large array; nothing else changes.  Where the
C library is not glibc, or the thresholds were set explicitly (``mallopt``,
``MALLOC_MMAP_THRESHOLD_``), the allocation is a harmless no-op.
"""

from __future__ import annotations

import numpy as np

__all__ = ["warm_allocator", "WARM_BYTES"]

# The block freed once; glibc's dynamic threshold follows freed blocks up to 32 MB (64-bit).
WARM_BYTES = 1 << 24

_warm = False


def warm_allocator() -> None:
    """Free one :data:`WARM_BYTES` block (first call in a process only); see the module."""
    global _warm
    if not _warm:
        np.empty(WARM_BYTES, dtype=np.uint8)
        _warm = True
