"""The `regolith` Python module against the C++ library (docs/python.md).

Run by ctest (python.module) with PYTHONPATH pointing at the build tree's module and
REGOLITH_PYTHON_ORACLE at the C++ program that computes the same queries through the C++ API.
"""
import os
import subprocess
import tempfile

import numpy as np
import pytest

import regolith

SRC = os.environ["REGOLITH_SOURCE_DIR"]
ORACLE = os.environ["REGOLITH_PYTHON_ORACLE"]


@pytest.fixture(scope="module", params=["default", "moon"])
def oracle(request):
    world = os.path.join(SRC, "worlds", request.param + ".toml")
    with tempfile.TemporaryDirectory() as d:
        subprocess.run([ORACLE, world, d], check=True)
        data = {n: np.fromfile(os.path.join(d, n + ".bin"), dtype=np.float64)
                for n in ("q_in", "q_out", "r_in", "r_out", "tile_meta")}
        data["tile"] = np.fromfile(os.path.join(d, "tile.bin"), dtype=np.float32)
        data["body"] = regolith.Body(regolith.load_world(world))
        yield data


def test_queries_equal_the_cpp_results_bit_for_bit(oracle):
    b = oracle["body"]
    q = oracle["q_in"].reshape(-1, 2)
    expect = oracle["q_out"].reshape(-1, 3, 10)
    for k, source in enumerate([None, "reference", 7]):
        s = b.surface(q[:, 0], q[:, 1], source=source)
        got = np.column_stack([s["height"], s["radius"], s["geodetic_height"], s["slope_deg"],
                               s["normal"], s["point"]])
        # Exact equality: the same C++ code, the same inputs (a cell, a tile or the graph).
        np.testing.assert_array_equal(got, expect[:, k, :], err_msg=f"source {source}")


def test_ray_hits_equal_the_cpp_results_bit_for_bit(oracle):
    b = oracle["body"]
    r = oracle["r_in"].reshape(-1, 2, 3)
    expect = oracle["r_out"].reshape(-1, 8)
    h = b.raycast(r[:, 0], r[:, 1], source=6)
    np.testing.assert_array_equal(h["hit"], expect[:, 0] == 1.0)
    assert h["hit"].any() and not h["hit"].all(), "the rays include hits and misses"
    m = h["hit"]
    np.testing.assert_array_equal(h["distance"][m], expect[m, 1])
    np.testing.assert_array_equal(h["point"][m], expect[m, 2:5])
    np.testing.assert_array_equal(h["normal"][m], expect[m, 5:8])
    assert np.isnan(h["distance"][~m]).all()


def test_tiles_equal_the_cpp_tiles_bit_for_bit(oracle):
    t = oracle["body"].tile(2, 5, 7, 9)
    n, pad, ref = oracle["tile_meta"][:3]
    assert (t["N"], t["padding"], t["height_ref"]) == (int(n), int(pad), ref)
    s = int(n + 2 * pad)
    assert t["texels"].shape == (s, s, 4) and t["texels"].dtype == np.float32
    np.testing.assert_array_equal(t["texels"].reshape(-1), oracle["tile"])
    assert t["key"] == "f2/L5/x7/y9"


def test_errors_carry_the_world_files_line():
    with pytest.raises(regolith.Error, match=r"bad\.toml:3:\d+: .*radius"):
        regolith.parse_world('[shape]\ntype = "sphere"\nradius = -5.0\n', "bad.toml")
    with pytest.raises(regolith.Error, match="no such world"):
        regolith.load_world("no-such-world-here")


def test_shipped_worlds_load_by_name():
    w = regolith.load_world("earth")
    d = w.description
    assert d["body"] == "planet" and d["shape"] == "ellipsoid" and len(d["layers"]) > 0


@pytest.mark.parametrize("dtype", [np.float64, np.float32, np.int32, np.int64, np.uint8])
def test_every_real_dtype_and_shape_is_accepted(dtype):
    b = regolith.Body(regolith.load_world("default"))
    lat = np.array([[0, 10, 20], [30, 40, 50]], dtype=dtype)
    lon = np.array([[5, 15, 25], [35, 45, 55]], dtype=dtype)
    s = b.surface(lat, lon)
    assert s["height"].shape == (2, 3) and s["normal"].shape == (2, 3, 3) and s["height"].dtype == np.float64
    ref = b.surface(lat.astype(np.float64).ravel(), lon.astype(np.float64).ravel())
    np.testing.assert_array_equal(s["height"].ravel(), ref["height"])
    # Scalars are 0-d arrays.
    assert b.surface(10.0, 20.0)["height"].shape == ()


def test_wrong_dtypes_shapes_and_values_are_refused_by_name():
    b = regolith.Body(regolith.load_world("default"))
    with pytest.raises(ValueError, match="lat: expected real numbers"):
        b.surface(np.array(["a", "b"]), np.array([1.0, 2.0]))
    with pytest.raises(ValueError, match="lat: expected real numbers"):
        b.surface(np.array([1 + 2j]), np.array([1.0]))
    with pytest.raises(ValueError, match="same shape"):
        b.surface(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="origins: expected shape"):
        b.raycast(np.zeros((4, 2)), np.zeros((4, 2)))
    with pytest.raises(ValueError, match="source"):
        b.surface(0.0, 0.0, source="bogus")
    with pytest.raises(regolith.Error, match="latitude"):
        b.surface(np.array([95.0]), np.array([0.0]))


def test_frames_and_coordinates_round_trip():
    b = regolith.Body(regolith.load_world("earth"))
    lat, lon, h = np.array([10.0, -45.0]), np.array([20.0, 170.0]), np.array([100.0, 2500.0])
    p = b.geodetic_to_body(lat, lon, h)
    assert p.shape == (2, 3)
    la, lo, hh = b.body_to_geodetic(p)
    np.testing.assert_allclose(la, lat, atol=1e-9)
    np.testing.assert_allclose(lo, lon, atol=1e-9)
    np.testing.assert_allclose(hh, h, atol=1e-6)
    e = b.enu_frame(lat, lon)
    assert e.shape == (2, 3, 3)
    np.testing.assert_allclose(np.einsum("nij,nkj->nik", e, e), np.broadcast_to(np.eye(3), (2, 3, 3)), atol=1e-12)


def read_png_rgb8(path):
    """A minimal PNG reader for 8-bit RGB, non-interlaced (what worldgen render writes)."""
    import struct
    import zlib
    data = open(path, "rb").read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat, w = 8, b"", 0
    while pos < len(data):
        n, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + n]
        if kind == b"IHDR":
            w, h, depth, color, _, _, interlace = struct.unpack(">IIBBBBB", body)
            assert (depth, color, interlace) == (8, 2, 0)
        elif kind == b"IDAT":
            idat += body
        pos += 12 + n
    raw = zlib.decompress(idat)
    stride = 3 * w
    out = np.zeros((h, stride), dtype=np.int32)
    prev = np.zeros(stride, dtype=np.int32)
    for y in range(h):
        f = raw[y * (stride + 1)]
        line = np.frombuffer(raw, dtype=np.uint8, count=stride, offset=y * (stride + 1) + 1).astype(np.int32)
        cur = np.zeros(stride, dtype=np.int32)
        for x in range(stride):
            a = cur[x - 3] if x >= 3 else 0
            b, c = prev[x], (prev[x - 3] if x >= 3 else 0)
            if f == 0:
                p = 0
            elif f == 1:
                p = a
            elif f == 2:
                p = b
            elif f == 3:
                p = (a + b) // 2
            else:
                pa, pb, pc = abs(b - c), abs(a - c), abs(a + b - 2 * c)
                p = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
            cur[x] = (line[x] + p) & 255
        out[y], prev = cur, cur
    return out.reshape(h, w, 3).astype(np.uint8)


needs_render = pytest.mark.skipif(not hasattr(regolith, "render") or not os.environ.get("REGOLITH_WORLDGEN"),
                                  reason="built without the engine")


@needs_render
def test_render_matches_worldgen_render_and_its_ground_truth():
    world = os.path.join(SRC, "worlds", "moon.toml")
    b = regolith.Body(regolith.load_world(world))
    cam = (10.0, 20.0, 9000.0, 45.0, -20.0)  # the ground is at 3.2 km here
    r = regolith.render(b, camera=cam, size=(96, 54), outputs=("rgb", "depth", "normal", "latlon"))
    assert r["rgb"].shape == (54, 96, 3) and r["rgb"].dtype == np.uint8
    assert r["depth"].shape == (54, 96) and r["normal"].shape == (54, 96, 3) and r["latlon"].shape == (54, 96, 2)
    with tempfile.TemporaryDirectory() as d:
        png = os.path.join(d, "w.png")
        subprocess.run([os.environ["REGOLITH_WORLDGEN"], "render", world, "--camera", ",".join(map(str, cam)),
                        "--size", "96x54", "--frames", "1", "-o", png], check=True, capture_output=True)
        # The same camera, settings and code: the same pixels.
        np.testing.assert_array_equal(r["rgb"], read_png_rgb8(png))
    hit = np.isfinite(r["depth"])
    assert hit.mean() > 0.5, "the view looks at the ground"
    assert (r["depth"][hit] > 1000.0).all(), "the camera is above the ground, 5.8 km over it"
    assert (np.abs(np.linalg.norm(r["normal"][hit], axis=-1) - 1) < 1e-3).all()
    # The ground-truth channels agree with each other: the lat/lon of each hit is the geodetic
    # position of camera + depth x the pixel's ray (the raymarcher's ray, formed as the shader
    # forms it).
    ys, xs = np.nonzero(hit)
    pick = np.linspace(0, len(ys) - 1, 60).astype(int)
    c = r["camera"]
    pos, fw, up = (np.array(c[k]) for k in ("position", "forward", "up"))
    right = np.cross(fw, up)
    right /= np.linalg.norm(right)
    up2 = np.cross(right, fw)
    ty = np.tan(np.radians(c["fov_y_deg"]) / 2)
    tx = ty * 96 / 54
    nx, ny = (xs[pick] + 0.5) / 96 * 2 - 1, (ys[pick] + 0.5) / 54 * 2 - 1
    dirs = (fw + nx[:, None] * tx * right - ny[:, None] * ty * up2).astype(np.float32).astype(np.float64)
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    pts = pos + r["depth"][ys[pick], xs[pick]][:, None] * dirs
    la, lo, _ = b.body_to_geodetic(pts)
    np.testing.assert_allclose(r["latlon"][ys[pick], xs[pick]], np.column_stack([la, lo]), atol=1e-9)


@needs_render
def test_a_kept_renderer_gives_the_one_shot_pixels_and_the_pose():
    """Renderer keeps the device, pipelines and streamed tiles across frames; each frame equals
    what a fresh regolith.render gives for its camera, and the pose (K, R) forms the same rays."""
    b = regolith.Body(regolith.load_world("moon"))
    r = regolith.Renderer(b, size=(96, 54), outputs=("rgb", "depth"))
    for cam in [(10.0, 20.0, 9000.0, 45.0, -20.0), (10.3, 20.2, 6000.0, 90.0, -45.0), (10.0, 20.0, 9000.0, 45.0, -20.0)]:
        kept = r.render(cam)
        fresh = regolith.render(b, camera=cam, size=(96, 54), outputs=("rgb", "depth"))
        np.testing.assert_array_equal(kept["rgb"], fresh["rgb"])
        np.testing.assert_array_equal(kept["depth"], fresh["depth"])  # NaN (sky) where the other has it
        c = kept["camera"]
        assert c["geodetic"] == list(cam)
        K, R = np.array(c["K"]), np.array(c["R_body_from_camera"])
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        # The pinhole's ray through a pixel is the shader's (forward + nx tx right - ny ty up).
        fw, up = np.array(c["forward"]), np.array(c["up"])
        right = np.cross(fw, up) / np.linalg.norm(np.cross(fw, up))
        ty = np.tan(np.radians(c["fov_y_deg"]) / 2)
        for x, y in [(0, 0), (95, 53), (40, 17)]:
            ray = R @ np.linalg.solve(K, [x + 0.5, y + 0.5, 1.0])
            nx, ny = (x + 0.5) / 96 * 2 - 1, (y + 0.5) / 54 * 2 - 1
            shader = fw + nx * ty * 96 / 54 * right - ny * ty * np.cross(right, fw)
            np.testing.assert_allclose(ray / np.linalg.norm(ray), shader / np.linalg.norm(shader), atol=1e-12)
    sun = np.array([1.0, 2.0, 2.0])
    r.sun = sun
    np.testing.assert_allclose(r.sun, sun / 3)
    with pytest.raises(ValueError, match="sun"):
        r.sun = (0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="level"):
        regolith.Renderer(b, level=5, max_tiles=1536)  # 6144 tiles
    with pytest.raises(ValueError, match="fov_y_deg"):
        regolith.Renderer(b, fov_y_deg=0.0)
    # A World renders as its Body does.
    w = regolith.render(regolith.load_world("moon"), camera=(10.0, 20.0, 9000.0, 45.0, -20.0), size=(96, 54))
    np.testing.assert_array_equal(w["rgb"], regolith.render(b, camera=(10.0, 20.0, 9000.0, 45.0, -20.0), size=(96, 54))["rgb"])
