// The extreme cases on the GPU (numerical stability): an Earth-sized body with
// centimetre detail seen from 1 m above the ground while the camera moves by 1 mm per frame, a
// gas-giant radius, a camera exactly on the surface, and a 50 m asteroid from 1e10 m. Streamed
// tiles (waited for), so these are the images a user gets.
#include <cmath>
#include <cstdio>
#include <memory>

#include <gtest/gtest.h>

#include "gpu_test_context.hpp"
#include "regolith/engine/renderer.hpp"
#include "regolith/terrain/streaming.hpp"
#include "regolith/terrain/world.hpp"

using namespace regolith;
using namespace regolith::engine;
using namespace regolith::terrain;

namespace {

std::unique_ptr<Body> sphereWorld(double R, const std::string& layers) {
  return std::make_unique<Body>(parseWorld("[shape]\ntype = \"sphere\"\nradius = " + std::to_string(R) +
                                           "\n" + layers + "\n[tiles]\nN = 33\nmax_level = 28\n"));
}

// Renders with streamed tiles, waited for; returns the image and the surface it drew.
struct Frame {
  RenderImage img;
  std::unique_ptr<ResidentSurface> surface;
};
Frame renderStreamed(const Body& b, const Camera& c, int w, int h,
                     MarchPrecision precision = MarchPrecision::Float32) {
  RenderSettings rs;
  rs.look = Look::Plain;  // fp32 against fp64: the geometry (shadows are fp32 only)
  rs.precision = precision;
  rs.width = w;
  rs.height = h;
  rs.aux = true;
  Renderer r(ctx(), b, rs);
  StreamSettings ss;
  ss.wait = true;
  ss.lod.maxTiles = 1024;
  ss.cpuBudgetBytes = std::size_t(1) << 30;
  TileStreamer st(b, ss);
  GpuStreamSettings g;
  g.atlasLayers = 1024;
  g.uploadsPerFrame = 1024;
  g.fadeFrames = 0;
  r.setStreamer(st, g);
  Frame f;
  f.img = r.render(c);
  f.surface = std::make_unique<ResidentSurface>(r.residentSurface());
  return f;
}

}  // namespace

// 24 octaves from 1000 km down to 12 cm on R = 6.371e6 m, camera 1 m above the ground looking
// straight down, moved east by 1 mm per frame, with both marches: camera-relative fp32 and fp64.
// A float32 body-frame camera would move in steps of the radius's ulp (0.5 m); the centre pixel's
// hit point must move by the camera's 1 mm.
TEST(StabilityGpu, EarthRadiusOneMetreUpMovingOneMillimetrePerFrame) {
  const auto b = sphereWorld(6.371e6,
                             "[[layers]]\nname = \"t\"\ntype = \"fbm\"\noctaves = 24\n"
                             "wavelength = 1.0e6\namplitude = 2000.0\nseed = 9\n");
  const double lat = 27.0, lon = -81.0;
  const double ground = b->surfaceAtLatLon(lat, lon, Source::direct()).heightMeters;
  const glm::dmat3 enu = b->enuFrame(lat, lon);
  const Camera c0 = cameraFromGeodetic(*b, lat, lon, ground + 1.0, 0.0, -90.0, 40.0);
  const int W = 33, H = 33, cx = 16, cy = 16;  // odd: the centre pixel's ray is the view axis
  for (MarchPrecision pr : {MarchPrecision::Float32, MarchPrecision::Float64}) {
  std::printf("%s march\n", toString(pr));
  double prevT = 0, prevH = 0;
  for (int f = 0; f < 4; ++f) {
    Camera c = c0;
    c.position += double(f) * 1e-3 * enu[0];
    const Frame fr = renderStreamed(*b, c, W, H, pr);
    const glm::vec4 a = fr.img.aux[std::size_t(cy) * W + cx];
    ASSERT_GT(a.w, 0.0f) << "frame " << f << ": the centre pixel must hit the ground";
    const glm::dvec3 d = pixelRay(c, W, H, cx, cy);
    const glm::dvec3 X = c.position + double(a.w) * d;
    // The hit lies on the drawn surface, within the march's stopping tolerance (a quarter of
    // a pixel footprint, at least 1 mm) plus the float rounding of the stored distance.
    const double R = b->referenceRadius();
    const glm::dvec3 w = glm::normalize(X);
    const BlendedSample bs = fr.surface->sample(w, double(a.w));
    const double gap = glm::length(X) - (R + bs.height);
    const double pixelAngle = 2 * std::tan(0.5 * c.fovYDeg * std::numbers::pi / 180) / H;
    EXPECT_LE(std::abs(gap), std::max(0.25 * double(a.w) * pixelAngle, 1e-3) + 1e-6) << "frame " << f;
    if (f > 0) {
      // The ray is vertical and the camera moves horizontally, so the hit distance changes by
      // minus the change of the surface height under it (13 um per frame here). A float32
      // camera would not move at all (its ulp at this radius is 0.5 m) or jump by that ulp.
      const double dt = double(a.w) - prevT, dh = bs.height - prevH;

      std::printf("frame %d: hit distance changed by %+.4f mm, surface by %+.4f mm; gap %.3g mm\n", f,
                  dt * 1e3, dh * 1e3, gap * 1e3);
      // 2 um, a sixth of the per-frame change: a hit frozen by rounding (as a float camera, or a
      // lost lo part, gives) is off by the whole 13 um and fails. Measured: 0.2 um (fp32), 0.05 um (fp64).
      EXPECT_NEAR(dt, -dh, 2e-6) << toString(pr) << " frame " << f;
    }
    prevT = double(a.w);
    prevH = bs.height;
    for (const auto& v : fr.img.aux) ASSERT_TRUE(std::isfinite(v.x) && std::isfinite(v.w));
  }
  }
  EXPECT_EQ(ctx().messageCount(), 0u);
}

// A gas giant's radius (7e7 m) with 100 km relief from 500 m above the ground looking at the
// horizon: no NaN, no hole.
TEST(StabilityGpu, GasGiantRadiusNearTheGround) {
  const auto b = sphereWorld(7.0e7,
                             "[[layers]]\nname = \"t\"\ntype = \"fbm\"\noctaves = 16\n"
                             "wavelength = 5.0e6\namplitude = 5.0e4\nseed = 4\n");
  const double ground = b->surfaceAtLatLon(5, 5, Source::direct()).heightMeters;
  const Camera c = cameraFromGeodetic(*b, 5, 5, ground + 500.0, 70.0, -10.0);
  const Frame fr = renderStreamed(*b, c, 96, 54);
  EXPECT_EQ(nonFinite(fr.img), 0);
  EXPECT_EQ(holes(*b, c, fr.img), 0);
  int terrain = 0;
  for (const auto& v : fr.img.aux) terrain += v.w > 0;
  EXPECT_GT(terrain, 96 * 54 / 3);
}

// A camera exactly on the surface (its height is the surface height, to the double ulp), and
// one a micrometre inside: defined images, no NaN.
TEST(StabilityGpu, CameraExactlyOnTheSurface) {
  const auto b = sphereWorld(1.0e6,
                             "[[layers]]\nname = \"t\"\ntype = \"fbm\"\noctaves = 12\n"
                             "wavelength = 2.0e5\namplitude = 1500.0\nseed = 2\n");
  for (double dh : {0.0, -1e-6}) {
    const double ground = b->surfaceAtLatLon(-40, 130, Source::direct()).heightMeters;
    const Camera c = cameraFromGeodetic(*b, -40, 130, ground + dh, 10.0, -5.0);
    const Frame fr = renderStreamed(*b, c, 64, 36);
    EXPECT_EQ(nonFinite(fr.img), 0) << dh;
    for (auto px : fr.img.rgba) ASSERT_EQ(px >> 24, 255u);  // every pixel written, opaque
  }
}

// A 50 m asteroid seen from 1e10 m: smaller than a pixel; the image is defined (no NaN) and the
// tiles stay at the roots.
TEST(StabilityGpu, FiftyMetreAsteroidFromTenMillionKilometres) {
  const auto b = sphereWorld(50.0,
                             "[[layers]]\nname = \"t\"\ntype = \"fbm\"\noctaves = 8\n"
                             "wavelength = 20.0\namplitude = 10.0\nseed = 1\n");
  Camera c;
  c.position = {1e10, 0, 0};
  c.forward = {-1, 0, 0};
  c.up = {0, 0, 1};
  c.fovYDeg = 1e-3;
  const Frame fr = renderStreamed(*b, c, 64, 64);
  EXPECT_EQ(nonFinite(fr.img), 0);
  EXPECT_EQ(fr.surface->size(), 6u);
}
