#!/usr/bin/env python3
"""Batch height queries from Python against the same batch in C++ (docs/python.md).

Draws N random (lat, lon) points (uniform on the sphere, seeded), then alternates runs of
`Body.surface(lat, lon)` and of bench_batch_surface (the same calls in C++: directions from
latitude and longitude, then Body::surfaceBatch), each on a fresh Body, and prints every time
and the ratio of the best runs. Prints figures; never asserts.

    PYTHONPATH=build/python python3 python/bench/bench_batch.py build/bin/bench_batch_surface [WORLD] [N]
"""
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

import regolith


def main():
    exe = sys.argv[1]
    world = regolith.load_world(sys.argv[2] if len(sys.argv) > 2 else "earth")
    n = int(sys.argv[3]) if len(sys.argv) > 3 else 1_000_000
    rng = np.random.default_rng(5)
    lat = np.degrees(np.arcsin(rng.uniform(-1, 1, n)))
    lon = rng.uniform(-180, 180, n)
    py, cpp = [], []
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "latlon.bin")
        np.column_stack([lat, lon]).astype(np.float64).tofile(path)
        for run in range(3):
            body = regolith.Body(world)
            t0 = time.perf_counter()
            s = body.surface(lat, lon)
            py.append(time.perf_counter() - t0)
            print(f"python run {run}: {n} points in {py[-1]:.3f} s (mean height {s['height'].mean():.1f} m)", flush=True)
            out = subprocess.run([exe, world.description["file"], path, "1"], check=True, capture_output=True, text=True)
            line = out.stdout.splitlines()[0]
            cpp.append(float(line.split(" in ")[1].split(" s")[0]))
            print(line, flush=True)
    print(f"{world.description['name']}, {n} points: best python {min(py):.3f} s, best c++ {min(cpp):.3f} s; "
          f"python runs at {min(cpp) / min(py):.2f}x the speed of c++")


if __name__ == "__main__":
    main()
