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
