// Extreme cases: planet radii with centimetre detail, deep levels at face corners and poles,
// tiny bodies with huge relief, near-zero and zero relief. Every output finite; motion without
// jitter; normals against the reference within stated bounds.
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "regolith/terrain/body.hpp"
#include "regolith/terrain/hermite_tile.hpp"
#include "regolith/terrain/samplers.hpp"
#include "regolith/terrain/world.hpp"

using namespace regolith;
using namespace regolith::terrain;

namespace {

glm::dvec3 randomUnit(std::mt19937_64& rng) {
  std::normal_distribution<double> n;
  return glm::normalize(glm::dvec3(n(rng), n(rng), n(rng)));
}

// Earth on WGS84 with 24 octaves from 1000 km down to 12 cm (lattice coordinate ~5e7).
const Body& earthCm() {
  static const Body b(parseWorld(R"(
[shape]
type = "ellipsoid"
equatorial_radius = 6378137.0
inverse_flattening = 298.257223563
[[layers]]
type = "fbm"
octaves = 24
wavelength = 1.0e6
amplitude = 2000.0
gain = 0.5
seed = 3
[tiles]
N = 17
max_level = 24
)"));
  return b;
}

bool finite(const SurfacePoint& p) {
  return std::isfinite(p.heightMeters) && std::isfinite(p.normal.x) && std::isfinite(p.normal.y) &&
         std::isfinite(p.normal.z) && std::isfinite(p.position.x);
}

}  // namespace

TEST(Stability, EarthCentimetreDetailCameraMovingByOneMillimetre) {
  // A camera 1 m above the ground moves 1 mm east per frame, looking 30 degrees below the
  // horizon: the hit point moves by about 1 mm each frame, never by the float ulp of the radius
  // (0.5 m). Bound: the horizontal move plus the slope term, 0.2 mm .. 5 mm per frame.
  const Body& b = earthCm();
  const double lat = 45.0, lon = 7.0;
  const double h = b.surfaceAtLatLon(lat, lon, Source::direct()).geodeticHeightMeters;
  const glm::dmat3 enu = b.enuFrame(lat, lon);
  const glm::dvec3 dir = glm::normalize(std::cos(0.5236) * enu[1] - std::sin(0.5236) * enu[2]);
  glm::dvec3 prev(0.0);
  for (int f = 0; f < 20; ++f) {
    const glm::dvec3 cam = b.geodeticToBody(lat, lon, h + 1.0) + (1e-3 * f) * enu[0];
    const auto hit = b.raycast(cam, dir, Source::direct(), 100.0);
    ASSERT_TRUE(hit.has_value()) << "frame " << f;
    ASSERT_TRUE(finite(hit->surface));
    if (f > 0) {
      const double moved = glm::length(hit->surface.position - prev);
      if (f < 4) std::printf("frame %d: hit at %.6f m, moved %.4f mm\n", f, hit->distance, moved * 1e3);
      EXPECT_GT(moved, 2e-4) << "frame " << f;
      EXPECT_LT(moved, 5e-3) << "frame " << f;
    }
    prev = hit->surface.position;
  }
}

TEST(Stability, DeepestLevelAtFaceCornersAndPoles) {
  // Level 24 tiles (2.3 mm texels on Earth at N = 17) at a cube corner and at the pole: every
  // node finite, and the corner's three tiles agree on the corner height to float rounding.
  const Body& b = earthCm();
  const Projection pr = b.desc().tiles.projection;
  for (const glm::dvec3 w : {glm::normalize(glm::dvec3(1, 1, 1)), glm::dvec3(0, 0, 1),
                             glm::normalize(glm::dvec3(1, -1e-7, 1e-7))}) {
    std::vector<double> hs;
    for (int face = 0; face < 6; ++face) {
      if (glm::dot(faceFrame(face).major, w) <= 0) continue;
      const glm::dvec2 UV = projectOntoFace(pr, face, w);
      if (std::abs(UV.x) > 1 || std::abs(UV.y) > 1) continue;
      const std::uint32_t n = 1u << 24;
      auto idx = [&](double c) {
        return std::min<std::uint32_t>(n - 1, std::uint32_t(std::floor((c + 1) / 2 * n)));
      };
      const TileKey k = TileKey::make(face, 24, idx(UV.x), idx(UV.y));
      const auto t = b.tile(k);
      for (const auto& tx : t->texels)
        ASSERT_TRUE(std::isfinite(tx.x) && std::isfinite(tx.y) && std::isfinite(tx.z) && std::isfinite(tx.w));
      const SurfaceSample s = sampleSurface(*t, SampleMethod::Hermite, k.tileCoord(UV), b.referenceRadius());
      ASSERT_TRUE(std::isfinite(s.height) && std::isfinite(s.normal.x));
      hs.push_back(s.height);
    }
    ASSERT_GE(hs.size(), 1u);
    std::printf("direction (%.3g, %.3g, %.3g): %zu faces, heights", w.x, w.y, w.z, hs.size());
    for (double v : hs) std::printf(" %.6f", v);
    std::printf("\n");
    for (double v : hs) EXPECT_NEAR(v, hs[0], 2e-3);  // 2 float ulps of a ~10 km tile range
  }
}

TEST(Stability, TinyAsteroidWithHugeRelief) {
  // R = 50 m with relief of half the radius: ray hits from everywhere are finite, on the surface,
  // and agree with height queries.
  const Body b(parseWorld(R"(
body = "asteroid"
[shape]
type = "sphere"
radius = 50.0
[[layers]]
type = "fbm"
octaves = 6
wavelength = 60.0
amplitude = 18.0
seed = 9
[tiles]
N = 17
)"));
  std::mt19937_64 rng(3);
  int hits = 0;
  for (int i = 0; i < 60; ++i) {
    const glm::dvec3 o = 3.0 * b.maxRadius() * randomUnit(rng);
    const glm::dvec3 d = glm::normalize(0.3 * b.minRadius() * randomUnit(rng) - o);
    for (const Source& src : {Source::direct(), Source::tiles(6)}) {
      const auto hit = b.raycast(o, d, src);
      ASSERT_TRUE(hit.has_value());
      ASSERT_TRUE(finite(hit->surface));
      const SurfacePoint q = b.surfaceAt(hit->surface.position, src);
      EXPECT_NEAR(glm::length(hit->surface.position), q.radiusMeters, 1e-5);
      ++hits;
    }
  }
  EXPECT_EQ(hits, 120);
}

TEST(Stability, NormalsFromNearZeroToHalfRadiusRelief) {
  // Relief / radius from 1e-6 to 0.5: the Hermite tile normal against the reference normal stays
  // below 1e-3 rad (the project's normal-error target) where the tile resolves the relief: the layer's wavelength is 64
  // texels at the level used.
  std::mt19937_64 rng(4);
  for (double rel : {1e-6, 1e-4, 1e-2, 0.5}) {
    const double R = 1000.0;
    const std::string world = "[shape]\ntype = \"sphere\"\nradius = 1000.0\n[[layers]]\ntype = \"fbm\"\n"
                              "basis = \"simplex\"\noctaves = 2\nwavelength = 800.0\namplitude = " +
                              std::to_string(rel * R / 2) + "\n[tiles]\nN = 65\n";
    const Body b(parseWorld(world));
    double worst = 0;
    for (int i = 0; i < 300; ++i) {
      const glm::dvec3 w = randomUnit(rng);
      const SurfacePoint t = b.surfaceAt(w, Source::tiles(4));
      const SurfacePoint r = b.surfaceAt(w, Source::direct());
      ASSERT_TRUE(finite(t));
      worst = std::max(worst, std::atan2(glm::length(glm::cross(t.normal, r.normal)), glm::dot(t.normal, r.normal)));
    }
    std::printf("relief/radius %g: worst normal error %.3g rad\n", rel, worst);
    EXPECT_LT(worst, 1e-3) << rel;
  }
}

TEST(Stability, FlatLayerHasRadialNormalsEverywhere) {
  const Body b(parseWorld("[shape]\ntype = \"sphere\"\nradius = 7.0e7\n[[layers]]\ntype = \"constant\"\nheight = 0.0\n"));
  std::mt19937_64 rng(5);
  for (int i = 0; i < 500; ++i) {
    const glm::dvec3 w = randomUnit(rng);
    const SurfacePoint t = b.surfaceAt(w, Source::tiles(12));
    EXPECT_NEAR(glm::length(t.normal - w), 0.0, 1e-9);
    EXPECT_NEAR(t.heightMeters, 0.0, 1e-6);
  }
}

TEST(Stability, DirectionsAtFaceEdgesCornersPolesAndTheDateLine) {
  const Body& b = earthCm();
  for (const glm::dvec3 d : {glm::dvec3(1, 1, 1), glm::dvec3(1, 1 - 1e-7, 1 + 1e-7), glm::dvec3(0, 0, 1),
                             glm::dvec3(0, 0, -1), glm::dvec3(-1, 1e-12, 0), glm::dvec3(-1, -1e-12, 0)}) {
    for (const Source& s : {Source::direct(), Source::tiles(20)}) ASSERT_TRUE(finite(b.surfaceAt(d, s)));
  }
  const SurfacePoint a = b.surfaceAtLatLon(10.0, 180.0, Source::tiles(16));
  const SurfacePoint c = b.surfaceAtLatLon(10.0, -180.0, Source::tiles(16));
  EXPECT_NEAR(glm::length(a.position - c.position), 0.0, 1e-6);
  EXPECT_TRUE(finite(b.surfaceAtLatLon(90.0, 0.0, Source::tiles(16))));
  EXPECT_TRUE(finite(b.surfaceAtLatLon(-90.0, 123.0, Source::tiles(16))));
}

TEST(Stability, CliffsWithSlopeAThousand) {
  // 400 m of relief at 1 m wavelength on a 10 km body: slopes of order 1e3 (the layer's own
  // bound says so). Heights, normals and ray hits stay finite, hits lie on the surface, and the
  // normals are unit vectors.
  const Body b(parseWorld(R"(
[shape]
type = "sphere"
radius = 1.0e4
[[layers]]
type = "fbm"
octaves = 3
wavelength = 1.0
amplitude = 400.0
seed = 21
[tiles]
N = 33
)"));
  const double slope = b.tileFunction().maxGradient() / b.referenceRadius();
  std::printf("cliffs: analytic slope bound %.3g\n", slope);
  EXPECT_GT(slope, 1e3);
  std::mt19937_64 rng(8);
  int hits = 0;
  for (int i = 0; i < 40; ++i) {
    const glm::dvec3 w = randomUnit(rng);
    const SurfacePoint p = b.surfaceAt(w, Source::direct());
    ASSERT_TRUE(finite(p));
    EXPECT_NEAR(glm::length(p.normal), 1.0, 1e-12);
    const glm::dvec3 o = 1.5 * b.maxRadius() * randomUnit(rng);
    const glm::dvec3 d = glm::normalize(-o + 0.2 * b.minRadius() * randomUnit(rng));
    const auto hit = b.raycast(o, d, Source::direct());
    ASSERT_TRUE(hit.has_value()) << "a ray at the centre must hit";
    ASSERT_TRUE(finite(hit->surface));
    const SurfacePoint q = b.surfaceAt(hit->surface.position, Source::direct());
    EXPECT_NEAR(glm::length(hit->surface.position), q.radiusMeters, 1e-4);
    ++hits;
  }
  EXPECT_EQ(hits, 40);
}

TEST(Stability, GrazingRaysAlongTheHorizon) {
  // From 2 m above the Earth-sized ground, rays from 0.001 to 3 degrees below the horizon: every
  // hit is finite and on the surface, and no sample of the ray before the hit lies below the
  // surface (no tunnelling through the crests a grazing ray passes over).
  const Body& b = earthCm();
  const double lat = 12.0, lon = 34.0;
  const double ground = b.surfaceAtLatLon(lat, lon, Source::direct()).heightMeters;
  const glm::dvec3 o = b.geodeticToBody(lat, lon, ground + 2.0);
  const glm::dmat3 enu = b.enuFrame(lat, lon);
  int hits = 0;
  for (double below : {0.001, 0.01, 0.1, 0.5, 1.0, 3.0})
    for (double az : {0.0, 77.0, 190.0}) {
      const double k = std::acos(-1.0) / 180.0;
      const glm::dvec3 horiz = std::sin(az * k) * enu[0] + std::cos(az * k) * enu[1];
      const glm::dvec3 d = glm::normalize(std::cos(below * k) * horiz - std::sin(below * k) * enu[2]);
      const auto hit = b.raycast(o, d, Source::tiles(18), 2.0e5);
      if (!hit) continue;  // over a downhill horizon a grazing ray may leave within 200 km
      ASSERT_TRUE(finite(hit->surface)) << below << " deg";
      const SurfacePoint q = b.surfaceAt(hit->surface.position, Source::tiles(18));
      EXPECT_NEAR(glm::length(hit->surface.position), q.radiusMeters, 1e-3) << below << " deg";
      for (int s = 1; s < 400; ++s) {
        const glm::dvec3 x = o + (hit->distance * s / 400.0) * d;
        const double r = b.surfaceAt(glm::normalize(x), Source::tiles(18)).radiusMeters;
        ASSERT_GE(glm::length(x) - r, -1e-3) << below << " deg, sample " << s;
      }
      ++hits;
    }
  std::printf("grazing: %d of 18 rays hit within 200 km\n", hits);
  EXPECT_GE(hits, 12);  // at 0.5 degrees and more below the horizon every ray hits
}
