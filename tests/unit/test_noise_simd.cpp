// SIMD batch noise (noise_simd.hpp) against the double scalar reference (noise.hpp, fbm.hpp), on
// every Highway target this CPU supports (each forced in turn, the default restored after).
//
// Error measures (stated once, used everywhere below):
//  * value:    max_i |v_simd - v_ref| / (max_i v_ref - min_i v_ref)   (relative to the value range
//              of the sample set);
//  * gradient: max_i |g_simd - g_ref|_2 / max_i |g_ref|_2             (relative to the gradient
//              scale of the sample set, Euclidean norms).
// Both must stay below tol::kSimdVsScalar.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <glm/geometric.hpp>
#include <limits>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "regolith/terrain/fbm.hpp"
#include "regolith/terrain/layers.hpp"
#include "regolith/terrain/noise.hpp"
#include "regolith/terrain/noise_simd.hpp"
#include "tolerances.hpp"

namespace {

namespace rt = regolith::terrain;
namespace simd = regolith::terrain::simd;
namespace tol = regolith::tol;

constexpr std::size_t kPoints = 10000;
constexpr double kScales[] = {1.0, 1e3, 1e6, 1e9};
constexpr rt::NoiseBasis kBases[] = {rt::NoiseBasis::Perlin, rt::NoiseBasis::Simplex};
constexpr std::uint32_t kSeed = 1234567u;

struct Points {
  std::vector<double> x, y, z;
  std::size_t size() const { return x.size(); }
  glm::dvec3 operator[](std::size_t i) const { return {x[i], y[i], z[i]}; }
};

// n random points within 1 % of the sphere of radius `radius` (uniform directions).
Points spherePoints(std::size_t n, double radius, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss;
  std::uniform_real_distribution<double> shell(0.99, 1.01);
  Points p;
  p.x.resize(n);
  p.y.resize(n);
  p.z.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    glm::dvec3 d{gauss(rng), gauss(rng), gauss(rng)};
    d = glm::normalize(d) * (radius * shell(rng));
    p.x[i] = d.x;
    p.y[i] = d.y;
    p.z[i] = d.z;
  }
  return p;
}

struct Batch {
  std::vector<float> v, gx, gy, gz;
  explicit Batch(std::size_t n) : v(n), gx(n), gy(n), gz(n) {}
};

struct Errors {
  double value = 0, grad = 0;
};

// The error measures of the header comment.
Errors compare(const std::vector<rt::NoiseSample>& ref, const Batch& b, bool withGrad) {
  double vmin = std::numeric_limits<double>::infinity(), vmax = -vmin, gscale = 0;
  double ev = 0, eg = 0;
  for (std::size_t i = 0; i < ref.size(); ++i) {
    vmin = std::min(vmin, ref[i].value);
    vmax = std::max(vmax, ref[i].value);
    gscale = std::max(gscale, glm::length(ref[i].grad));
    ev = std::max(ev, std::abs(double(b.v[i]) - ref[i].value));
    if (withGrad) {
      const glm::dvec3 g{b.gx[i], b.gy[i], b.gz[i]};
      eg = std::max(eg, glm::length(g - ref[i].grad));
    }
  }
  Errors e;
  e.value = ev / (vmax - vmin);
  e.grad = withGrad ? eg / gscale : 0.0;
  return e;
}

// Forces each supported target in turn; restores the default dispatch when it goes out of scope.
class ForEachTarget {
 public:
  template <class Fn>
  void operator()(Fn&& fn) const {
    for (const simd::Target& t : simd::supportedTargets()) {
      simd::forceTarget(t.id);
      SCOPED_TRACE("target " + t.name);
      EXPECT_EQ(simd::activeTargetName(), t.name);
      fn(t);
    }
    simd::forceTarget(0);
  }
  ~ForEachTarget() { simd::forceTarget(0); }
};

void noiseSimd(rt::NoiseBasis b, const Points& p, Batch& out, bool withGrad) {
  simd::noiseBatch(b, kSeed, p.x.data(), p.y.data(), p.z.data(), p.size(), out.v.data(),
                   withGrad ? out.gx.data() : nullptr, withGrad ? out.gy.data() : nullptr,
                   withGrad ? out.gz.data() : nullptr);
}

void fbmSimd(const rt::FbmSpec& spec, const Points& p, Batch& out, bool withGrad) {
  simd::fbmBatch(spec, p.x.data(), p.y.data(), p.z.data(), p.size(), out.v.data(),
                 withGrad ? out.gx.data() : nullptr, withGrad ? out.gy.data() : nullptr,
                 withGrad ? out.gz.data() : nullptr);
}

rt::FbmSpec fbmSpec(rt::NoiseBasis b, double k0) {
  rt::FbmSpec s;
  s.basis = b;
  s.octaves = 8;
  s.k0 = k0;
  s.seed = kSeed;
  return s;
}

// fBm octave-0 scales. The finest of 8 octaves is k0 2^7: for the k = 1e9 case the finest octave
// is put at 1e9 (k0 = 1e9 / 2^7), since k0 = 1e9 itself would take the finest octave to 1.3e11,
// beyond kMaxLatticeCoordinate (the documented input range).
double fbmK0(double k) {
  return k >= 1e9 ? k / 128.0 : k;
}

void expectBitwiseEqual(const std::vector<float>& a, const std::vector<float>& b,
                        const char* what) {
  ASSERT_EQ(a.size(), b.size());
  std::size_t bad = 0;
  for (std::size_t i = 0; i < a.size(); ++i) bad += (a[i] != b[i]) ? 1 : 0;
  EXPECT_EQ(bad, 0u) << what << ": " << bad << " of " << a.size() << " lanes differ";
}

TEST(NoiseSimd, TargetsListedAndForceable) {
  const auto targets = simd::supportedTargets();
  ASSERT_FALSE(targets.empty());
  for (std::size_t i = 1; i < targets.size(); ++i) EXPECT_GT(targets[i].id, targets[i - 1].id);
  const std::string best = simd::activeTargetName();
  EXPECT_EQ(best, targets.front().name);
  ForEachTarget{}([](const simd::Target&) {});
  EXPECT_EQ(simd::activeTargetName(), best);
  EXPECT_THROW(simd::forceTarget(3), std::invalid_argument);  // two bits: not one target
}

TEST(NoiseSimd, NoiseMatchesScalarReference) {
  ForEachTarget{}([](const simd::Target& t) {
    for (double k : kScales) {
      const Points p = spherePoints(kPoints, k, 42);
      for (rt::NoiseBasis b : kBases) {
        std::vector<rt::NoiseSample> ref(p.size());
        for (std::size_t i = 0; i < p.size(); ++i) ref[i] = rt::noiseGrad(b, kSeed, p[i]);
        Batch withGrad(p.size()), valueOnly(p.size());
        noiseSimd(b, p, withGrad, true);
        noiseSimd(b, p, valueOnly, false);
        const Errors e = compare(ref, withGrad, true);
        std::printf("[simd-vs-scalar] %-6s noise %-7s k=%-6g value %.2e grad %.2e\n",
                    t.name.c_str(), rt::toString(b), k, e.value, e.grad);
        EXPECT_LT(e.value, tol::kSimdVsScalar) << rt::toString(b) << " k=" << k;
        EXPECT_LT(e.grad, tol::kSimdVsScalar) << rt::toString(b) << " k=" << k;
        // The value-only path computes the same value, bit for bit.
        expectBitwiseEqual(valueOnly.v, withGrad.v, "value-only vs value+gradient");
      }
    }
  });
}

TEST(NoiseSimd, FbmMatchesScalarReference) {
  ForEachTarget{}([](const simd::Target& t) {
    for (double k : kScales) {
      const Points x = spherePoints(kPoints, 1.0, 7);
      for (rt::NoiseBasis b : kBases) {
        const rt::FbmSpec spec = fbmSpec(b, fbmK0(k));
        std::vector<rt::NoiseSample> ref(x.size());
        for (std::size_t i = 0; i < x.size(); ++i) ref[i] = rt::fbmScalar(spec, x[i]);
        Batch withGrad(x.size()), valueOnly(x.size());
        fbmSimd(spec, x, withGrad, true);
        fbmSimd(spec, x, valueOnly, false);
        const Errors e = compare(ref, withGrad, true);
        std::printf("[simd-vs-scalar] %-6s fbm8  %-7s k0=%-9g value %.2e grad %.2e\n",
                    t.name.c_str(), rt::toString(b), spec.k0, e.value, e.grad);
        EXPECT_LT(e.value, tol::kSimdVsScalar) << rt::toString(b) << " k0=" << spec.k0;
        EXPECT_LT(e.grad, tol::kSimdVsScalar) << rt::toString(b) << " k0=" << spec.k0;
        expectBitwiseEqual(valueOnly.v, withGrad.v, "fbm value-only vs value+gradient");
      }
    }
  });
}

// A node's batch path (SIMD for the noise kinds) against its eval in double at points xs.
Errors batchAgainstEval(const rt::HeightNode& node, const std::vector<glm::dvec3>& xs) {
  std::vector<rt::NoiseSample> ref(xs.size());
  for (std::size_t i = 0; i < xs.size(); ++i) {
    const rt::HeightSample h = node.eval(xs[i]);
    ref[i] = {h.value, h.grad};
  }
  std::vector<rt::HeightSample> out(xs.size());
  node.evalBatch(xs.data(), xs.size(), out.data());
  Batch got(xs.size());
  for (std::size_t i = 0; i < xs.size(); ++i) {
    got.v[i] = float(out[i].value);
    got.gx[i] = float(out[i].grad.x);
    got.gy[i] = float(out[i].grad.y);
    got.gz[i] = float(out[i].grad.z);
  }
  return compare(ref, got, true);
}

// Eroded fBm (the Hessian kernels and the erosion sums) against ErodedNode::eval in double, at
// the fBm scales, for no, moderate and strong erosion: the same measures and tolerance as fBm.
TEST(NoiseSimd, ErodedMatchesScalarReference) {
  ForEachTarget{}([](const simd::Target& t) {
    const Points x = spherePoints(kPoints, 1.0, 11);
    std::vector<glm::dvec3> xs(x.size());
    for (std::size_t i = 0; i < x.size(); ++i) xs[i] = x[i];
    for (double k : kScales)
      for (rt::NoiseBasis b : kBases)
        for (double erosion : {0.0, 1.5, 20.0}) {
          rt::ErodedParams p;
          p.noise.basis = b;
          p.noise.octaves = 8;
          p.noise.wavelengthMeters = 1.0 / fbmK0(k);
          p.noise.amplitudeMeters = 1.0;
          p.noise.seed = kSeed;
          p.erosion = erosion;
          const rt::NodePtr node = rt::makeEroded(rt::LayerContext{1.0}, p);
          const Errors e = batchAgainstEval(*node, xs);
          std::printf("[simd-vs-scalar] %-6s eroded8 %-7s k0=%-9g e=%-4g value %.2e grad %.2e\n",
                      t.name.c_str(), rt::toString(b), fbmK0(k), erosion, e.value, e.grad);
          EXPECT_LT(e.value, tol::kSimdVsScalar) << rt::toString(b) << " k0=" << fbmK0(k);
          EXPECT_LT(e.grad, tol::kSimdVsScalar) << rt::toString(b) << " k0=" << fbmK0(k);
        }
  });
}

// The creased kinds (billow, ridged: |n| rounded at its crease, and for ridged the weight chain
// between octaves) against BillowNode::eval and RidgedNode::eval in double, at the fBm scales and
// on every target: the same measures as fBm, the value within fBm's tolerance and the gradient
// within the creased kinds' (tolerances.hpp). Ridged is run with ridge gains that saturate the
// weight (8) and that never do (0.5).
TEST(NoiseSimd, CreasedKindsMatchScalarReference) {
  ForEachTarget{}([](const simd::Target& t) {
    const Points x = spherePoints(kPoints, 1.0, 13);
    std::vector<glm::dvec3> xs(x.size());
    for (std::size_t i = 0; i < x.size(); ++i) xs[i] = x[i];
    for (double k : kScales)
      for (rt::NoiseBasis b : kBases)
        for (int kind = 0; kind < 3; ++kind) {
          rt::NoiseParams np;
          np.basis = b;
          np.octaves = 8;
          np.wavelengthMeters = 1.0 / fbmK0(k);
          np.amplitudeMeters = 1.0;
          np.seed = kSeed;
          rt::NodePtr node;
          const char* name = "billow8";
          if (kind == 0) {
            node = rt::makeBillow(rt::LayerContext{1.0}, np);
          } else {
            rt::RidgedParams rp;
            rp.noise = np;
            rp.ridgeGain = kind == 1 ? 8.0 : 0.5;
            node = rt::makeRidged(rt::LayerContext{1.0}, rp);
            name = kind == 1 ? "ridged8/g8" : "ridged8/g.5";
          }
          const Errors e = batchAgainstEval(*node, xs);
          std::printf("[simd-vs-scalar] %-6s %-11s %-7s k0=%-9g value %.2e grad %.2e\n", t.name.c_str(), name,
                      rt::toString(b), fbmK0(k), e.value, e.grad);
          EXPECT_LT(e.value, tol::kSimdVsScalar) << name << " " << rt::toString(b) << " k0=" << fbmK0(k);
          EXPECT_LT(e.grad, tol::kSimdVsScalarCreasedGrad) << name << " " << rt::toString(b) << " k0=" << fbmK0(k);
        }
  });
}

// Cells whose int64 index crosses a multiple of 2^32 (the low word wraps, the carry reaches the
// high word) and large negative cells, up to kMaxLatticeCoordinate.
TEST(NoiseSimd, HighWordsAndCarriesMatchScalar) {
  Points p;
  std::mt19937_64 rng(99);
  std::uniform_real_distribution<double> near(-2.0, 2.0);
  const double bases[] = {-rt::kMaxLatticeCoordinate, -4294967296.0, 0.0, 4294967296.0,
                          rt::kMaxLatticeCoordinate - 4.0};
  for (double bx : bases) {
    for (double by : bases) {
      for (int r = 0; r < 64; ++r) {
        p.x.push_back(bx + near(rng));
        p.y.push_back(by + near(rng));
        p.z.push_back(bases[r % 5] + near(rng));
      }
    }
  }
  // Exact lattice points, signed zeros and tiny negatives (offset F rounds to exactly 1, docs/math.md
  // 9).
  const double special[] = {0.0,
                            -0.0,
                            -1e-300,
                            -1e-17,
                            1e-17,
                            1.0 - 1e-16,
                            -1.0,
                            1e9,
                            -1e9 - 1e-6,
                            4294967295.0,
                            -4294967296.0 - 1e-6};
  for (double sx : special) {
    for (double sy : special) {
      for (double sz : special) {
        p.x.push_back(sx);
        p.y.push_back(sy);
        p.z.push_back(sz);
      }
    }
  }
  ForEachTarget{}([&](const simd::Target&) {
    for (rt::NoiseBasis b : kBases) {
      std::vector<rt::NoiseSample> ref(p.size());
      for (std::size_t i = 0; i < p.size(); ++i) ref[i] = rt::noiseGrad(b, kSeed, p[i]);
      Batch out(p.size());
      noiseSimd(b, p, out, true);
      const Errors e = compare(ref, out, true);
      EXPECT_LT(e.value, tol::kSimdVsScalar) << rt::toString(b);
      EXPECT_LT(e.grad, tol::kSimdVsScalar) << rt::toString(b);
    }
  });
}

// One point per call gives the same bits as one call over all points.
TEST(NoiseSimd, IndependentOfBatchSplit) {
  const Points p = spherePoints(kPoints, 1e3, 5);
  const Points x = spherePoints(kPoints / 4, 1.0, 6);
  ForEachTarget{}([&](const simd::Target&) {
    for (rt::NoiseBasis b : kBases) {
      for (bool withGrad : {false, true}) {
        Batch all(p.size()), one(p.size());
        noiseSimd(b, p, all, withGrad);
        for (std::size_t i = 0; i < p.size(); ++i) {
          simd::noiseBatch(b, kSeed, &p.x[i], &p.y[i], &p.z[i], 1, &one.v[i],
                           withGrad ? &one.gx[i] : nullptr, withGrad ? &one.gy[i] : nullptr,
                           withGrad ? &one.gz[i] : nullptr);
        }
        expectBitwiseEqual(one.v, all.v, "noise value, n=1 calls vs one call");
        if (withGrad) {
          expectBitwiseEqual(one.gx, all.gx, "noise gx");
          expectBitwiseEqual(one.gy, all.gy, "noise gy");
          expectBitwiseEqual(one.gz, all.gz, "noise gz");
        }

        const rt::FbmSpec spec = fbmSpec(b, 1e3);
        Batch fall(x.size()), fone(x.size());
        fbmSimd(spec, x, fall, withGrad);
        for (std::size_t i = 0; i < x.size(); ++i) {
          simd::fbmBatch(spec, &x.x[i], &x.y[i], &x.z[i], 1, &fone.v[i],
                         withGrad ? &fone.gx[i] : nullptr, withGrad ? &fone.gy[i] : nullptr,
                         withGrad ? &fone.gz[i] : nullptr);
        }
        expectBitwiseEqual(fone.v, fall.v, "fbm value, n=1 calls vs one call");
        if (withGrad) {
          expectBitwiseEqual(fone.gx, fall.gx, "fbm gx");
          expectBitwiseEqual(fone.gy, fall.gy, "fbm gy");
          expectBitwiseEqual(fone.gz, fall.gz, "fbm gz");
        }
      }
    }
  });
}

// Tails: n = 1, 7, 17, 33 (below, between and above the lane counts 4, 8, 16) give the first n
// results of a 64-point batch, and write nothing past n.
TEST(NoiseSimd, TailHandling) {
  constexpr std::size_t kFull = 64, kGuard = 8;
  const Points p = spherePoints(kFull, 1e3, 11);
  const Points x = spherePoints(kFull, 1.0, 12);
  const float sentinel = -12345.0f;
  ForEachTarget{}([&](const simd::Target&) {
    for (rt::NoiseBasis b : kBases) {
      const rt::FbmSpec spec = fbmSpec(b, 10.0);
      Batch full(kFull), ffull(kFull);
      noiseSimd(b, p, full, true);
      fbmSimd(spec, x, ffull, true);
      for (std::size_t n : {std::size_t{1}, std::size_t{7}, std::size_t{17}, std::size_t{33}}) {
        SCOPED_TRACE("n = " + std::to_string(n));
        for (int which = 0; which < 2; ++which) {
          const Points& in = which == 0 ? p : x;
          const Batch& ref = which == 0 ? full : ffull;
          std::vector<float> v(n + kGuard, sentinel), gx(n + kGuard, sentinel),
              gy(n + kGuard, sentinel), gz(n + kGuard, sentinel);
          if (which == 0) {
            simd::noiseBatch(b, kSeed, in.x.data(), in.y.data(), in.z.data(), n, v.data(),
                             gx.data(), gy.data(), gz.data());
          } else {
            simd::fbmBatch(spec, in.x.data(), in.y.data(), in.z.data(), n, v.data(), gx.data(),
                           gy.data(), gz.data());
          }
          for (std::size_t i = 0; i < n; ++i) {
            EXPECT_EQ(v[i], ref.v[i]) << i;
            EXPECT_EQ(gx[i], ref.gx[i]) << i;
            EXPECT_EQ(gy[i], ref.gy[i]) << i;
            EXPECT_EQ(gz[i], ref.gz[i]) << i;
          }
          for (std::size_t i = n; i < n + kGuard; ++i) {
            EXPECT_EQ(v[i], sentinel) << "wrote past n at " << i;
            EXPECT_EQ(gx[i], sentinel) << "wrote past n at " << i;
            EXPECT_EQ(gy[i], sentinel) << "wrote past n at " << i;
            EXPECT_EQ(gz[i], sentinel) << "wrote past n at " << i;
          }
          // Value only, same tail.
          std::vector<float> vo(n + kGuard, sentinel);
          if (which == 0) {
            simd::noiseBatch(b, kSeed, in.x.data(), in.y.data(), in.z.data(), n, vo.data(), nullptr,
                             nullptr, nullptr);
          } else {
            simd::fbmBatch(spec, in.x.data(), in.y.data(), in.z.data(), n, vo.data(), nullptr,
                           nullptr, nullptr);
          }
          for (std::size_t i = 0; i < n; ++i) EXPECT_EQ(vo[i], ref.v[i]) << i;
          for (std::size_t i = n; i < n + kGuard; ++i) EXPECT_EQ(vo[i], sentinel) << i;
        }
      }
    }
  });
}

}  // namespace
