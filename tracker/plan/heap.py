"""The process heap under a plan: give freed memory back, and keep the worker threads' allocations in one arena.

A plan at 1 kHz holds ~480 MB of arrays (issue 17 asks for <= 600 MB of peak RSS). Arrays above glibc's
mmap threshold go back to the system when freed, but that threshold rises to 32 MB once large arrays are
freed, so every later chunk-sized temporary (the pose work's, the limit checks', the writer's blocks) is
carved from the heap, and the holes it leaves stay resident until ``malloc_trim``. Threads get arenas of
their own (up to 8 per core), which the main thread never reuses. Both calls do nothing off glibc.
Measured with ``benchmarks/bench_plan.py --rates 1000`` (peak RSS, whole process): see ``benchmarks/results.md``.
"""

import contextlib
import ctypes
import functools

M_ARENA_MAX = -8  # glibc's malloc.h


@functools.cache
def _libc():
    """glibc's ``malloc_trim`` and ``mallopt`` as ``(trim, opt)``, or None where they are not to be had."""
    try:
        libc = ctypes.CDLL(None)
        trim, opt = libc.malloc_trim, libc.mallopt
    except (AttributeError, OSError):  # not glibc (musl, macOS, Windows)
        return None
    trim.argtypes, trim.restype = [ctypes.c_size_t], ctypes.c_int
    opt.argtypes, opt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return trim, opt


def release_freed_memory():
    """Give the heap memory freed so far back to the system (glibc's ``malloc_trim(0)``: the free pages of every
    arena, not only the heap's top). Return True when it was called. Cheap (well under a millisecond here);
    the cost is the page faults when the memory is used again, so it is called between stages, not per block."""
    libc = _libc()
    if libc is None:
        return False
    libc[0](0)
    return True


@contextlib.contextmanager
def one_arena():
    """Within the block, have every thread started allocate in the main arena (``mallopt(M_ARENA_MAX, 1)``), where
    :func:`release_freed_memory` and the main thread's own allocations reuse what the pose pool and the
    writer's thread free; glibc's default (0: as many as its rule for the cores) again after it, for the
    threads started later in the process (a test run that plans in-process, then tracks). At 1 kHz: ~20-30 MB
    less peak RSS for the same CPU (numpy allocates per array, not per element, so the threads hardly
    contend for the arena's lock). Yields True when it was set."""
    libc = _libc()
    done = libc is not None and libc[1](M_ARENA_MAX, 1) == 1
    try:
        yield done
    finally:
        if done:
            libc[1](M_ARENA_MAX, 0)
