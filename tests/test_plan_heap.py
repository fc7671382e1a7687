"""tracker.plan.heap: freed heap memory goes back to the system; the threads share the main arena."""

import subprocess
import sys
import textwrap

import pytest

from tracker.plan import heap

needs_glibc = pytest.mark.skipif(heap._libc() is None, reason="glibc's malloc_trim and mallopt are not here")


@needs_glibc
def test_freed_chunk_sized_arrays_stay_resident_until_released():
    """Arrays of 200 kB freed after a 40 MB one (which lifts glibc's mmap threshold) stay in the heap, resident; the
    release gives them back. In a fresh process, whose heap nothing else touches."""
    script = textwrap.dedent("""
        import numpy as np
        from tracker.plan.heap import release_freed_memory

        def rss_mb():
            with open("/proc/self/status") as status:
                return next(int(line.split()[1]) for line in status if line.startswith("VmRSS:")) / 1024

        big = np.ones(5_000_000)  # 40 MB: mmapped, and freeing it lifts the threshold to its size
        del big
        blocks = [np.ones(25_000) for _ in range(1000)]  # 200 MB of 200 kB arrays, now from the heap
        keep = blocks[-1]  # the heap's top stays in use: only a trim of the whole heap gives the rest back
        del blocks
        before = rss_mb()
        print(before, rss_mb() if not release_freed_memory() else rss_mb(), float(keep[0]))
    """)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True, timeout=120)
    before, after, _ = (float(v) for v in out.stdout.split())
    assert before - after > 150.0, (before, after)


@needs_glibc
def test_one_arena_is_set_within_its_block():
    with heap.one_arena() as done:
        assert done is True
    assert heap.release_freed_memory() is True
