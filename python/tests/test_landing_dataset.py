"""examples/landing_dataset.py on a small descent (10 frames at 160x90), its output read back.

- The streamed run (as a user runs it): every file is there with its shape and channels, the
  poses are consistent (the JSON and the CSV agree, R is a rotation, K is the renderer's pinhole),
  and the camera descends towards the site.
- A run on uniform level-4 tiles: the rendered depth agrees with `Body.raycast` through the same
  tiles, from each frame's written pose, to the march's stopping tolerance (docs/python.md).
"""
import csv
import json
import math
import os
import subprocess
import sys
import tempfile

import numpy as np
import pytest

import regolith

SRC = os.environ["REGOLITH_SOURCE_DIR"]
EXAMPLE = os.path.join(SRC, "examples", "landing_dataset.py")
W, H, FRAMES = 160, 90, 10
# The raymarcher stops when the ray's radial gap to the surface is below hit_fraction x the
# pixel's angular size x the distance (RenderSettings::hitFraction = 0.25, a pixel spans
# 2 tan(fov / 2) / H radians), then refines; along the ray that gap is the distance error divided
# by the cosine of the incidence.
HIT_FRACTION = 0.25

pytestmark = pytest.mark.skipif(not hasattr(regolith, "Renderer"), reason="built without the engine")


def run_example(out, *extra):
    env = dict(os.environ)
    proc = subprocess.run([sys.executable, EXAMPLE, "--out", out, "--frames", str(FRAMES), "--size", f"{W}x{H}",
                           *extra], env=env, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    with open(os.path.join(out, "poses.json")) as f:
        return json.load(f)


def pixel_rays(frame, ys, xs):
    """The rays of pixels (row, column) from the written pose: R @ K^-1 [x + 0.5, y + 0.5, 1]."""
    K, R = np.array(frame["K"]), np.array(frame["R_body_from_camera"])
    uv = np.stack([xs + 0.5, ys + 0.5, np.ones(len(xs))], axis=-1)
    d = (R @ (np.linalg.inv(K) @ uv.T)).T
    return d / np.linalg.norm(d, axis=1, keepdims=True)


@pytest.fixture(scope="module")
def streamed():
    with tempfile.TemporaryDirectory() as d:
        yield d, run_example(d)


def test_every_frame_is_written_with_its_pose(streamed):
    out, ds = streamed
    frames = ds["frames"]
    assert len(frames) == FRAMES and ds["image_size"] == [W, H] and ds["tiles"] == "streamed"
    with open(os.path.join(out, "poses.csv")) as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == FRAMES
    agl = [f["agl_m"] for f in frames]
    assert agl[0] == pytest.approx(15000.0) and agl[-1] == pytest.approx(50.0)
    assert all(a > b for a, b in zip(agl, agl[1:])), "the camera descends"
    for f, row in zip(frames, rows):
        rgb, ch = regolith.read_image(os.path.join(out, f["files"]["rgb"]))
        assert rgb.shape == (H, W, 3) and rgb.dtype == np.uint8
        assert rgb.mean() > 10, "a lit image, not a black frame"
        depth, ch = regolith.read_image(os.path.join(out, f["files"]["depth"]))
        assert depth.shape == (H, W, 2) and depth.dtype == np.float32 and sorted(ch) == ["range", "z"]
        depth = depth[..., [ch.index("range"), ch.index("z")]]  # EXR keeps channels by name, not in order
        normal, ch = regolith.read_image(os.path.join(out, f["files"]["normal"]))
        assert normal.shape == (H, W, 3) and sorted(ch) == ["X", "Y", "Z"]
        normal = normal[..., [ch.index(c) for c in "XYZ"]]
        hit = np.isfinite(depth[..., 0])
        assert hit.mean() > 0.5, "the descent looks at the ground"
        assert (depth[..., 1][hit] <= depth[..., 0][hit] * (1 + 1e-6)).all(), "z-depth is at most the range"
        assert np.allclose(np.linalg.norm(normal[hit], axis=-1), 1.0, atol=1e-3)
        # The ground is about agl away along the optical axis's direction, no nearer than agl.
        assert np.nanmin(depth[..., 0]) > 0.5 * f["agl_m"]
        R = np.array(f["R_body_from_camera"])
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
        assert np.linalg.det(R) == pytest.approx(1.0)
        K = np.array(f["K"])
        assert K[0, 2] == W / 2 and K[1, 2] == H / 2 and K[0, 0] == K[1, 1]
        assert K[1, 1] == pytest.approx(0.5 * H / math.tan(math.radians(ds["fov_y_deg"]) / 2))
        # The CSV holds the JSON's pose: position and the quaternion of R.
        np.testing.assert_allclose([float(row[k]) for k in ("px_m", "py_m", "pz_m")], f["position_m"])
        w, x, y, z = (float(row[k]) for k in ("qw", "qx", "qy", "qz"))
        Rq = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                       [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                       [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
        np.testing.assert_allclose(Rq, R, atol=1e-9)


def test_depth_agrees_with_raycasts_through_the_same_tiles():
    """For sampled hit pixels of every frame, with the rays formed from the written pose:
    - the rendered hit point is within the march's stopping tolerance of the surface (radially:
      the Moon world is a sphere, so the surface radius at the point's latitude and longitude is
      the surface radius along its direction);
    - the CPU ray's first crossing is not before the rendered depth, beyond that tolerance
      (converted to a distance along the ray, / cos of the incidence);
    - and for at least 90 % of them the two depths agree to that tolerance. The others are rays
      that pass within the tolerance over a ridge far away (a hit for the march; the exact ray goes
      on to the ground behind it): the tolerance there is hundreds of metres of gap."""
    world = regolith.load_world("moon")
    assert world.description["shape"] == "sphere"  # radial gaps below are along the point's direction
    body = regolith.Body(world)
    worst_gap = 0.0
    agree = total = 0
    with tempfile.TemporaryDirectory() as out:
        ds = run_example(out, "--level", "4")
        assert ds["tiles"] == "uniform level 4"
        pixel_angle = 2 * math.tan(math.radians(ds["fov_y_deg"]) / 2) / H
        for f in ds["frames"]:
            depth, ch = regolith.read_image(os.path.join(out, f["files"]["depth"]))
            rng = depth[..., ch.index("range")].astype(np.float64)
            normal, ch = regolith.read_image(os.path.join(out, f["files"]["normal"]))
            normal = normal[..., [ch.index(c) for c in "XYZ"]].astype(np.float64)
            ys, xs = np.nonzero(np.isfinite(rng))
            pick = np.linspace(0, len(ys) - 1, 64).astype(int)
            ys, xs = ys[pick], xs[pick]
            d = pixel_rays(f, ys, xs)
            t = rng[ys, xs]
            o = np.array(f["position_m"])
            # The march stops when the radial gap is below this (then refines it to 1/16 of it);
            # the depth is stored as float32 (half an ulp).
            eps = HIT_FRACTION * pixel_angle * t + 2.0 ** -24 * t
            p = o + t[:, None] * d
            lat, lon, _ = body.body_to_geodetic(p)
            gap = np.linalg.norm(p, axis=1) - body.surface(lat, lon, source=4)["radius"]
            assert (np.abs(gap) <= eps).all(), f"frame {f['index']}: gap / tolerance {np.max(np.abs(gap) / eps)}"
            worst_gap = max(worst_gap, float(np.max(np.abs(gap) / eps)))
            # Grazing pixels are left out of the distance checks: the gap-to-distance factor
            # 1 / cos grows without bound there.
            cos = np.abs(np.sum(normal[ys, xs] * d, axis=1))
            keep = cos > 0.1
            assert keep.mean() > 0.8
            tol = (eps / cos)[keep]
            hit = body.raycast(np.tile(o, (int(keep.sum()), 1)), d[keep], source=4)
            dist = np.where(hit["hit"], hit["distance"], np.inf)
            assert (dist >= t[keep] - tol).all(), f"frame {f['index']}: the CPU ray crosses before the rendered depth"
            agree += int(np.sum(np.abs(dist - t[keep]) <= tol))
            total += int(keep.sum())
    assert agree >= 0.9 * total, f"only {agree} of {total} depths agree with the CPU ray casts"
    print(f"depth against raycast: {agree} of {total} agree to the stopping tolerance; "
          f"worst radial gap {worst_gap:.4f} of it")
