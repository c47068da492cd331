#!/usr/bin/env python3
"""A synthetic landing dataset: a descent over the Moon, rendered with per-pixel ground truth.

Flies a camera down towards a landing site, from 15 km above the ground to 50 m, and writes for
every frame the rendered image, the distance along each pixel's ray, the surface normal, and the
camera's pose and intrinsics:

    OUT/rgb/000000.png         8-bit sRGB image, H x W x 3
    OUT/depth/000000.exr       float32 channels "range" (metres along the pixel's ray) and "z"
                               (metres along the optical axis); NaN where the ray sees sky
                               (EXR keeps channels by name: look them up by name)
    OUT/normal/000000.exr      float32 "X", "Y", "Z": the unit surface normal in the body frame;
                               NaN for sky
    OUT/poses.json             the dataset: world, image size, conventions, and per frame its
                               files, time, geodetic pose, position, R_body_from_camera and K
    OUT/poses.csv              the same poses, one row per frame (position and a quaternion)

Conventions (also in poses.json): the body frame of the world (metres; +Z the rotation axis,
+X through longitude 0); cameras in OpenCV's axes (x right, y down, z forward); a pixel (u, v)
with u = column + 0.5, v = row + 0.5 sees the ray R_body_from_camera @ K^-1 [u, v, 1] from
`position`. Every file is written under a temporary name, checked, then renamed.

Run from the build tree with PYTHONPATH=build/python (docs/python.md):

    python3 examples/landing_dataset.py --out landing --frames 60 --size 640x360
"""
import argparse
import csv
import json
import math
import os
import sys
import tempfile
import time

import numpy as np

import regolith


def parse_args(argv):
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, help="output folder (created; files in it are replaced)")
    p.add_argument("--world", default="moon", help="world file or shipped world name (default: moon)")
    p.add_argument("--site", default="-8.5,15.5", help="landing site lat,lon in degrees")
    p.add_argument("--heading", type=float, default=60.0, help="direction of flight, degrees from north")
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--size", default="640x360", help="WxH pixels")
    p.add_argument("--start-agl", type=float, default=15000.0, help="first height above the ground, m")
    p.add_argument("--end-agl", type=float, default=50.0, help="last height above the ground, m")
    p.add_argument("--range-km", type=float, default=40.0, help="ground distance to the site at the start")
    p.add_argument("--fov", type=float, default=60.0, help="vertical field of view, degrees")
    p.add_argument("--sun", default=None,
                   help="azimuth,elevation of the sun at the site, degrees (default: from the left of the "
                        "flight, 30 degrees up); fixed in the body frame for the whole descent")
    p.add_argument("--method", default="hermite")
    p.add_argument("--look", default="full", help="full (atmosphere, shadows, materials) or plain")
    p.add_argument("--level", type=int, default=None,
                   help="a uniform tile level instead of streamed tiles (what tests compare against raycasts)")
    p.add_argument("--duration", type=float, default=120.0, help="seconds from the first frame to the last")
    a = p.parse_args(argv)
    try:
        w, h = (int(v) for v in a.size.lower().split("x"))
        lat, lon = (float(v) for v in a.site.split(","))
        a.sun_az, a.sun_el = (float(v) for v in a.sun.split(",")) if a.sun else (a.heading - 90.0, 30.0)
    except ValueError:
        p.error("--size is WxH and --site is lat,lon")
    if not (1 <= a.frames <= 100000):
        p.error("--frames: 1 to 100000")
    if not (0 < a.end_agl <= a.start_agl):
        p.error("--end-agl and --start-agl: 0 < end <= start")
    if not (-90 <= lat <= 90 and -180 <= lon <= 180 and a.range_km >= 0 and a.duration > 0):
        p.error("--site lat in [-90, 90], lon in [-180, 180]; --range-km >= 0; --duration > 0")
    a.width, a.height, a.site_lat, a.site_lon = w, h, lat, lon
    return a


def destination(lat, lon, bearing_deg, distance_m, radius_m):
    """The point `distance_m` from (lat, lon) along `bearing_deg` on a sphere (the trajectory's
    ground track; the poses written are the renderer's own, exact)."""
    la, lo, b, d = math.radians(lat), math.radians(lon), math.radians(bearing_deg), distance_m / radius_m
    la2 = math.asin(math.sin(la) * math.cos(d) + math.cos(la) * math.sin(d) * math.cos(b))
    lo2 = lo + math.atan2(math.sin(b) * math.sin(d) * math.cos(la), math.cos(d) - math.sin(la) * math.sin(la2))
    return math.degrees(la2), (math.degrees(lo2) + 540.0) % 360.0 - 180.0


def trajectory(a, body):
    """Per frame (time, lat, lon, altitude, height above ground, heading, pitch): the height falls
    geometrically (a landing camera sees the scale change evenly), the ground distance to the site
    shrinks as (1 - s)^2 (braking), and the camera tilts from 30 to 80 degrees below the horizon."""
    out = []
    for i in range(a.frames):
        s = i / (a.frames - 1) if a.frames > 1 else 1.0
        agl = a.start_agl * (a.end_agl / a.start_agl) ** s
        back = a.range_km * 1000.0 * (1.0 - s) ** 2
        lat, lon = destination(a.site_lat, a.site_lon, a.heading + 180.0, back, body.reference_radius)
        ground = body.surface(np.array([lat]), np.array([lon]), source="reference")["geodetic_height"][0]
        pitch = -30.0 - 50.0 * s
        out.append((s * a.duration, lat, lon, float(ground) + agl, agl, a.heading, pitch))
    return out


def quaternion(R):
    """(w, x, y, z) of a rotation matrix, w >= 0."""
    m = np.asarray(R)
    w = math.sqrt(max(0.0, 1.0 + m[0, 0] + m[1, 1] + m[2, 2])) / 2
    x = math.copysign(math.sqrt(max(0.0, 1.0 + m[0, 0] - m[1, 1] - m[2, 2])) / 2, m[2, 1] - m[1, 2])
    y = math.copysign(math.sqrt(max(0.0, 1.0 - m[0, 0] + m[1, 1] - m[2, 2])) / 2, m[0, 2] - m[2, 0])
    z = math.copysign(math.sqrt(max(0.0, 1.0 - m[0, 0] - m[1, 1] + m[2, 2])) / 2, m[1, 0] - m[0, 1])
    return w, x, y, z


def write_text(path, text):
    """`text` to `path` through a temporary file in the same folder, then a rename."""
    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(path), prefix=".tmp-")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        os.unlink(tmp)
        raise


def main(argv=None):
    a = parse_args(sys.argv[1:] if argv is None else argv)
    world = regolith.load_world(a.world)
    body = regolith.Body(world)
    for sub in ("rgb", "depth", "normal"):
        os.makedirs(os.path.join(a.out, sub), exist_ok=True)
    t0 = time.time()
    r = regolith.Renderer(body, size=(a.width, a.height), method=a.method, look=a.look,
                          outputs=("rgb", "depth", "normal"), fov_y_deg=a.fov, level=a.level)
    # The sun's direction from its azimuth and elevation in the site's east-north-up frame.
    east, north, up = body.enu_frame(np.array([a.site_lat]), np.array([a.site_lon]))[0]
    az, el = math.radians(a.sun_az), math.radians(a.sun_el)
    r.sun = math.cos(el) * (math.sin(az) * east + math.cos(az) * north) + math.sin(el) * up
    print(f"landing_dataset: {world.description['name']} on {r.device}, renderer ready in "
          f"{time.time() - t0:.1f} s; {a.frames} frames of {a.width}x{a.height}", flush=True)
    frames = []
    for i, (t, lat, lon, alt, agl, heading, pitch) in enumerate(trajectory(a, body)):
        t1 = time.time()
        o = r.render((lat, lon, alt, heading, pitch))
        cam = o["camera"]
        R = np.array(cam["R_body_from_camera"])
        # z-depth: the range times the cosine between the pixel's ray and the optical axis.
        K = np.array(cam["K"])
        v, u = np.mgrid[0:a.height, 0:a.width] + 0.5
        rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1)
        z = o["depth"] / np.linalg.norm(rays, axis=-1)
        name = f"{i:06d}"
        files = {"rgb": f"rgb/{name}.png", "depth": f"depth/{name}.exr", "normal": f"normal/{name}.exr"}
        regolith.write_image(os.path.join(a.out, files["rgb"]), o["rgb"])
        regolith.write_image(os.path.join(a.out, files["depth"]),
                             np.stack([o["depth"], z], axis=-1).astype(np.float32), ["range", "z"])
        regolith.write_image(os.path.join(a.out, files["normal"]), o["normal"].astype(np.float32), ["X", "Y", "Z"])
        frames.append({"index": i, "time_s": t, "files": files, "lat_deg": lat, "lon_deg": lon, "alt_m": alt,
                       "agl_m": agl, "heading_deg": heading, "pitch_deg": pitch, "position_m": cam["position"],
                       "R_body_from_camera": cam["R_body_from_camera"], "K": cam["K"],
                       "sky_fraction": float(np.mean(~np.isfinite(o["depth"])))})
        print(f"frame {i + 1}/{a.frames}: {agl:8.1f} m above the ground, pitch {pitch:5.1f}, "
              f"{time.time() - t1:.2f} s", flush=True)
    desc = world.description
    dataset = {
        "world": desc["name"], "world_file": desc["file"], "body_radius_m": body.reference_radius,
        "device": r.device, "image_size": [a.width, a.height], "fov_y_deg": a.fov, "sun_direction": r.sun,
        "tiles": "streamed" if a.level is None else f"uniform level {a.level}",
        "conventions": {
            "body_frame": "metres; +Z the rotation axis, +X through longitude 0 (docs/architecture.md)",
            "camera_axes": "OpenCV: x right, y down, z forward",
            "pixel_ray": "R_body_from_camera @ inv(K) @ [column + 0.5, row + 0.5, 1], from position_m",
            "depth": "range: metres along the pixel's ray; z: metres along the optical axis; NaN: sky",
            "normal": "unit surface normal in the body frame; NaN: sky",
            "rgb": "8-bit sRGB after exposure and tone mapping (docs/look.md)",
        },
        "frames": frames,
    }
    write_text(os.path.join(a.out, "poses.json"), json.dumps(dataset, indent=1) + "\n")
    rows = [["index", "time_s", "lat_deg", "lon_deg", "alt_m", "agl_m", "heading_deg", "pitch_deg",
             "px_m", "py_m", "pz_m", "qw", "qx", "qy", "qz", "fx", "fy", "cx", "cy", "rgb", "depth", "normal"]]
    for f in frames:
        K = f["K"]
        rows.append([f["index"], f["time_s"], f["lat_deg"], f["lon_deg"], f["alt_m"], f["agl_m"], f["heading_deg"],
                     f["pitch_deg"], *f["position_m"], *quaternion(f["R_body_from_camera"]), K[0][0], K[1][1],
                     K[0][2], K[1][2], f["files"]["rgb"], f["files"]["depth"], f["files"]["normal"]])
    with tempfile.NamedTemporaryFile("w", dir=a.out, prefix=".tmp-", delete=False, newline="") as tf:
        csv.writer(tf).writerows(rows)
    os.replace(tf.name, os.path.join(a.out, "poses.csv"))
    print(f"landing_dataset: wrote {a.frames} frames to {a.out} in {time.time() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except regolith.Error as e:
        print(f"landing_dataset: error: {e}", file=sys.stderr)
        sys.exit(2)
