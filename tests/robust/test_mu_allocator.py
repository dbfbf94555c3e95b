"""The allocator warm-up of the batched μ code (robustfdi.robust.allocator): after it, a
batch's freed temporaries stay mapped, so the next batch is not page-faulted in anew."""

import platform
import resource

import numpy as np
import pytest

from robustfdi.robust.allocator import warm_allocator

glibc = pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's dynamic mmap threshold")


def _minor_faults():
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt


def _batch_of_temporaries():
    """Eight live 256-kB arrays (one complex (1000, 4, 4) batch each), written, then freed:
    the working set of one batched μ step."""
    arrays = [np.ones((1000, 4, 4), dtype=complex) for _ in range(8)]
    del arrays


@glibc
def test_a_repeated_batch_of_temporaries_is_not_faulted_in_again():
    warm_allocator()
    _batch_of_temporaries()
    before = _minor_faults()
    for _ in range(10):
        _batch_of_temporaries()
    # glibc's defaults (mmap threshold 128 kB, trim threshold twice the largest freed mmap block)
    # fault about 400 of the batch's 512 pages in again on every pass (measured: ~4000 here)
    assert _minor_faults() - before < 200
