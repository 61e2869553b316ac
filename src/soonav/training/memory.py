"""Keep the memory a training or scoring process frees for its next allocations (glibc's malloc).

A training iteration allocates and frees the same large tensors every step (a replay's ``[T B 36, H]`` views are
16-35 MB). glibc serves each allocation above its mmap threshold (128 kB, raised only as far as the largest block
freed so far) with a fresh ``mmap`` and hands it back on ``free``, and trims the heap's top past twice that, so
every such tensor is faulted in again page by page: 9,000-42,000 minor page faults an iteration of the followers at
batch 64 on fao-synth, 6-30x fewer held (``benchmarks/train.py`` counts them; the speed gain is inside this
machine's swing, see the README's Speed table). With the threshold at :data:`MMAP_THRESHOLD` and the trim threshold
at :data:`TRIM_THRESHOLD` the freed blocks stay in the heap and the next step re-uses them.

``train.hold_freed_memory`` turns it on for the process (the trainer, ``evaluate_run`` and ``soonav predict`` call
:func:`hold_freed_memory`); it changes no number a run computes, only how often the kernel maps memory in, and the
process keeps its peak footprint between iterations instead of returning it (the peak itself is measured in
``benchmarks/train.py``). Other C libraries (musl, macOS) are left as they are.
"""

from __future__ import annotations

import ctypes
import ctypes.util

#: ``mallopt`` parameter numbers (glibc's ``malloc.h``).
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
#: Blocks up to this size come from the heap (a fixed threshold also turns glibc's moving one off).
MMAP_THRESHOLD = 256 << 20
#: Free memory at the heap's top is returned to the system past this much only.
TRIM_THRESHOLD = 1 << 30

_held = False


def _mallopt():
    """glibc's ``mallopt`` (None elsewhere)."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        gnu = ctypes.CDLL(None).gnu_get_libc_version  # glibc only: musl's mallopt does nothing
    except (OSError, AttributeError):
        return None
    mallopt = getattr(libc, "mallopt", None)
    if mallopt is None or not gnu:
        return None
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return mallopt


def hold_freed_memory() -> bool:
    """Set this process's malloc to keep freed blocks for re-use (once; later calls do nothing). True when glibc
    took both settings (now or earlier), False where there is no glibc or it refused one."""
    global _held
    if _held:
        return True
    mallopt = _mallopt()
    if mallopt is None:
        return False
    _held = bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) & bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
    return _held
