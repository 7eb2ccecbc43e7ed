"""Process-wide memory settings for CPU training; this module does not import torch.

A training iteration allocates and frees tens of megabytes of activations many times
over. With glibc's defaults, freed memory goes back to the kernel and comes back as fresh
4 KiB pages that fault in again, thousands per iteration. `tune_for_training` makes
PyTorch's large buffers use transparent huge pages and tells glibc to keep freed memory
in the heap. At the NTU-2P bench shapes an iteration then took about a tenth less in
alternating runs, with no page faults left (``docs/performance.md``). The computation
is the same.
"""

from __future__ import annotations

import ctypes
import os
import sys

OPT_OUT_VARIABLE = "ACTFORMER_DEFAULT_ALLOCATOR"  # "1": leave both settings alone
THP_VARIABLE = "THP_MEM_ALLOC_ENABLE"  # read by PyTorch's CPU allocator at its first allocation
MMAP_THRESHOLD = 32 * 2**20  # glibc's largest allowed: blocks up to 32 MiB come from the heap
TRIM_THRESHOLD = 2**31 - 1  # never give the heap's free top back to the kernel
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # mallopt parameters (malloc.h)


def tune_for_training() -> dict[str, bool]:
    """Apply both settings where they can be applied; says which were.

    Huge pages need this call before ``torch`` is imported (PyTorch reads the variable
    once), and an explicit ``THP_MEM_ALLOC_ENABLE`` in the environment wins. The heap
    settings need glibc, and apply to later allocations. ``ACTFORMER_DEFAULT_ALLOCATOR=1``
    turns both off (for comparisons).
    """
    if os.environ.get(OPT_OUT_VARIABLE) == "1":
        return {"huge_pages": False, "heap": False}
    huge_pages = "torch" not in sys.modules
    if huge_pages:
        os.environ.setdefault(THP_VARIABLE, "1")
    heap = False
    if sys.platform.startswith("linux"):
        try:
            mallopt = ctypes.CDLL("libc.so.6").mallopt
        except (OSError, AttributeError):  # not glibc
            mallopt = None
        if mallopt is not None:
            heap = bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD))
            heap = bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD)) and heap
    return {"huge_pages": huge_pages and os.environ[THP_VARIABLE] == "1", "heap": heap}
