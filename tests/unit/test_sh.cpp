// Spherical-harmonic shapes: the evaluation against DIPY's shipped oracle (MRtrix coefficients and
// the same functions sampled at 81 directions), closed forms of both bases, the analytic surface
// gradient against finite differences, and the world format's checks.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <random>

#include <glm/geometric.hpp>
#include <gtest/gtest.h>

#include "regolith/terrain/body.hpp"
#include "regolith/terrain/sh.hpp"
#include "regolith/terrain/world.hpp"

using namespace regolith::terrain;

namespace {
// Installed by python3-dipy (scripts/setup.sh): read in place.
const std::string kDipy = "/usr/lib/python3/dist-packages/dipy/data/files/";

ShExpansion single(ShBasis b, bool legacy, int order, int l, int m, double c = 1.0) {
  ShExpansion e;
  e.basis = b;
  e.legacy = legacy;
  e.order = order;
  e.coefficients.assign(std::size_t(ShExpansion::count(order)), 0.0);
  e.coefficients[std::size_t(l * (l - 1) / 2 + m + l)] = c;
  return e;
}

glm::dvec3 randomDirection(std::mt19937_64& rng) {
  std::normal_distribution<double> n;
  return glm::normalize(glm::dvec3(n(rng), n(rng), n(rng)));
}
}  // namespace

// DIPY's test_real_sym_sh_mrtrix oracle: func_coef.nii.gz holds 24 order-8 functions in MRtrix
// 0.2's basis (legacy tournier07), func_discrete.nii.gz the same functions at the 81 directions
// of sphere_grad.txt (its first row and volume are the b = 0 signal). Tolerance 1e-4: the oracle
// file's precision (DIPY checks it to 4 decimals).
TEST(Sh, MatchesDipysMrtrixOracleOnAll24Functions) {
  ASSERT_TRUE(std::filesystem::exists(kDipy + "func_coef.nii.gz")) << "install python3-dipy (scripts/setup.sh)";
  EXPECT_EQ(niftiShape(kDipy + "func_coef.nii.gz"), (std::array<int, 4>{2, 3, 4, 45}));
  EXPECT_EQ(niftiShape(kDipy + "func_discrete.nii.gz"), (std::array<int, 4>{2, 3, 4, 82}));
  std::ifstream g(kDipy + "sphere_grad.txt");
  std::vector<glm::dvec3> dirs;
  double x, y, z, b;
  while (g >> x >> y >> z >> b)
    if (b > 0) dirs.push_back(glm::normalize(glm::dvec3(x, y, z)));
  ASSERT_EQ(dirs.size(), 81u);
  double worst = 0;
  int functions = 0;
  for (int i = 0; i < 2; ++i)
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 4; ++k) {
        ShExpansion e;
        e.basis = ShBasis::Tournier07;
        e.legacy = true;
        e.order = 8;
        e.coefficients = readNiftiVoxel(kDipy + "func_coef.nii.gz", {i, j, k});
        e.validate();
        const std::vector<double> expected = readNiftiVoxel(kDipy + "func_discrete.nii.gz", {i, j, k});
        for (std::size_t n = 0; n < dirs.size(); ++n) {
          const double v = e.eval(dirs[n], nullptr);
          EXPECT_NEAR(v, expected[n + 1], 1e-4) << "voxel " << i << j << k << " direction " << n;
          worst = std::max(worst, std::abs(v - expected[n + 1]));
        }
        ++functions;
      }
  EXPECT_EQ(functions, 24);
  std::printf("largest difference from func_discrete: %.3g\n", worst);
}

// Closed forms (x, y, z the unit direction): Y_0^0 = 1/sqrt(4 pi); Y_2^0 = sqrt(5/(16 pi))(3z^2-1);
// sqrt2 Re Y_2^1 = -sqrt(15/(4 pi)) x z, sqrt2 Im Y_2^1 = -sqrt(15/(4 pi)) y z (Condon-Shortley);
// sqrt2 Re Y_2^2 = sqrt(15/(16 pi)) (x^2 - y^2), sqrt2 Im Y_2^2 = sqrt(15/(4 pi)) x y.
TEST(Sh, BothBasesMatchClosedFormsOfOrderTwo) {
  const double pi = std::numbers::pi;
  std::mt19937_64 rng(5);
  for (int i = 0; i < 50; ++i) {
    const glm::dvec3 w = randomDirection(rng);
    const double x = w.x, y = w.y, z = w.z;
    const double reY21 = -std::sqrt(15 / (4 * pi)) * x * z, imY21 = -std::sqrt(15 / (4 * pi)) * y * z;
    const double reY22 = std::sqrt(15 / (16 * pi)) * (x * x - y * y), imY22 = std::sqrt(15 / (4 * pi)) * x * y;
    for (ShBasis b : {ShBasis::Tournier07, ShBasis::Descoteaux07}) {
      EXPECT_NEAR(single(b, false, 2, 0, 0).eval(w, nullptr), 0.5 / std::sqrt(pi), 1e-14);
      EXPECT_NEAR(single(b, false, 2, 2, 0).eval(w, nullptr), std::sqrt(5 / (16 * pi)) * (3 * z * z - 1), 1e-14);
    }
    // tournier07 (MRtrix3): m > 0 real parts, m < 0 imaginary parts.
    EXPECT_NEAR(single(ShBasis::Tournier07, false, 2, 2, 1).eval(w, nullptr), reY21, 1e-14);
    EXPECT_NEAR(single(ShBasis::Tournier07, false, 2, 2, -1).eval(w, nullptr), imY21, 1e-14);
    EXPECT_NEAR(single(ShBasis::Tournier07, false, 2, 2, 2).eval(w, nullptr), reY22, 1e-14);
    EXPECT_NEAR(single(ShBasis::Tournier07, false, 2, 2, -2).eval(w, nullptr), imY22, 1e-14);
    // Legacy tournier07 (MRtrix 0.2): the same without sqrt2.
    EXPECT_NEAR(single(ShBasis::Tournier07, true, 2, 2, 1).eval(w, nullptr), reY21 / std::sqrt(2.0), 1e-14);
    // descoteaux07: m > 0 imaginary parts, m < 0 real parts (legacy: of Y^|m|; otherwise of Y^m,
    // which is (-1)^m that).
    EXPECT_NEAR(single(ShBasis::Descoteaux07, true, 2, 2, 1).eval(w, nullptr), imY21, 1e-14);
    EXPECT_NEAR(single(ShBasis::Descoteaux07, true, 2, 2, -1).eval(w, nullptr), reY21, 1e-14);
    EXPECT_NEAR(single(ShBasis::Descoteaux07, false, 2, 2, -1).eval(w, nullptr), -reY21, 1e-14);
    EXPECT_NEAR(single(ShBasis::Descoteaux07, false, 2, 2, -2).eval(w, nullptr), reY22, 1e-14);
    EXPECT_NEAR(single(ShBasis::Descoteaux07, false, 2, 2, 2).eval(w, nullptr), imY22, 1e-14);
  }
}

// Gauss-Legendre nodes and weights on [-1, 1] (Newton on P_n from the Chebyshev guesses).
void gaussLegendre(int n, std::vector<double>& x, std::vector<double>& wt) {
  x.resize(std::size_t(n));
  wt.resize(std::size_t(n));
  for (int i = 0; i < n; ++i) {
    double z = std::cos(std::numbers::pi * (i + 0.75) / (n + 0.5)), dp = 0;
    for (int it = 0; it < 100; ++it) {
      double p0 = 1, p1 = z;
      for (int k = 2; k <= n; ++k) {
        const double p2 = ((2 * k - 1) * z * p1 - (k - 1) * p0) / k;
        p0 = p1;
        p1 = p2;
      }
      dp = n * (z * p1 - p0) / (z * z - 1);
      const double dz = p1 / dp;
      z -= dz;
      if (std::abs(dz) < 1e-16) break;
    }
    x[std::size_t(i)] = z;
    wt[std::size_t(i)] = 2 / ((1 - z * z) * dp * dp);
  }
}

// Orthonormality of the (non-legacy) bases at order 16 on pairs that include high m: a product
// rule exact for these integrands (polynomials of degree <= 32 in z: 20 Gauss-Legendre nodes;
// trigonometric polynomials of degree <= 32 in phi: 40 equal steps). Tolerance 1e-12: rounding.
TEST(Sh, BasesAreOrthonormalAtOrder16) {
  const int L = 16;
  const std::vector<std::pair<int, int>> lm = {{16, 16}, {16, -16}, {16, 3}, {14, -7}, {2, 1}, {16, 0}, {0, 0}};
  std::vector<double> zs, wz;
  gaussLegendre(20, zs, wz);
  const int np = 40;
  for (ShBasis b : {ShBasis::Tournier07, ShBasis::Descoteaux07})
    for (std::size_t p = 0; p < lm.size(); ++p)
      for (std::size_t q = p; q < lm.size(); ++q) {
        const ShExpansion A = single(b, false, L, lm[p].first, lm[p].second);
        const ShExpansion B = single(b, false, L, lm[q].first, lm[q].second);
        double sum = 0;
        for (std::size_t i = 0; i < zs.size(); ++i) {
          const double st = std::sqrt(1 - zs[i] * zs[i]);
          for (int j = 0; j < np; ++j) {
            const double ph = j * 2 * std::numbers::pi / np;
            const glm::dvec3 w{st * std::cos(ph), st * std::sin(ph), zs[i]};
            sum += wz[i] * A.eval(w, nullptr) * B.eval(w, nullptr);
          }
        }
        sum *= 2 * std::numbers::pi / np;
        EXPECT_NEAR(sum, p == q ? 1.0 : 0.0, 1e-12) << toString(b) << " (" << lm[p].first << ","
                                                     << lm[p].second << ") (" << lm[q].first << "," << lm[q].second << ")";
      }
}

// The analytic surface gradient against central differences along two tangent directions, at
// random points, near the poles and on the pole itself. Tolerance: 1e-6 of the gradient scale
// (the differences' truncation at a 1e-5 rad step, order 16).
TEST(Sh, SurfaceGradientMatchesFiniteDifferences) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-1, 1);
  for (ShBasis b : {ShBasis::Tournier07, ShBasis::Descoteaux07}) {
    ShExpansion e;
    e.basis = b;
    e.order = 16;
    for (int j = 0; j < ShExpansion::count(16); ++j) e.coefficients.push_back(u(rng) / (1 + j / 10.0));
    std::vector<glm::dvec3> ws = {{0, 0, 1}, {0, 0, -1}, glm::normalize(glm::dvec3(1e-7, 2e-7, 1)),
                                  glm::normalize(glm::dvec3(0.3, -1e-6, -1))};
    for (int i = 0; i < 40; ++i) ws.push_back(randomDirection(rng));
    for (const glm::dvec3& w : ws) {
      glm::dvec3 g;
      e.eval(w, &g);
      EXPECT_NEAR(glm::dot(g, w), 0.0, 1e-9) << "tangent";
      const glm::dvec3 a = glm::normalize(glm::cross(w, std::abs(w.x) < 0.9 ? glm::dvec3(1, 0, 0) : glm::dvec3(0, 1, 0)));
      const glm::dvec3 c = glm::cross(w, a);
      const double h = 1e-5;
      for (const glm::dvec3& t : {a, c}) {
        const double fd = (e.eval(glm::normalize(w + h * t), nullptr) - e.eval(glm::normalize(w - h * t), nullptr)) / (2 * h);
        EXPECT_NEAR(glm::dot(g, t), fd, 1e-6 * (1 + glm::length(g))) << toString(b) << " at " << w.x << "," << w.y << "," << w.z;
      }
    }
  }
}

TEST(Sh, WorldFormatBuildsTheShapeAndRefusesBadInput) {
  char c0[64];  // f = 2 everywhere
  std::snprintf(c0, sizeof c0, "%.17g", 2.0 * std::sqrt(4 * std::numbers::pi));
  auto world = [](const std::string& shape) {
    return "name = \"g\"\nbody = \"asteroid\"\n[shape]\ntype = \"sh\"\n" + shape + "\n[tiles]\nN = 9\nmax_level = 2\n";
  };
  // A sphere: r = offset + scale * 2.
  const WorldDesc w = parseWorld(world("coefficients = [" + std::string(c0) + ", 0, 0, 0, 0, 0]\noffset = 1.0\nscale = 3.0"));
  EXPECT_EQ(w.shape.kind, ShapeKind::Sh);
  EXPECT_EQ(w.shape.sh.order, 2);
  EXPECT_NEAR(w.shape.radiusMeters, 7.0, 1e-12);
  const Body b(w);
  EXPECT_NEAR(b.surfaceAtLatLon(12, 34, Source::direct()).radiusMeters, 7.0, 1e-12);
  EXPECT_NEAR(b.surfaceAtLatLon(12, 34, Source::tiles(1)).radiusMeters, 7.0, 1e-5);
  // A radius that reaches zero, a wrong coefficient count, both sources, a missing file, a voxel
  // outside the volume, an order above the coefficients'.
  auto refuses = [&](const std::string& shape, const std::string& needle) {
    try {
      parseWorld(world(shape));
      ADD_FAILURE() << "accepted: " << shape;
    } catch (const WorldError& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
      EXPECT_GT(e.line(), 0);
    }
  };
  refuses("coefficients = [" + std::string(c0) + ", 0, 0, 0, 0, 0]\noffset = -3.0", "above zero");
  refuses("coefficients = [1.0, 0, 0]", "no even-order symmetric basis");
  refuses("coefficients = [1.0]\nfile = \"x.nii\"", "exactly one of");
  refuses("file = \"/nonexistent/coef.nii.gz\"", "not found");
  refuses("file = \"" + kDipy + "func_coef.nii.gz\"\nvoxel = [2, 0, 0]", "outside the volume");
  refuses("file = \"" + kDipy + "func_coef.nii.gz\"\norder = 10", "shape.order");
  refuses("coefficients = [1.0]\nbasis = \"mrtrix\"", "shape.basis");
}

TEST(Sh, ShippedGlyphWorldLoadsTheInstalledOdf) {
  const WorldDesc w = loadWorld(std::string(REGOLITH_SOURCE_DIR) + "/worlds/glyph.toml");
  EXPECT_EQ(w.shape.sh.order, 8);
  EXPECT_EQ(w.shape.sh.coefficients.size(), 45u);
  const Body b(w);
  EXPECT_GT(b.minRadius(), 0.0);
  // The tiles hold the glyph's own radius: at N = 16 within a few centimetres of a 2.5 m glyph.
  const SurfacePoint d = b.surfaceAtLatLon(10, 10, Source::direct()), t = b.surfaceAtLatLon(10, 10, Source::tiles(0));
  EXPECT_NEAR(t.radiusMeters, d.radiusMeters, 0.05);
}
