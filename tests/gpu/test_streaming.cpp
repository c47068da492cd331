// Streaming on lavapipe: a descent on the Earth-sized world from 1e7 m to 1 m with tiles produced
// in the background (no NaN, no hole, bounded residency), determinism, and the CPU blend against
// the rendered surface (one surface everywhere).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <map>
#include <memory>
#include <numbers>

#include <gtest/gtest.h>

#include <glm/geometric.hpp>

#include "gpu_test_context.hpp"
#include "regolith/engine/context.hpp"
#include "regolith/engine/renderer.hpp"
#include "regolith/terrain/streaming.hpp"
#include "regolith/terrain/world.hpp"

using namespace regolith;
using namespace regolith::engine;
using namespace regolith::terrain;

namespace {


const Body& world(const std::string& name) {
  static std::map<std::string, std::unique_ptr<Body>> bodies;
  auto& b = bodies[name];
  if (!b) b = std::make_unique<Body>(loadWorld(std::string(REGOLITH_SOURCE_DIR) + "/worlds/" + name + ".toml"));
  return *b;
}

}  // namespace

TEST(Streaming, DescentFromOrbitToOneMetreOnTheEarth) {
  const Body& b = world("earth");
  RenderSettings rs;
  rs.width = 160;
  rs.height = 90;
  rs.aux = true;
  Renderer r(ctx(), b, rs);
  StreamSettings ss;  // background production: frames never wait for tiles
  ss.lod.maxTiles = 768;
  ss.maxInFlight = 48;
  TileStreamer st(b, ss);
  GpuStreamSettings g;
  g.atlasLayers = 768;
  g.uploadsPerFrame = 64;
  g.fadeFrames = 4;
  r.setStreamer(st, g);
  const double lat = 46.5, lon = 8.0;
  const double ground = b.surfaceAtLatLon(lat, lon, Source::direct()).heightMeters;
  const int frames = 36;
  std::size_t maxResident = 0, maxCpu = 0;
  int deepest = 0;
  for (int f = 0; f <= frames; ++f) {
    const double alt = std::pow(10.0, 7.0 - 7.0 * f / frames);  // 1e7 m .. 1 m above the ground
    // Look down at first, towards the horizon near the ground; drift east so tiles change.
    const double pitch = -90.0 + 80.0 * f / frames;
    const Camera c = cameraFromGeodetic(b, lat, lon + 1e-4 * f, ground + alt, 30.0, pitch);
    RenderStats s;
    const RenderImage img = r.render(c, &s);
    ASSERT_EQ(nonFinite(img), 0) << "frame " << f;
    ASSERT_EQ(holes(b, c, img), 0) << "frame " << f << " at " << alt << " m";
    maxResident = std::max(maxResident, s.stream.gpuResident);
    maxCpu = std::max(maxCpu, s.stream.cpu.cpuBytes);
    deepest = std::max(deepest, st.selection().deepest);
    if (f % 6 == 0)
      std::printf("descent %2d: alt %9.1f m, %4zu tiles on the GPU (+%zu), %zu pending, deepest %d, "
                  "update %.1f ms, integrate %.1f ms, GPU %.1f ms\n",
                  f, alt, s.stream.gpuResident, s.stream.uploaded, s.stream.cpu.pending,
                  st.selection().deepest, s.stream.updateMs, s.stream.integrateMs, s.gpuMs);
  }
  EXPECT_LE(maxResident, std::size_t(g.atlasLayers));
  EXPECT_LE(maxCpu, ss.cpuBudgetBytes);
  EXPECT_GE(deepest, 18);  // at 1 m the quadtree reaches deep levels
  EXPECT_EQ(ctx().messageCount(), 0u);
}

TEST(Streaming, SameCameraSameTilesSameImage) {
  const Body& b = world("default");
  RenderSettings rs;
  rs.width = 192;
  rs.height = 108;
  const Camera c = cameraFromGeodetic(b, -12, 40, 6000.0, 60, -12);
  std::vector<std::uint32_t> first;
  std::vector<TileKey> keys;
  for (int run = 0; run < 2; ++run) {
    Renderer r(ctx(), b, rs);
    StreamSettings ss;
    ss.wait = true;
    TileStreamer st(b, ss);
    GpuStreamSettings g;
    g.fadeFrames = 0;
    g.uploadsPerFrame = 1024;
    r.setStreamer(st, g);
    const RenderImage img = r.render(c);
    if (run == 0) {
      first = img.rgba;
      keys = st.selection().tiles;
    } else {
      EXPECT_EQ(st.selection().tiles, keys);
      EXPECT_EQ(img.rgba, first);
    }
  }
}

// The CPU blend over the tiles the frame drew gives the radius the GPU hit, to within the
// march's stopping tolerance.
TEST(Streaming, CpuBlendMatchesTheRenderedSurface) {
  const Body& b = world("default");
  RenderSettings rs;
  rs.width = 160;
  rs.height = 90;
  rs.aux = true;
  Renderer r(ctx(), b, rs);
  StreamSettings ss;
  ss.wait = true;
  TileStreamer st(b, ss);
  GpuStreamSettings g;
  g.fadeFrames = 0;
  g.uploadsPerFrame = 1024;
  r.setStreamer(st, g);
  const Camera c = cameraFromGeodetic(b, 30, -50, 4000.0, 200, -15);
  const RenderImage img = r.render(c);
  const ResidentSurface surf = r.residentSurface();
  const double pixelAngle = 2 * std::tan(0.5 * c.fovYDeg * std::numbers::pi / 180) / rs.height;
  int n = 0;
  double worst = 0;
  for (int y = 0; y < img.height; y += 3)
    for (int x = 0; x < img.width; x += 3) {
      const glm::vec4 a = img.aux[std::size_t(y) * img.width + x];
      if (a.w <= 0) continue;
      const glm::dvec3 d = pixelRay(c, img.width, img.height, x, y);
      const glm::dvec3 X = c.position + double(a.w) * d;
      const glm::dvec3 w = glm::normalize(X);
      const double rCpu = b.referenceRadius() + surf.sample(w, double(a.w)).height;
      // The march stops within hitFraction of a pixel footprint above the surface (along the
      // ray, so radially at most that much), plus float rounding of the stored distance and
      // the ray direction (2e-7 relative of the distance).
      const double tol = double(a.w) * pixelAngle * rs.hitFraction + 4e-7 * double(a.w) + 1e-3;
      worst = std::max(worst, std::abs(glm::length(X) - rCpu) / tol);
      EXPECT_LE(std::abs(glm::length(X) - rCpu), tol) << "pixel " << x << "," << y;
      ++n;
    }
  std::printf("CPU blend vs GPU hit: %d pixels, worst |dr| / tolerance %.3f\n", n, worst);
  EXPECT_GT(n, 500);
}
