"""What bounds reading a recording on this machine, whatever the reader: the parts of
``read_trajectory``'s work that no decoder can skip, each timed alone in a fresh process.

    python benchmarks/read_floor.py FILE.mcap [FILE.mcap ...]

For each file (a recording of ``tracker plan``):

- **imports**: ``import tracker.record.read`` (numpy and the reader), a fresh interpreter;
- **fresh memory**: writing once into new arrays of the size ``read_trajectory`` returns (the kernel
  hands each page out zeroed: on a virtual machine a fault per 4 KiB or 2 MiB page);
- **decompression**: every chunk's zstd frame decompressed into one reused buffer, one thread (the
  chunks' CRC is not included);
- **the reader**: ``read_trajectory`` itself, whole process.

The floor printed is imports + fresh memory + decompression / 2 (two cores decompressing): what a
reader that decoded the rows for free would still take here. Issue 17 asks for 1 M samples/s.
"""

import argparse
from pathlib import Path
import subprocess
import sys
import time

ROOT = Path(__file__).resolve().parent.parent

_CHILD = {
    "imports": "import tracker.record.read",
    "memory": """
import numpy as np
from tracker.record.read import read_trajectory
nbytes = int(sys.argv[2])
t = time.perf_counter()
a = np.empty(nbytes, dtype=np.uint8)
a[:] = 1
print(time.perf_counter() - t)
""",
    "zstd": """
import zstandard
from mcap.reader import make_reader
with open(sys.argv[1], "rb") as f:
    data = f.read()
    chunks = make_reader(open(sys.argv[1], "rb")).get_summary().chunk_indexes
buffer = bytearray(max(c.uncompressed_size for c in chunks))
bodies = []
for c in chunks:
    at = c.chunk_start_offset + 9 + 8 + 8 + 8 + 4
    at += 4 + int.from_bytes(data[at:at + 4], "little")
    size = int.from_bytes(data[at:at + 8], "little")
    bodies.append((data[at + 8:at + 8 + size], c.uncompressed_size))
t = time.perf_counter()
for body, size in bodies:
    reader, view, got = zstandard.ZstdDecompressor().stream_reader(body), memoryview(buffer)[:size], 0
    while got < size:
        n = reader.readinto(view[got:])
        if not n:
            break
        got += n
print(time.perf_counter() - t, sum(size for _, size in bodies))
""",
    "read": """
from tracker.record.read import read_trajectory
t = time.perf_counter()
trj = read_trajectory(sys.argv[1])
arrays = sum(v.nbytes for v in vars(trj).values() if hasattr(v, "nbytes"))
print(time.perf_counter() - t, len(trj.time_ns), arrays)
""",
}


def child(kind, *args):
    """Run one part in a fresh interpreter; return ``(wall seconds of the process, printed numbers)``."""
    code = "import sys, time\n" + _CHILD[kind]
    start = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code, *map(str, args)], cwd=ROOT, capture_output=True, text=True,
                         check=True).stdout.split()
    return time.perf_counter() - start, [float(x) for x in out]


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("files", nargs="+", type=Path)
    parser.add_argument("--repeat", type=int, default=3, help="runs of each part; the minimum is printed")
    args = parser.parse_args()
    for path in args.files:
        best = {}
        for _ in range(args.repeat):
            parts = {"imports": child("imports")}
            parts["read"] = child("read", path)
            samples, arrays = int(parts["read"][1][1]), int(parts["read"][1][2])
            parts["memory"] = child("memory", path, arrays)
            parts["zstd"] = child("zstd", path)
            for kind, value in parts.items():
                if kind not in best or value[0] < best[kind][0]:
                    best[kind] = value
        imports = best["imports"][0]
        memory, (zstd, records) = best["memory"][1][0], best["zstd"][1]
        reader = best["read"][0]
        floor = imports + memory + zstd / 2
        print(f"{path}: {samples:,} samples, {arrays / 1e6:.0f} MB of arrays, {records / 1e6:.0f} MB of records")
        print(f"  imports {imports:.3f} s (process), fresh memory {memory:.3f} s ({arrays / memory / 1e9:.2f} GB/s), "
              f"zstd {zstd:.3f} s one thread ({records / zstd / 1e9:.2f} GB/s)")
        print(f"  floor {floor:.3f} s = {samples / floor / 1e6:.2f} M samples/s; the reader {reader:.3f} s "
              f"(process) = {samples / reader / 1e6:.2f} M samples/s, {reader / floor:.2f} x the floor")


if __name__ == "__main__":
    main()
