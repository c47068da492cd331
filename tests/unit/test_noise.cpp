// Scalar reference noise: determinism, range, continuity, gradients/Hessians, and precision far
// from the origin against an independent long-double implementation.
#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "regolith/terrain/fbm.hpp"
#include "regolith/terrain/noise.hpp"
#include "tolerances.hpp"

using namespace regolith;
using namespace regolith::terrain;

namespace {

using LD = long double;

// Independent long-double Perlin: same hash and gradient table, exact-offset input.
LD fadeL(LD t) { return t * t * t * (t * (t * 6 - 15) + 10); }
LD perlinRefL(std::uint32_t seed, const std::int64_t c[3], const LD f[3]) {
  LD sum = 0;
  for (int k = 0; k < 8; ++k) {
    const int o[3] = {k & 1, (k >> 1) & 1, (k >> 2) & 1};
    const unsigned g = latticeHash(seed, c[0] + o[0], c[1] + o[1], c[2] + o[2]) >> 28;
    LD v = kGradX[g] * (f[0] - o[0]) + kGradY[g] * (f[1] - o[1]) + kGradZ[g] * (f[2] - o[2]);
    for (int a = 0; a < 3; ++a) v *= o[a] ? fadeL(f[a]) : 1 - fadeL(f[a]);
    sum += v;
  }
  return sum;
}
LD perlinRefL(std::uint32_t seed, const LD p[3]) {
  std::int64_t c[3];
  LD f[3];
  for (int a = 0; a < 3; ++a) {
    const LD fl = std::floor(p[a]);
    c[a] = static_cast<std::int64_t>(fl);
    f[a] = p[a] - fl;
  }
  return perlinRefL(seed, c, f);
}

// Independent long-double simplex (textbook skew/unskew, all in long double).
LD simplexRefL(std::uint32_t seed, const LD p[3]) {
  const LD F3 = LD(1) / 3, G3 = LD(1) / 6;
  const LD s = (p[0] + p[1] + p[2]) * F3;
  std::int64_t c[3];
  for (int a = 0; a < 3; ++a) c[a] = static_cast<std::int64_t>(std::floor(p[a] + s));
  const LD t = (LD(c[0]) + LD(c[1]) + LD(c[2])) * G3;
  LD d0[3];
  for (int a = 0; a < 3; ++a) d0[a] = p[a] - (LD(c[a]) - t);
  // Rank the offsets: corner k adds 1 on the axes with the k largest offsets.
  int order[3] = {0, 1, 2};
  for (int i = 0; i < 3; ++i)
    for (int j = i + 1; j < 3; ++j)
      if (d0[order[j]] > d0[order[i]] ||
          (d0[order[j]] == d0[order[i]] && order[j] < order[i]))
        std::swap(order[i], order[j]);
  int off[3] = {0, 0, 0};
  LD sum = 0;
  for (int k = 0; k < 4; ++k) {
    if (k > 0) off[order[k - 1]] = 1;
    LD d[3], r2 = 0;
    for (int a = 0; a < 3; ++a) {
      d[a] = d0[a] - off[a] + k * G3;
      r2 += d[a] * d[a];
    }
    const LD tt = LD(kSimplexR2) - r2;
    if (tt <= 0) continue;
    const unsigned g = latticeHash(seed, c[0] + off[0], c[1] + off[1], c[2] + off[2]) >> 28;
    sum += tt * tt * tt * tt * (kGradX[g] * d[0] + kGradY[g] * d[1] + kGradZ[g] * d[2]);
  }
  return sum * LD(kSimplexScale);
}

glm::dvec3 randomUnit(std::mt19937_64& rng) {
  std::normal_distribution<double> n;
  glm::dvec3 v{n(rng), n(rng), n(rng)};
  return v / std::sqrt(v.x * v.x + v.y * v.y + v.z * v.z);
}

}  // namespace

TEST(Noise, DeterministicAndSeeded) {
  const glm::dvec3 p{12.3, -4.5, 6.7};
  EXPECT_EQ(perlin(7, p), perlin(7, p));
  EXPECT_NE(perlin(7, p), perlin(8, p));
  EXPECT_EQ(simplex(7, p), simplex(7, p));
  EXPECT_NE(simplex(7, p), simplex(8, p));
}

TEST(Noise, PerlinVanishesAtLatticePoints) {
  for (int i = -3; i < 3; ++i) EXPECT_EQ(perlin(1, glm::dvec3(i, 2 * i, -i)), 0.0);
}

TEST(Noise, RangeIsBoundedAndUsed) {
  // Justifies the |N| <= 1.1 bound (terrain/src/layers/common.hpp kNoiseBound) and checks the scale is not
  // degenerate: the observed extremes must exceed 0.5.
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-50, 50);
  double mp = 0, ms = 0;
  for (int i = 0; i < 200000; ++i) {
    const glm::dvec3 p{u(rng), u(rng), u(rng)};
    mp = std::max(mp, std::abs(perlin(3, p)));
    ms = std::max(ms, std::abs(simplex(3, p)));
  }
  EXPECT_LT(mp, 1.1);
  EXPECT_LT(ms, 1.1);
  EXPECT_GT(mp, 0.5);
  EXPECT_GT(ms, 0.5);
}

TEST(Noise, GradientAndHessianBoundsHold) {
  // The per-basis bounds behind HeightNode::maxGradient (terrain/src/layers/common.hpp kGradBound, kHessBound).
  std::mt19937_64 rng(12);
  std::uniform_real_distribution<double> u(-100, 100);
  const double gb[2] = {3.5, 7.0}, hb[2] = {17.0, 55.0};
  for (NoiseBasis b : {NoiseBasis::Perlin, NoiseBasis::Simplex}) {
    for (int i = 0; i < 300000; ++i) {
      const NoiseHessianSample s = noiseHess(b, 17, {u(rng), u(rng), u(rng)});
      double f = 0;
      for (int a = 0; a < 3; ++a)
        for (int c = 0; c < 3; ++c) f += s.hess[a][c] * s.hess[a][c];
      ASSERT_LE(glm::length(s.grad), gb[int(b)]);
      ASSERT_LE(std::sqrt(f), hb[int(b)]);
    }
  }
}

TEST(Noise, GradientAndHessianMatchCentralDifferences) {
  // Step 1e-5 lattice units: truncation ~h^2 |N'''| ~ 1e-9, rounding ~eps/h ~ 2e-11.
  const double h = 1e-5;
  std::mt19937_64 rng(2);
  std::uniform_real_distribution<double> u(-20, 20);
  for (NoiseBasis b : {NoiseBasis::Perlin, NoiseBasis::Simplex}) {
    double worstG = 0, worstH = 0;
    for (int i = 0; i < 10000; ++i) {
      const glm::dvec3 p{u(rng), u(rng), u(rng)};
      const NoiseHessianSample s = noiseHess(b, 5, p);
      const NoiseSample g = noiseGrad(b, 5, p);
      EXPECT_EQ(g.value, s.value);
      for (int a = 0; a < 3; ++a) {
        glm::dvec3 e(0.0);
        e[a] = h;
        const NoiseSample gp = noiseGrad(b, 5, p + e), gm = noiseGrad(b, 5, p - e);
        worstG = std::max(worstG, std::abs((gp.value - gm.value) / (2 * h) - s.grad[a]));
        for (int c = 0; c < 3; ++c)
          worstH = std::max(worstH, std::abs((gp.grad[c] - gm.grad[c]) / (2 * h) - s.hess[a][c]));
        EXPECT_NEAR(s.grad[a], g.grad[a], 1e-15) << "grad and hess paths disagree";
      }
    }
    // Noise gradients are O(1) and Hessians O(10) per lattice unit.
    EXPECT_LT(worstG, tol::kGradientFdRel) << toString(b);
    EXPECT_LT(worstH, 10 * tol::kGradientFdRel) << toString(b);
  }
}

TEST(Noise, ContinuousAcrossCellFaces) {
  // C1 across lattice planes: values and gradients either side of x = integer agree to O(eps).
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-20, 20);
  for (int i = 0; i < 2000; ++i) {
    glm::dvec3 p{std::floor(u(rng)), u(rng), u(rng)};
    const glm::dvec3 lo{std::nextafter(p.x, -1e9), p.y, p.z};
    const NoiseSample a = perlinGrad(9, lo), b = perlinGrad(9, p);
    EXPECT_NEAR(a.value, b.value, 1e-12);
    EXPECT_NEAR(glm::length(a.grad - b.grad), 0.0, 1e-10);
  }
}

TEST(Noise, MatchesLongDoubleReferenceAtModerateCoordinates) {
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> u(-1000, 1000);
  for (int i = 0; i < 20000; ++i) {
    const glm::dvec3 p{u(rng), u(rng), u(rng)};
    const LD pl[3] = {p.x, p.y, p.z};
    ASSERT_NEAR(perlin(11, p), double(perlinRefL(11, pl)), 1e-12);
    ASSERT_NEAR(simplex(11, p), double(simplexRefL(11, pl)), 1e-12);
  }
}

TEST(Noise, PrecisionAtLatticeCoordinate1e9) {
  // p = k w with k = 1e9, formed in double (as the layers do). The reference forms k w in long
  // double and splits it there (exact offset to ~1e-10). Agreement to 1e-5. The naive
  // float formulation must fail the same check, which shows the test can tell them apart.
  std::mt19937_64 rng(5);
  const double k = 1e9;
  double worstP = 0, worstS = 0, worstNaive = 0;
  for (int i = 0; i < 2000; ++i) {
    const glm::dvec3 w = randomUnit(rng);
    const glm::dvec3 p = k * w;
    const LD pl[3] = {LD(k) * LD(w.x), LD(k) * LD(w.y), LD(k) * LD(w.z)};
    const double refP = double(perlinRefL(13, pl)), refS = double(simplexRefL(13, pl));
    worstP = std::max(worstP, std::abs(perlin(13, p) - refP));
    worstS = std::max(worstS, std::abs(simplex(13, p) - refS));
    const glm::vec3 pf = glm::vec3(p);  // what a float pipeline would hold
    worstNaive = std::max(worstNaive, std::abs(perlin(13, glm::dvec3(pf)) - refP));
  }
  EXPECT_LT(worstP, tol::kLatticePrecision);
  EXPECT_LT(worstS, tol::kLatticePrecision);
  EXPECT_GT(worstNaive, 100 * tol::kLatticePrecision);
}

TEST(Noise, SplitKeepsOffsetInUnitInterval) {
  const LatticePoint a = splitLattice({-1e-300, 1e9 + 0.25, -3.5});
  EXPECT_GE(a.frac[0], 0.0);
  EXPECT_LE(a.frac[0], 1.0);  // may be exactly 1 (docs/math.md 9)
  EXPECT_EQ(a.cell[1], 1000000000);
  EXPECT_EQ(a.frac[1], 0.25);
  EXPECT_EQ(a.cell[2], -4);
  EXPECT_EQ(a.frac[2], 0.5);
}

TEST(Noise, FbmScalarGradientMatchesDifferences) {
  FbmSpec s;
  s.octaves = 8;
  s.k0 = 4.0;
  s.seed = 21;
  const double kmax = s.k0 * std::pow(s.lacunarity, s.octaves - 1);
  const double h = 1e-5 / kmax;  // 1e-5 of the finest cell
  std::mt19937_64 rng(6);
  for (int i = 0; i < 2000; ++i) {
    const glm::dvec3 x = randomUnit(rng);
    const NoiseSample n = fbmScalar(s, x);
    for (int a = 0; a < 3; ++a) {
      glm::dvec3 e(0.0);
      e[a] = h;
      const double fd = (fbmScalar(s, x + e).value - fbmScalar(s, x - e).value) / (2 * h);
      ASSERT_NEAR(fd, n.grad[a], tol::kGradientFdRel * kmax);
    }
  }
}
