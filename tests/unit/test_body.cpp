// Bodies: geodetic round trips on every shipped body, radial/geodetic heights, ENU frames, tile
// queries against the reference within a bound derived from N and level, ray hits against height
// queries (no tunnelling), and the shape model against the mesh's own radii.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <memory>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "regolith/terrain/body.hpp"
#include "regolith/terrain/mesh.hpp"
#include "regolith/terrain/noise.hpp"
#include "regolith/terrain/shape_model.hpp"
#include "tolerances.hpp"

using namespace regolith;
using namespace regolith::terrain;
namespace fs = std::filesystem;

namespace {

const std::string kWorlds = std::string(REGOLITH_SOURCE_DIR) + "/worlds";

// One Body per shipped world, built once (the shape model takes a second or two).
const Body& shipped(const std::string& name) {
  static std::map<std::string, std::unique_ptr<Body>> bodies;
  auto& b = bodies[name];
  if (!b) b = std::make_unique<Body>(loadWorld(kWorlds + "/" + name + ".toml"));
  return *b;
}

std::vector<std::string> shippedNames() {
  std::vector<std::string> v = {"default", "earth", "mars", "moon", "rubble"};
  if (buildHasOpenVDB()) v.push_back("bilobe");
  return v;
}

glm::dvec3 randomUnit(std::mt19937_64& rng) {
  std::normal_distribution<double> n;
  return glm::normalize(glm::dvec3(n(rng), n(rng), n(rng)));
}

}  // namespace

TEST(Body, GeodeticRoundTripsOnEveryShippedBody) {
  // Geodetic <-> Cartesian round trips to 1e-6 m on every shipped body.
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> lat(-90, 90), lon(-180, 180), u(0, 1);
  for (const auto& name : shippedNames()) {
    const Body& b = shipped(name);
    const double R = b.referenceRadius();
    double worst = 0;
    for (int i = 0; i < 2000; ++i) {
      const double la = lat(rng), lo = lon(rng), h = (u(rng) - 0.3) * 0.5 * R;
      const glm::dvec3 X = b.geodeticToBody(la, lo, h);
      double la2, lo2, h2;
      b.bodyToGeodetic(X, la2, lo2, h2);
      worst = std::max(worst, glm::length(b.geodeticToBody(la2, lo2, h2) - X));
      EXPECT_NEAR(h2, h, 1e-6) << name;
    }
    EXPECT_LT(worst, 1e-6) << name;
  }
}

TEST(Body, RadialAndGeodeticHeightsAgreeWithMathTable) {
  // docs/math.md 5: on WGS84 at geodetic latitude 45 deg, a point 1 km above the ellipsoid has radial
  // height 5.64 mm more (h delta^2 / 2 (1 - h/a)); on Mars 17.44 mm. Conversions both ways.
  for (const auto& [name, expectMm] : {std::pair{"earth", 5.64}, std::pair{"mars", 17.44}}) {
    const Body& b = shipped(name);
    const glm::dvec3 X = b.geodeticToBody(45.0, 30.0, 1000.0);
    const glm::dvec3 w = glm::normalize(X);
    const double hr = glm::length(X) - b.shape().radius(w, nullptr);
    EXPECT_NEAR((hr - 1000.0) * 1e3, expectMm, 0.01) << name;  // the table's 4 digits
    // And back: a point at radial height hr along w has geodetic height 1000 m.
    double la, lo, hg;
    b.bodyToGeodetic((b.shape().radius(w, nullptr) + hr) * w, la, lo, hg);
    EXPECT_NEAR(hg, 1000.0, 1e-6) << name;
  }
}

TEST(Body, EnuFrameIsOrthonormalAndGeodetic) {
  const Body& b = shipped("earth");
  const double la = 37.0, lo = -122.0;
  const glm::dmat3 m = b.enuFrame(la, lo);
  const double r = la * 3.14159265358979323846 / 180, q = lo * 3.14159265358979323846 / 180;
  const glm::dvec3 up{std::cos(r) * std::cos(q), std::cos(r) * std::sin(q), std::sin(r)};
  const glm::dvec3 east{-std::sin(q), std::cos(q), 0};
  EXPECT_NEAR(glm::length(m[2] - up), 0.0, 1e-12);
  EXPECT_NEAR(glm::length(m[0] - east), 0.0, 1e-12);
  EXPECT_NEAR(glm::length(glm::cross(m[0], m[1]) - m[2]), 0.0, 1e-12);  // right-handed
}

TEST(Body, GeodesicsRoundTrip) {
  // On a sphere (the default world, f = 0) the geodesic is the great circle: R times the central
  // angle. On WGS84 the direct problem inverts the inverse one.
  const Body& s = shipped("default");
  const double d2r = 3.14159265358979323846 / 180;
  const double la1 = 40.0 * d2r, lo1 = -74.0 * d2r, la2 = 51.5 * d2r, lo2 = -0.1 * d2r;
  const double central = std::acos(std::sin(la1) * std::sin(la2) +
                                   std::cos(la1) * std::cos(la2) * std::cos(lo2 - lo1));
  EXPECT_NEAR(s.geodesic(40.0, -74.0, 51.5, -0.1).distanceMeters, s.referenceRadius() * central,
              1e-6);
  const Body& b = shipped("earth");
  const auto g = b.geodesic(40.0, -74.0, 51.5, -0.1);
  double la, lo;
  b.geodesicDirect(40.0, -74.0, g.azimuth1Deg, g.distanceMeters, la, lo);
  EXPECT_NEAR(la, 51.5, 1e-9);
  EXPECT_NEAR(lo, -0.1, 1e-9);
}

TEST(Body, LocalCartesianRoundTripsAndMatchesTheFrame) {
  const Body& b = shipped("mars");
  const glm::dvec3 p = b.geodeticToBody(18.0, -133.8, 2500.0);
  const glm::dvec3 enu = b.bodyToEnu(18.2, -134.0, 0.0, p);
  EXPECT_NEAR(glm::length(b.enuToBody(18.2, -134.0, 0.0, enu) - p), 0.0, 1e-6);
  // A small offset along the frame's up axis is the ENU "up" coordinate.
  const glm::dmat3 m = b.enuFrame(18.2, -134.0);
  const glm::dvec3 o = b.geodeticToBody(18.2, -134.0, 0.0);
  const glm::dvec3 e2 = b.bodyToEnu(18.2, -134.0, 0.0, o + 10.0 * m[2] + 3.0 * m[0]);
  EXPECT_NEAR(e2.x, 3.0, 1e-6);
  EXPECT_NEAR(e2.z, 10.0, 1e-6);
}

TEST(Body, LatLonQueriesNormaliseLongitudeAndRefuseBadLatitude) {
  const Body& b = shipped("default");
  const SurfacePoint a = b.surfaceAtLatLon(10.0, 190.0, Source::direct());
  const SurfacePoint c = b.surfaceAtLatLon(10.0, -170.0, Source::direct());
  EXPECT_NEAR(glm::length(a.position - c.position), 0.0, 1e-6);
  EXPECT_THROW(b.surfaceAtLatLon(91.0, 0.0, Source::direct()), Error);
  EXPECT_THROW(b.surfaceAtLatLon(std::nan(""), 0.0, Source::direct()), Error);
}

TEST(Body, TileQueriesWithinTheHermiteBound) {
  // A smooth world (simplex noise: C3 kernel, so the 4th derivative is bounded piecewise).
  // Bound, per sample: Hermite with exact node data errs by at most d^4/384 max|f''''| per axis;
  // with the finite-difference twist the X error (d^2/6) d^2 |h_sttt| enters with weights
  // W_a W_b <= (4/27)^2 at four corners, i.e. d^4 M4 / 68. Total d^4 M4 (2/384 + 1/68), doubled
  // for the projection's curvature and mixed derivatives, plus the float storage rounding (two
  // ulps of the tile's height range). d is the largest texel in metres at that level, M4 the
  // 4th-derivative bound sum_i A_i K4 / lambda_i^4 with K4 measured here (x1.5).
  const WorldDesc w = parseWorld(R"(
[shape]
type = "sphere"
radius = 1.0e6
[[layers]]
type = "fbm"
basis = "simplex"
octaves = 5
wavelength = 2.0e5
amplitude = 500.0
seed = 5
[tiles]
N = 33
)");
  const Body b(w);
  std::mt19937_64 rng(2);
  double K4 = 0;
  const double h = 1e-2;
  for (int i = 0; i < 20000; ++i) {
    const glm::dvec3 p = 50.0 * randomUnit(rng) * std::uniform_real_distribution<double>(0, 1)(rng);
    const glm::dvec3 u = randomUnit(rng);
    auto g = [&](double t) { return simplex(7, p + t * u); };
    K4 = std::max(K4, std::abs(g(2 * h) - 4 * g(h) + 6 * g(0) - 4 * g(-h) + g(-2 * h)) / std::pow(h, 4));
  }
  K4 *= 1.5;
  double M4 = 0;
  for (int i = 0; i < 5; ++i) M4 += 500.0 * std::pow(0.5, i) * K4 / std::pow(2e5 / std::pow(2.0, i), 4);
  double maxWU = 0;
  for (int i = 0; i <= 20; ++i)
    for (int j = 0; j <= 20; ++j) {
      const FaceJacobian J = faceJacobian(w.tiles.projection, 0, {-1 + i / 10.0, -1 + j / 10.0});
      maxWU = std::max({maxWU, glm::length(J.wU), glm::length(J.wV)});
    }
  std::vector<double> errs;
  for (int level : {6, 7, 8}) {
    const double d = 1e6 * maxWU * std::ldexp(2.0, -level) / (w.tiles.N - 1);
    const double hermite = 2.0 * std::pow(d, 4) * M4 * (2.0 / 384 + 1.0 / 68);
    double worst = 0, worstExcess = -1e300;
    for (int i = 0; i < 3000; ++i) {
      const glm::dvec3 dir = randomUnit(rng);
      const SurfacePoint t = b.surfaceAt(dir, Source::tiles(level));
      const SurfacePoint r = b.surfaceAt(dir, Source::direct());
      const auto tile = b.tile(tileContaining(w.tiles.projection, dir, level));
      const double storage = 2.0 * (tile->maxHeight - tile->minHeight) * std::ldexp(1.0, -24);
      const double err = std::abs(t.heightMeters - r.heightMeters);
      worst = std::max(worst, err);
      worstExcess = std::max(worstExcess, err - (hermite + storage));
    }
    std::printf("level %d: texel %.1f m, Hermite bound %.3g m, max error %.3g m\n", level, d,
                hermite, worst);
    EXPECT_LE(worstExcess, 0.0) << "level " << level;
    EXPECT_LT(hermite, 1e-3 * 500.0) << "the bound must mean something";
    errs.push_back(worst);
  }
  EXPECT_LT(errs[2], errs[0]);
}

TEST(Body, TileErrorShrinksWithLevelOnShippedWorlds) {
  // Directions clustered within about a degree, so each level bakes only a few tiles.
  std::mt19937_64 rng(3);
  std::normal_distribution<double> nd(0.0, 0.01);
  for (const auto& name : {"default", "rubble", "moon"}) {
    const Body& b = shipped(name);
    std::vector<double> rms;
    for (int level : {5, 7, 9}) {
      double s = 0;
      for (int i = 0; i < 300; ++i) {
        const glm::dvec3 dir = glm::normalize(glm::dvec3(0.3 + nd(rng), 0.5 + nd(rng), 0.81 + nd(rng)));
        const double e = b.surfaceAt(dir, Source::tiles(level)).heightMeters -
                         b.surfaceAt(dir, Source::direct()).heightMeters;
        s += e * e;
      }
      rms.push_back(std::sqrt(s / 300));
    }
    EXPECT_LT(rms[1], rms[0]) << name;
    EXPECT_LT(rms[2], rms[1]) << name;
  }
}

namespace {

// Checks a ray hit: on the ray, on the surface (|X| = r(w) to the marcher's tolerance), and no
// crossing before it (the radial gap stays positive at 4000 points between entry and hit).
void checkRay(const Body& b, const glm::dvec3& o, const glm::dvec3& d, const Source& src,
              const std::string& what) {
  const auto hit = b.raycast(o, d, src);
  ASSERT_TRUE(hit.has_value()) << what;
  const glm::dvec3 X = o + hit->distance * d;
  EXPECT_NEAR(glm::length(X - hit->surface.position), 0.0, 1e-6 * b.referenceRadius()) << what;
  const SurfacePoint q = b.surfaceAt(X, src);
  EXPECT_NEAR(glm::length(X), q.radiusMeters, 1e-5 + 1e-10 * b.referenceRadius()) << what;
  EXPECT_NEAR(hit->surface.heightMeters, q.heightMeters, 1e-5 + 1e-10 * b.referenceRadius());
  const double b2 = glm::dot(o, d), c = glm::dot(o, o) - b.maxRadius() * b.maxRadius();
  const double t0 = std::max(0.0, -b2 - std::sqrt(std::max(0.0, b2 * b2 - c)));
  for (int k = 0; k < 4000; ++k) {
    const double t = t0 + (hit->distance - t0) * k / 4000.0;
    const glm::dvec3 P = o + t * d;
    const double gap = glm::length(P) - b.surfaceAt(P, src).radiusMeters;
    ASSERT_GT(gap, -1e-6) << what << ": tunnelled at t = " << t << " before the hit at "
                          << hit->distance;
  }
}

}  // namespace

TEST(Body, RayHitsAgreeWithHeightQueries) {
  std::mt19937_64 rng(4);
  for (const auto& name : {"default", "rubble"}) {
    const Body& b = shipped(name);
    for (const Source& src : {Source::tiles(8), Source::direct()}) {
      for (int i = 0; i < 12; ++i) {
        const glm::dvec3 o = 2.0 * b.maxRadius() * randomUnit(rng);
        const glm::dvec3 target = 0.5 * b.minRadius() * randomUnit(rng);
        checkRay(b, o, glm::normalize(target - o), src, std::string(name) + " ray " + std::to_string(i));
      }
    }
  }
}

// The raymarcher's march (MarchRule with a footprint, the shader's CPU twin) with plain safe steps
// never passes the first crossing, and its refinement ends just above it: within the stopping
// tolerance eps = t * footprint of the exact hit always, and typically within eps / 16 (the
// refinement's target, by the secant estimate).
TEST(Body, FootprintMarchEndsJustBeforeTheFirstHit) {
  const Body& b = shipped("default");
  std::mt19937_64 rng(11);
  MarchRule rule;
  rule.footprint = 1e-3;  // a coarse tolerance, so that the refinement has work to do
  rule.maxSteps = 4096;
  std::vector<double> rel;
  int hits = 0, refineSteps = 0;
  for (int i = 0; i < 200; ++i) {
    const glm::dvec3 o = 1.5 * b.maxRadius() * randomUnit(rng);
    const glm::dvec3 d = glm::normalize(0.9 * b.minRadius() * randomUnit(rng) - o);
    const auto exact = b.raycast(o, d, Source::direct());
    const auto fp = b.raycast(o, d, Source::direct(), 1e300, rule);
    ASSERT_EQ(exact.has_value(), fp.has_value()) << "ray " << i;
    if (!exact) continue;
    ++hits;
    const double eps = std::max(fp->distance * rule.footprint, 1e-3);
    // Not beyond the crossing (the exact march stops within 1e-6 m of height above it).
    EXPECT_LE(fp->distance, exact->distance + 1e-3) << "ray " << i;
    EXPECT_LE(exact->distance - fp->distance, eps) << "ray " << i;
    rel.push_back((exact->distance - fp->distance) / eps);
    refineSteps += fp->steps;
  }
  ASSERT_GT(hits, 150);
  std::sort(rel.begin(), rel.end());
  const double median = rel[rel.size() / 2];
  std::printf("footprint march: %d hits, distance short of the exact hit: median %.4f, max %.4f of the "
              "tolerance; %.1f evaluations per ray\n",
              hits, median, rel.back(), double(refineSteps) / hits);
  EXPECT_LE(median, MarchRule::kRefineWidth);
  // The secant estimate that stops the refinement is not a bound: 4x its target leaves room for
  // the curvature of the gap over the last bracket (measured: 0.061 of the tolerance at worst).
  EXPECT_LE(rel.back(), 4 * MarchRule::kRefineWidth);
}

TEST(Body, GrazingAndInsideRays) {
  const Body& b = shipped("default");
  // A ray starting below the surface reports the start.
  const glm::dvec3 w = glm::normalize(glm::dvec3(0.3, -0.2, 0.9));
  const double r = b.surfaceAt(w, Source::direct()).radiusMeters;
  const auto in = b.raycast((r - 10.0) * w, glm::dvec3(1, 0, 0), Source::direct());
  ASSERT_TRUE(in.has_value());
  EXPECT_TRUE(in->startedInside);
  EXPECT_EQ(in->distance, 0.0);
  // From the body centre.
  const auto centre = b.raycast(glm::dvec3(0.0), w, Source::direct());
  ASSERT_TRUE(centre.has_value());
  EXPECT_TRUE(centre->startedInside);
  // A ray that misses the bounding shell.
  EXPECT_FALSE(b.raycast({3 * b.maxRadius(), 0, 0}, {0, 1, 0}, Source::direct()).has_value());
  // Grazing: tangent to the mean sphere just above the highest terrain it can meet is either a
  // miss or a valid hit (never a NaN, never tunnelling).
  for (double dz : {0.0, 0.5, 0.9}) {
    const glm::dvec3 o{-2 * b.maxRadius(), 0.0, b.referenceRadius() + dz * 2000.0};
    const auto g = b.raycast(o, {1, 0, 0}, Source::tiles(8));
    if (g) {
      EXPECT_TRUE(std::isfinite(g->distance));
      checkRay(b, o, {1, 0, 0}, Source::tiles(8), "grazing");
    }
  }
}

TEST(Body, ShapeModelRadiusMatchesTheMesh) {
  if (!buildHasOpenVDB()) GTEST_SKIP() << "built without OpenVDB";
  const Body& b = shipped("bilobe");
  const TriangleMesh mesh = loadMesh(kWorlds + "/shapes/bilobe.obj");
  const auto& rep = *b.shapeReport();
  std::mt19937_64 rng(5);
  double sum = 0, worst = 0;
  const int n = 300;
  for (int i = 0; i < n; ++i) {
    const glm::dvec3 w = randomUnit(rng);
    const double e = b.shape().radius(w, nullptr) - meshRadiusAlong(mesh, w);
    sum += std::abs(e);
    worst = std::max(worst, std::abs(e));
  }
  std::printf("shape model vs mesh: mean |dr| %.4f m, max %.4f m; mesh and BVH %.2f s, "
              "ray bake %.2f s; not star-shaped %.3f %%\n",
              sum / n, worst, rep.levelSetSeconds, rep.bakeSeconds, 100 * rep.nonStarFraction);
  // The nodes are exact (ray/triangle intersection); between them the level-2 N=33 Hermite
  // tiles (cells of 0.7 degrees, 4.3 m on this 350 m body) round the mesh's creases off, which
  // is the only error left. Held to a twentieth of a cell at worst and a hundredth on average
  // (measured: 0.085 m and 0.008 m; the level set this replaced missed by 2.7 m and 0.36 m).
  EXPECT_LT(sum / n, 0.043);
  EXPECT_LT(worst, 0.215);
  // bilobe.obj is star-shaped by construction: no direction crosses it twice.
  EXPECT_EQ(rep.nonStarFraction, 0.0);
}

TEST(Body, NonStarShapedMeshIsRefused) {
  if (!buildHasOpenVDB()) GTEST_SKIP() << "built without OpenVDB";
  // A torus around the centre: every ray crosses zero or twice... rays through the hole find no
  // surface, which is refused with a clear message naming the file.
  const std::string path = (fs::temp_directory_path() / "regolith_torus.obj").string();
  TriangleMesh m;
  const int nu = 48, nv = 24;
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j) {
      const double u = 2 * 3.14159265358979 * i / nu, v = 2 * 3.14159265358979 * j / nv;
      m.vertices.push_back({(100 + 40 * std::cos(v)) * std::cos(u), (100 + 40 * std::cos(v)) * std::sin(u), 40 * std::sin(v)});
    }
  for (int i = 0; i < nu; ++i)
    for (int j = 0; j < nv; ++j) {
      const auto a = std::uint32_t(i * nv + j), b2 = std::uint32_t(((i + 1) % nu) * nv + j),
                 c = std::uint32_t(((i + 1) % nu) * nv + (j + 1) % nv), d = std::uint32_t(i * nv + (j + 1) % nv);
      m.triangles.push_back({a, b2, c});
      m.triangles.push_back({a, c, d});
    }
  saveObj(m, path);
  ShapeDesc sd;
  sd.kind = ShapeKind::Mesh;
  sd.meshPath = path;
  sd.radiusMeters = meanVertexRadius(m);
  try {
    makeMeshShape(sd, ShapeModelOptions{}, nullptr);
    FAIL() << "a torus must be refused";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
  }
}
