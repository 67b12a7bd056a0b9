"""How a process that handles a camera's clouds asks glibc's malloc to keep freed memory for reuse.

A 640x480 cloud makes some 10 MB of numpy temporaries, most of them above glibc's mmap threshold (128 kB, raised as
large blocks are freed): each comes from a fresh mmap, and freed memory at the top of the heap goes back to the
kernel beyond the trim threshold, so every cloud's temporaries are page-faulted in again. Fixed thresholds keep
them in the heap: 0.5-1 ms less per 640x480 cloud (bench/callback_bench.py, with and without), and the resident
size stays at the largest cloud's working set instead of going up and down with each one (bench/soak.py). For a
long-running process only (perception_node calls it): a library must not change its caller's allocator.
"""
import ctypes
import ctypes.util

_M_TRIM_THRESHOLD = -1   # glibc's malloc.h
_M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_BYTES = 32 << 20   # the ceiling of glibc's own dynamic threshold; larger blocks still use mmap
TRIM_THRESHOLD_BYTES = 256 << 20


def keep_freed_memory(mmap_threshold_bytes=MMAP_THRESHOLD_BYTES, trim_threshold_bytes=TRIM_THRESHOLD_BYTES):
    """Set glibc's mmap and trim thresholds (mallopt) for this process; True when both took, False where there is
    no glibc (the process then runs as before)."""
    try:
        mallopt = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6").mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return (mallopt(_M_MMAP_THRESHOLD, int(mmap_threshold_bytes)) == 1
            and mallopt(_M_TRIM_THRESHOLD, int(trim_threshold_bytes)) == 1)
