// Hermite tiles: exact reproduction of bicubics, convergence orders, continuity across tile and
// cube-face edges and corners, determinism, and bad settings.
#include <cmath>
#include <numbers>
#include <cstdio>
#include <cstring>
#include <random>

#include <gtest/gtest.h>

#include "regolith/terrain/error.hpp"
#include "regolith/terrain/hermite.hpp"
#include "regolith/terrain/hermite_tile.hpp"
#include "regolith/terrain/noise_simd.hpp"
#include "regolith/terrain/samplers.hpp"
#include "test_fields.hpp"
#include "tolerances.hpp"

using namespace regolith;
using namespace regolith::terrain;

namespace {

// Random bicubic polynomial P(s, t) = sum_{i,j<=3} c_ij s^i t^j with derivatives.
struct Bicubic {
  double c[4][4];
  explicit Bicubic(std::mt19937_64& rng) {
    std::uniform_real_distribution<double> u(-1, 1);
    for (auto& r : c)
      for (double& v : r) v = u(rng);
  }
  // d^a/ds^a d^b/dt^b P
  double d(double s, double t, int a, int b) const {
    double sum = 0;
    for (int i = a; i < 4; ++i)
      for (int j = b; j < 4; ++j) {
        double f = c[i][j];
        for (int k = 0; k < a; ++k) f *= i - k;
        for (int k = 0; k < b; ++k) f *= j - k;
        sum += f * std::pow(s, i - a) * std::pow(t, j - b);
      }
    return sum;
  }
};

HermiteTileD tileFromBicubic(const Bicubic& p, int N) {
  HermiteTileD t;
  t.N = N;
  t.pad = 1;
  const double d = 1.0 / (N - 1);
  t.texels.resize(std::size_t(N + 2) * (N + 2));
  for (int j = -1; j <= N; ++j)
    for (int i = -1; i <= N; ++i) {
      const double s = i * d, tt = j * d;
      t.texels[std::size_t(j + 1) * (N + 2) + (i + 1)] = {p.d(s, tt, 0, 0), d * p.d(s, tt, 1, 0),
                                                          d * p.d(s, tt, 0, 1),
                                                          d * d * p.d(s, tt, 1, 1)};
    }
  return t;
}

// Fit the slope of log(err) against log(spacing).
double slope(const std::vector<double>& d, const std::vector<double>& e) {
  double mx = 0, my = 0;
  for (std::size_t i = 0; i < d.size(); ++i) {
    mx += std::log(d[i]);
    my += std::log(e[i]);
  }
  mx /= static_cast<double>(d.size());
  my /= static_cast<double>(d.size());
  double sxy = 0, sxx = 0;
  for (std::size_t i = 0; i < d.size(); ++i) {
    sxy += (std::log(d[i]) - mx) * (std::log(e[i]) - my);
    sxx += (std::log(d[i]) - mx) * (std::log(d[i]) - mx);
  }
  return sxy / sxx;
}

}  // namespace

TEST(Hermite, ReproducesBicubicPolynomialsExactly) {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(0, 1);
  for (int N : {2, 9, 33}) {
    const Bicubic p(rng);
    const HermiteTileD t = tileFromBicubic(p, N);
    for (int k = 0; k < 2000; ++k) {
      const glm::dvec2 st{u(rng), u(rng)};
      const TileSample s = sampleTile(t, SampleMethod::Hermite, st);
      ASSERT_NEAR(s.height, p.d(st.x, st.y, 0, 0), tol::kBicubicReproduction) << N;
      ASSERT_NEAR(s.hs, p.d(st.x, st.y, 1, 0), tol::kBicubicReproduction * (N - 1)) << N;
      ASSERT_NEAR(s.ht, p.d(st.x, st.y, 0, 1), tol::kBicubicReproduction * (N - 1)) << N;
    }
  }
}

TEST(Hermite, NodesReturnStoredDataExactly) {
  std::mt19937_64 rng(2);
  const Bicubic p(rng);
  const HermiteTileD t = tileFromBicubic(p, 9);
  for (int j = 0; j < 9; ++j)
    for (int i = 0; i < 9; ++i) {
      const TileSample s = sampleTile(t, SampleMethod::Hermite, {i / 8.0, j / 8.0});
      EXPECT_EQ(s.height, t.at(i, j).x);
      EXPECT_NEAR(s.hs, t.at(i, j).y * 8.0, 1e-13);
    }
}

namespace {

struct Errors {
  double value = 0, grad = 0;
};

// Max error of a method over a 61x61 grid of interior sample points of tile `key`, relative to
// the max |h| and max |h_s| of the exact field there.
Errors measure(const HeightNode& f, const TileKey& key, SampleMethod m, int N, TwistMode tw) {
  TileBakeSettings s;
  s.N = N;
  s.pad = 2;
  s.twist = tw;
  s.projection = Projection::EquiAngular;
  s.threads = 1;
  const HermiteTileD t = bakeTile<double>(f, key, s, 1.0);
  const double dUds = std::ldexp(1.0, 1 - key.level);
  double ev = 0, eg = 0, mv = 0, mg = 0;
  for (int j = 0; j <= 60; ++j)
    for (int i = 0; i <= 60; ++i) {
      const glm::dvec2 st{(i + 0.37) / 61.37, (j + 0.61) / 61.61};
      const FaceJacobian J = faceJacobian(s.projection, key.face, key.projectionCoord(st));
      const HeightSample e = f.eval(J.w);
      const double es = dUds * glm::dot(e.grad, J.wU), et = dUds * glm::dot(e.grad, J.wV);
      const TileSample r = sampleTile(t, m, st);
      ev = std::max(ev, std::abs(r.height - e.value));
      eg = std::max(eg, std::max(std::abs(r.hs - es), std::abs(r.ht - et)));
      mv = std::max(mv, std::abs(e.value));
      mg = std::max(mg, std::max(std::abs(es), std::abs(et)));
    }
  return {ev / mv, eg / mg};
}

}  // namespace

TEST(Hermite, ConvergenceOrders) {
  // Smooth field on an equi-angular tile at level 2 (docs/math.md 6 table): Hermite with the
  // finite-difference twist converges as O(h^4) in value and O(h^3) in gradient; bilinear as
  // O(h^2) in value; the zero twist drops Hermite to O(h^2). Slopes fitted over N = 9..65 must be
  // within kConvergenceSlope of the theory.
  const test::SineField f(100.0, 6.0);
  const TileKey key = TileKey::make(4, 2, 1, 2);
  std::vector<double> d, hv, hg, bv, zv;
  for (int N : {9, 17, 33, 65}) {
    d.push_back(1.0 / (N - 1));
    const Errors h = measure(f, key, SampleMethod::Hermite, N, TwistMode::FiniteDifference);
    const Errors b = measure(f, key, SampleMethod::Bilinear, N, TwistMode::FiniteDifference);
    const Errors z = measure(f, key, SampleMethod::Hermite, N, TwistMode::Zero);
    hv.push_back(h.value);
    hg.push_back(h.grad);
    bv.push_back(b.value);
    zv.push_back(z.value);
  }
  std::printf("fitted slopes: hermite value %.3f gradient %.3f, bilinear value %.3f, zero-twist "
              "hermite value %.3f\n",
              slope(d, hv), slope(d, hg), slope(d, bv), slope(d, zv));
  EXPECT_NEAR(slope(d, hv), 4.0, tol::kConvergenceSlope);
  EXPECT_NEAR(slope(d, hg), 3.0, tol::kConvergenceSlope);
  EXPECT_NEAR(slope(d, bv), 2.0, tol::kConvergenceSlope);
  EXPECT_NEAR(slope(d, zv), 2.0, tol::kConvergenceSlope);
  // And Hermite beats bilinear at every N.
  for (std::size_t i = 0; i < d.size(); ++i) EXPECT_LT(hv[i], bv[i]);
}

namespace {

NodePtr roughGraph() {
  NoiseParams p;
  p.octaves = 8;
  p.wavelengthMeters = 4e5;
  p.amplitudeMeters = 3000;
  p.seed = 77;
  return makeFbm(LayerContext{1e6}, p);
}

TileBakeSettings settings(int N, Projection pr = Projection::EquiAngular) {
  TileBakeSettings s;
  s.N = N;
  s.projection = pr;
  s.threads = 1;
  return s;
}

// Sample the Hermite surface of `tile` at direction w (which must lie on or next to the tile).
SurfaceSample at(const HermiteTile& t, const glm::dvec3& w) {
  const glm::dvec2 UV = projectOntoFace(t.projection, t.key.face, w);
  return sampleSurface(t, SampleMethod::Hermite, t.key.tileCoord(UV), 1e6);
}

// Float rounding of stored values: two tiles store the same node as float(h - ref) with their
// own references, so each may be off by half an ulp of the stored magnitude; the blend then adds
// a few double roundings. Two float ulps of the larger stored range.
double storedRounding(const HermiteTile& a, const HermiteTile& b) {
  const double range = std::max(a.maxHeight - a.minHeight, b.maxHeight - b.minHeight);
  return 2.0 * range * std::ldexp(1.0, -24);
}

}  // namespace

TEST(Hermite, ContinuousAcrossTileEdgesWithinAFace) {
  auto g = roughGraph();
  for (Projection pr : {Projection::Gnomonic, Projection::EquiAngular}) {
    const TileKey ka = TileKey::make(2, 3, 4, 5), kb = TileKey::make(2, 3, 5, 5);
    const HermiteTile a = bakeTile<float>(*g, ka, settings(33, pr), 1e6);
    const HermiteTile b = bakeTile<float>(*g, kb, settings(33, pr), 1e6);
    const double tolV = storedRounding(a, b);
    for (int k = 0; k <= 200; ++k) {
      const double t = k / 200.0;
      const SurfaceSample sa = sampleSurface(a, SampleMethod::Hermite, {1.0, t}, 1e6);
      const SurfaceSample sb = sampleSurface(b, SampleMethod::Hermite, {0.0, t}, 1e6);
      ASSERT_NEAR(sa.height, sb.height, tolV);
      // Same-level edges share node data, so the gradient is continuous too: to float rounding
      // of the stored slopes (relative to the slope scale), and of the stored heights, which the
      // derivative along the edge takes differences of over a cell (|H| is at most the tile's
      // range: the reference is the centre's height). The cell is taken at its narrowest (0.7 of
      // the face centre's angle, both projections).
      const double cellRad = 0.7 * (std::numbers::pi / 2) / 8.0 / 32.0;
      ASSERT_NEAR(glm::length(sa.gradS - sb.gradS), 0.0, 1e-5 * glm::length(sa.gradS) + tolV / cellRad)
          << "height rounding " << tolV << " m over " << cellRad << " rad";
    }
  }
}

TEST(Hermite, ContinuousAcrossCubeFaceEdgesAndCorners) {
  auto g = roughGraph();
  for (Projection pr : {Projection::Gnomonic, Projection::EquiAngular}) {
    for (int level : {0, 2}) {
      // For every face and every edge of the face's corner tile, compare with the tile on the
      // other face that holds the same edge points.
      for (int face = 0; face < 6; ++face) {
        const std::uint32_t last = (1u << level) - 1;
        for (TileEdge e : {TileEdge::SMin, TileEdge::SMax, TileEdge::TMin, TileEdge::TMax}) {
          const std::uint32_t x = e == TileEdge::SMax ? last : 0;
          const std::uint32_t y = e == TileEdge::TMax ? last : 0;
          const TileKey ka = TileKey::make(face, level, x, y);
          const TileNeighbour nb = neighbour(pr, ka, e);
          ASSERT_TRUE(nb.crossesFace);
          const HermiteTile a = bakeTile<float>(*g, ka, settings(17, pr), 1e6);
          const HermiteTile b = bakeTile<float>(*g, nb.key, settings(17, pr), 1e6);
          const double tolV = storedRounding(a, b);
          for (int k = 0; k <= 64; ++k) {
            const double u = k / 64.0;
            const glm::dvec2 st = e == TileEdge::SMin   ? glm::dvec2{0, u}
                                  : e == TileEdge::SMax ? glm::dvec2{1, u}
                                  : e == TileEdge::TMin ? glm::dvec2{u, 0}
                                                        : glm::dvec2{u, 1};
            const glm::dvec3 w = directionFromFace(pr, face, ka.projectionCoord(st));
            ASSERT_NEAR(sampleSurface(a, SampleMethod::Hermite, st, 1e6).height, at(b, w).height,
                        tolV)
                << "face " << face << " edge " << int(e) << " level " << level;
          }
        }
      }
    }
    // The 8 cube corners: the three faces' corner tiles agree at the corner direction.
    for (int sx : {-1, 1})
      for (int sy : {-1, 1})
        for (int sz : {-1, 1}) {
          const glm::dvec3 w = glm::normalize(glm::dvec3(sx, sy, sz));
          std::vector<double> hs;
          double tolV = 0;
          for (int face = 0; face < 6; ++face) {
            if (glm::dot(faceFrame(face).major, w) <= 0) continue;
            const glm::dvec2 UV = projectOntoFace(pr, face, w);
            const TileKey k = TileKey::make(face, 2, UV.x > 0 ? 3 : 0, UV.y > 0 ? 3 : 0);
            const HermiteTile t = bakeTile<float>(*g, k, settings(17, pr), 1e6);
            hs.push_back(at(t, w).height);
            tolV = std::max(tolV, storedRounding(t, t));
          }
          ASSERT_EQ(hs.size(), 3u);
          EXPECT_NEAR(hs[0], hs[1], tolV);
          EXPECT_NEAR(hs[0], hs[2], tolV);
        }
  }
}

TEST(Hermite, GradientJumpAcrossFaceEdgeShrinksWithN) {
  // Across a face edge the two faces parameterise the surface differently, so the gradient is
  // continuous only up to interpolation error (docs/math.md 6): the jump must fall as N grows.
  const test::SineField f(1000.0, 5.0);
  const Projection pr = Projection::EquiAngular;
  const TileKey ka = TileKey::make(0, 1, 1, 0);
  const TileNeighbour nb = neighbour(pr, ka, TileEdge::SMax);
  std::vector<double> jumps;
  for (int N : {9, 17, 33, 65}) {
    const HermiteTileD a = bakeTile<double>(f, ka, settings(N, pr), 1e6);
    const HermiteTileD b = bakeTile<double>(f, nb.key, settings(N, pr), 1e6);
    double jump = 0;
    for (int k = 0; k <= 100; ++k) {
      const glm::dvec2 st{1.0, (k + 0.5) / 101.0};
      const glm::dvec3 w = directionFromFace(pr, 0, ka.projectionCoord(st));
      const SurfaceSample sa = sampleSurface(a, SampleMethod::Hermite, st, 1e6);
      const glm::dvec2 UV = projectOntoFace(pr, b.key.face, w);
      const SurfaceSample sb = sampleSurface(b, SampleMethod::Hermite, b.key.tileCoord(UV), 1e6);
      jump = std::max(jump, glm::length(sa.gradS - sb.gradS));
    }
    jumps.push_back(jump);
  }
  for (std::size_t i = 1; i < jumps.size(); ++i) EXPECT_LT(jumps[i], jumps[i - 1]);
  EXPECT_LT(jumps.back(), jumps.front() / 100.0);  // ~ h^3: (8)^3 = 512 over three doublings
}

TEST(Hermite, BakeIsIdenticalOnOneAndTwoThreads) {
  auto g = roughGraph();
  TileBakeSettings s1 = settings(65), s2 = settings(65);
  s2.threads = 2;
  const TileKey k = TileKey::make(5, 6, 17, 40);
  const HermiteTile a = bakeTile<float>(*g, k, s1, 1e6), b = bakeTile<float>(*g, k, s2, 1e6);
  ASSERT_EQ(a.texels.size(), b.texels.size());
  EXPECT_EQ(0, std::memcmp(a.texels.data(), b.texels.data(), a.bytes()));
  EXPECT_EQ(a.heightRef, b.heightRef);
}

// A reused scratch (its grid and buffers hold the previous tile's data) bakes the same bits as a
// fresh bake, serially and on two threads, also when the tile size changes between bakes.
TEST(Hermite, BakeWithAReusedScratchIsIdentical) {
  auto g = roughGraph();
  TileBakeScratch scratch;
  for (int threads : {1, 2})
    for (int N : {65, 33, 65}) {
      TileBakeSettings s = settings(N);
      s.threads = threads;
      for (const TileKey& k : {TileKey::make(5, 6, 17, 40), TileKey::make(2, 4, 3, 9)}) {
        const HermiteTile a = bakeTile<float>(*g, k, s, 1e6);
        const HermiteTile b = bakeTile<float>(*g, k, s, 1e6, scratch);
        ASSERT_EQ(a.texels.size(), b.texels.size());
        EXPECT_EQ(0, std::memcmp(a.texels.data(), b.texels.data(), a.bytes()))
            << "threads " << threads << " N " << N;
        EXPECT_EQ(a.heightRef, b.heightRef);
        EXPECT_EQ(a.maxSlopeRad, b.maxSlopeRad);
      }
    }
}

TEST(Hermite, NormalOfConstantHeightIsRadial) {
  auto g = makeConstant(250.0);
  const HermiteTile t = bakeTile<float>(*g, TileKey::make(1, 4, 3, 9), settings(9), 1e6);
  for (double s : {0.0, 0.3, 1.0}) {
    const SurfaceSample ss = sampleSurface(t, SampleMethod::Hermite, {s, 0.7}, 1e6);
    EXPECT_NEAR(ss.height, 250.0, 1e-9);
    EXPECT_NEAR(glm::length(ss.normal - ss.direction), 0.0, 1e-12);
  }
}

TEST(Hermite, EveryMethodSamplesInsideItsPadding) {
  // Including the finite-difference stencil at s, t = 0 and 1, every method stays finite and
  // close to the function at the nodes (no out-of-range reads: the test runs under ASan in CI).
  auto g = roughGraph();
  const HermiteTile t = bakeTile<float>(*g, TileKey::make(3, 2, 0, 3), settings(17), 1e6);
  for (SampleMethod m : {SampleMethod::Nearest, SampleMethod::Bilinear, SampleMethod::Bicubic,
                         SampleMethod::FastBicubic, SampleMethod::Hermite}) {
    for (glm::dvec2 st : {glm::dvec2{0, 0}, glm::dvec2{1, 1}, glm::dvec2{0, 1}, glm::dvec2{1, 0}}) {
      const TileSample s = sampleTile(t, m, st);
      EXPECT_TRUE(std::isfinite(s.height) && std::isfinite(s.hs) && std::isfinite(s.ht));
      const int i = int(st.x * 16), j = int(st.y * 16);
      double expect = t.at(i, j).x;
      if (m == SampleMethod::FastBicubic) {  // the B-spline smooths: (1, 4, 1) / 6 at a node
        const double w[3] = {1.0 / 6, 4.0 / 6, 1.0 / 6};
        expect = 0;
        for (int b = -1; b <= 1; ++b)
          for (int a = -1; a <= 1; ++a) expect += w[a + 1] * w[b + 1] * t.at(i + a, j + b).x;
      }
      EXPECT_NEAR(s.height, t.heightRef + expect, 1e-3) << toString(m);
    }
  }
}

TEST(Hermite, BadSettingsAreRefused) {
  auto g = makeConstant(0);
  TileBakeSettings s;
  s.N = 1;
  try {
    bakeTile<float>(*g, TileKey::make(0, 0, 0, 0), s, 1.0);
    FAIL();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "tile N must be in [2, 1025], got 1");
  }
  s.N = 9;
  s.pad = 0;
  EXPECT_THROW(bakeTile<float>(*g, TileKey::make(0, 0, 0, 0), s, 1.0), Error);
  EXPECT_THROW(TileKey::make(0, 29, 0, 0), Error);
}

// Every stored node (padding included) holds the function at the node's direction and its
// derivatives per tile step, S = d (dU/ds) grad . w_U and T the same along V, with w_U, w_V from
// the scalar faceJacobian: the bake computes the directions and the projection in SIMD lanes, a
// row at a time, with the row's last partial vector through a stack copy. Checked on all six faces,
// both projections and rows whose length is not a multiple of any vector width (N + 2 (pad + 1)
// = 39 nodes). The field is evaluated in double through eval() on both sides, so the only
// differences are the directions' and the projections' rounding.
TEST(Hermite, StoredNodesAreTheFunctionAndItsScaledDerivatives) {
  // Rounding of the direction (a few ulp) times the field's slope, against values and derivatives
  // of order 1: 1e-12 leaves three orders of magnitude of room and catches any wrong term.
  constexpr double kNodeTol = 1e-12;
  const test::SineField f(1.0, 3.0);
  struct Restore {
    ~Restore() { simd::forceTarget(0); }
  } restore;
  for (const simd::Target& target : simd::supportedTargets()) {
    simd::forceTarget(target.id);
    for (Projection proj : {Projection::Gnomonic, Projection::EquiAngular})
      for (int face = 0; face < 6; ++face) {
        TileBakeSettings s;
        s.N = 33;
        s.pad = 2;
        s.projection = proj;
        s.threads = 1;
        const TileKey key = TileKey::make(face, 3, 2, 5);
        const HermiteTileD t = bakeTile<double>(f, key, s, 1.0);
        const double d = 1.0 / (s.N - 1), dUds = std::ldexp(1.0, 1 - key.level);
        double worst = 0, slope = 0;
        for (int j = -s.pad; j < s.N + s.pad; ++j)
          for (int i = -s.pad; i < s.N + s.pad; ++i) {
            const FaceJacobian J = faceJacobian(proj, face, key.projectionCoord({i * d, j * d}));
            const HeightSample e = f.eval(J.w);
            const glm::dvec4 texel = t.at(i, j);
            worst = std::max({worst, std::abs(texel.x + t.heightRef - e.value),
                              std::abs(texel.y - d * dUds * glm::dot(e.grad, J.wU)),
                              std::abs(texel.z - d * dUds * glm::dot(e.grad, J.wV))});
            const glm::dvec3 gs = e.grad - glm::dot(e.grad, J.w) * J.w;
            slope = std::max(slope, glm::length(gs));
          }
        EXPECT_LT(worst, kNodeTol) << target.name << " " << toString(proj) << " face " << face;
        EXPECT_NEAR(t.maxSlopeRad, slope, kNodeTol * slope)
            << target.name << " " << toString(proj) << " face " << face;
      }
  }
}
