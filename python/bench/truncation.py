#!/usr/bin/env python3
"""What band limiting leaves out of each level's tiles, per world (docs/streaming.md).

Draws N random points, uniform on the sphere (seeded), and compares each level's Hermite tiles
(`Body.surface(..., source=level)`) with direct evaluation of the full height graph
(`source="reference"`). Prints, per world and level, the mean and RMS of tile - full in metres
and the mean's share of the RMS; with --between, the RMS and largest change of the surface from
each listed level to the next instead (what a camera sees move when finer tiles replace coarser
ones). Prints figures; never asserts.

    PYTHONPATH=build/python python3 python/bench/truncation.py [WORLD ...] [--levels 4,7,10,13] [--n 20000]
    PYTHONPATH=build/python python3 python/bench/truncation.py earth --levels 4,5,6,7,8,9,10,11,12 --between
"""
import argparse

import numpy as np

import regolith


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("worlds", nargs="*", default=["default", "moon", "mars", "earth", "rubble"])
    ap.add_argument("--levels", default="4,7,10,13")
    ap.add_argument("--n", type=int, default=20000)
    ap.add_argument("--between", action="store_true")
    a = ap.parse_args()
    rng = np.random.default_rng(1)
    lat = np.degrees(np.arcsin(rng.uniform(-1, 1, a.n)))
    lon = rng.uniform(-180, 180, a.n)
    levels = [int(x) for x in a.levels.split(",")]
    if a.between:
        print("world     levels    RMS change (m)  largest (m)")
        for w in a.worlds:
            body = regolith.Body(regolith.load_world(w))
            prev = None
            for level in levels:
                h = body.surface(lat, lon, source=level)["height"]
                if prev is not None:
                    d = h - prev[1]
                    print(f"{w:9s} {prev[0]:2d} -> {level:2d} {np.sqrt(np.mean(d * d)):14.4g} {np.abs(d).max():12.4g}",
                          flush=True)
                prev = (level, h)
        return
    print("world     level   mean (m)    RMS (m)  mean/RMS")
    for w in a.worlds:
        body = regolith.Body(regolith.load_world(w))
        ref = body.surface(lat, lon, source="reference")["height"]
        for level in levels:
            d = body.surface(lat, lon, source=level)["height"] - ref
            rms = float(np.sqrt(np.mean(d * d)))
            share = abs(float(d.mean())) / rms if rms > 0 else 0.0
            print(f"{w:9s} {level:5d} {d.mean():10.3f} {rms:10.3f}  {share:8.2f}", flush=True)


if __name__ == "__main__":
    main()
