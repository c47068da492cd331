// Every layer's analytic gradient against a double-precision central difference at 1e4 random
// points; batch path against the reference; bad parameters refused with clear messages.
#include <cmath>
#include <fstream>
#include <iterator>
#include <functional>
#include <random>

#include <gtest/gtest.h>

#include "regolith/terrain/error.hpp"
#include "regolith/terrain/layer_kinds.hpp"
#include "regolith/terrain/layers.hpp"
#include "regolith/terrain/noise_simd.hpp"
#include "regolith/terrain/world.hpp"
#include "tolerances.hpp"

using namespace regolith;
using namespace regolith::terrain;

namespace {

constexpr double kR = 1.0e6;  // 1000 km body

glm::dvec3 randomUnit(std::mt19937_64& rng) {
  std::normal_distribution<double> n;
  glm::dvec3 v{n(rng), n(rng), n(rng)};
  return v / std::sqrt(v.x * v.x + v.y * v.y + v.z * v.z);
}

NoiseParams noise(NoiseBasis b, int oct, double wavelength, std::uint32_t seed) {
  NoiseParams p;
  p.basis = b;
  p.octaves = oct;
  p.wavelengthMeters = wavelength;
  p.amplitudeMeters = 500.0;
  p.seed = seed;
  return p;
}

struct Case {
  std::string name;
  NodePtr node;
  double finestWavelength;  // metres: sets the finite-difference step
};

std::vector<Case> allLayers() {
  const LayerContext ctx{kR};
  std::vector<Case> c;
  c.push_back({"fbm-perlin", makeFbm(ctx, noise(NoiseBasis::Perlin, 8, 2e5, 1)), 2e5 / 128});
  c.push_back({"fbm-simplex", makeFbm(ctx, noise(NoiseBasis::Simplex, 8, 2e5, 2)), 2e5 / 128});
  c.push_back({"billow", makeBillow(ctx, noise(NoiseBasis::Perlin, 6, 1e5, 3)), 1e5 / 32});
  RidgedParams rp;
  rp.noise = noise(NoiseBasis::Perlin, 6, 1e5, 4);
  c.push_back({"ridged", makeRidged(ctx, rp), 1e5 / 32});
  ErodedParams ep;
  ep.noise = noise(NoiseBasis::Perlin, 8, 2e5, 5);
  ep.erosion = 2.0;
  c.push_back({"eroded-perlin", makeEroded(ctx, ep), 2e5 / 128});
  ep.noise.basis = NoiseBasis::Simplex;
  c.push_back({"eroded-simplex", makeEroded(ctx, ep), 2e5 / 128});
  WarpParams wp;
  wp.field = noise(NoiseBasis::Perlin, 3, 3e5, 6);
  wp.field.amplitudeMeters = 0.7 * 3e5;  // strong warp: folds in places (docs/math.md 11)
  c.push_back({"warp", makeWarp(ctx, wp, makeFbm(ctx, noise(NoiseBasis::Perlin, 5, 1e5, 7))),
               1e5 / 16});
  CraterParams cp;
  cp.maxRadiusMeters = 5e4;
  cp.classes = 4;
  cp.density = 0.8;
  cp.seed = 8;
  c.push_back({"craters", makeCraters(ctx, cp), 2.0 * 5e4 / 8});
  auto base = makeFbm(ctx, noise(NoiseBasis::Perlin, 4, 2e5, 9));
  c.push_back({"mask", makeMask(makeFbm(ctx, noise(NoiseBasis::Simplex, 4, 1e5, 10)), base, -100, 200),
               1e5 / 8});
  c.push_back({"sum-scale-offset",
               makeSum({makeScale(base, -0.5), makeOffset(makeCraters(ctx, cp), 30.0),
                        makeConstant(12.0)}),
               2.0 * 5e4 / 8});
  c.push_back({"constant", makeConstant(7.0), 1e5});
  c.push_back({"terrace", makeLayer("terrace", ctx, LayerValues().set("octaves", 5).set("wavelength", 2e5)
                                                    .set("amplitude", 400.0).set("steps", 3.0).set("seed", 11)),
               2e5 / 64});
  return c;
}

}  // namespace

TEST(Layers, AnalyticGradientMatchesCentralDifference) {
  // Step: 1e-6 of the finest lattice cell (in x units, finest wavelength / R * 1e-6).
  // Truncation ~ (1e-6)^2 of the gradient; rounding ~ eps |H| / step ~ 2e-10 of the gradient
  // scale. Every layer is differentiable everywhere (ridged/billow use a smooth |.|, layers.hpp),
  // so no sample is exempt.
  for (const Case& c : allLayers()) {
    std::mt19937_64 rng(42);
    const double h = 1e-6 * c.finestWavelength / kR;
    std::vector<glm::dvec3> xs(10000);
    double rms = 0;
    for (auto& x : xs) {
      x = randomUnit(rng);
      rms += glm::dot(c.node->eval(x).grad, c.node->eval(x).grad);
    }
    rms = std::sqrt(rms / static_cast<double>(xs.size()));
    int bad = 0;
    double worst = 0;
    for (const auto& x : xs) {
      const HeightSample s = c.node->eval(x);
      ASSERT_TRUE(std::isfinite(s.value)) << c.name;
      glm::dvec3 fd;
      for (int a = 0; a < 3; ++a) {
        glm::dvec3 e(0.0);
        e[a] = h;
        fd[a] = (c.node->eval(x + e).value - c.node->eval(x - e).value) / (2 * h);
      }
      const double err = glm::length(fd - s.grad) / std::max(glm::length(s.grad), rms + 1e-300);
      worst = std::max(worst, err);
      if (err > tol::kGradientFdRel) ++bad;
    }
    if (c.name == "constant") {
      EXPECT_EQ(rms, 0.0);
    } else {
      EXPECT_GT(rms, 0.0) << c.name;
    }
    EXPECT_EQ(bad, 0) << c.name << " worst relative error " << worst;
  }
}

TEST(Layers, BatchPathMatchesReference) {
  // Batch = SIMD float offsets for fBm-based layers; scalar loop for the rest.
  std::mt19937_64 rng(43);
  std::vector<glm::dvec3> xs(1000);
  for (auto& x : xs) x = randomUnit(rng);
  for (const Case& c : allLayers()) {
    std::vector<HeightSample> out(xs.size());
    c.node->evalBatch(xs.data(), xs.size(), out.data());
    const double scale = std::max(c.node->maxAbsHeight(), 1.0);
    // Gradients relative to the largest reference gradient of the sample (as in test_noise_simd).
    // Not for the warp: its float displacement moves the point the child is evaluated at by about
    // 1e-7 of the warp distance, and the strong warp of this case turns that into 2.1e-5 of the
    // gradient scale (measured), a property of float displacement rather than of a kernel.
    const bool checkGrad = c.name != "warp";
    double gscale = 0;
    for (const auto& x : xs) gscale = std::max(gscale, glm::length(c.node->eval(x).grad));
    for (std::size_t i = 0; i < xs.size(); ++i) {
      const HeightSample r = c.node->eval(xs[i]);
      ASSERT_NEAR(out[i].value, r.value, tol::kSimdVsScalar * scale) << c.name;
      if (checkGrad) {
        ASSERT_LE(glm::length(out[i].grad - r.grad), tol::kSimdVsScalar * std::max(gscale, 1.0))
            << c.name;
      }
    }
  }
}

// A node that counts the points its batch path is asked for: eval() is a smooth scalar function
// (no SIMD), so the batch results must equal eval() bit for bit.
class CountingNode final : public HeightNode {
 public:
  explicit CountingNode(double bias) : bias_(bias) {}
  HeightSample eval(const glm::dvec3& x) const override {
    return {bias_ + 300.0 * std::sin(7.0 * x.x) * std::cos(5.0 * x.y),
            {2100.0 * std::cos(7.0 * x.x) * std::cos(5.0 * x.y),
             -1500.0 * std::sin(7.0 * x.x) * std::sin(5.0 * x.y), 0.0}};
  }
  double maxAbsHeight() const override { return std::abs(bias_) + 300.0; }
  double maxGradient() const override { return 2600.0; }
  std::string describe() const override { return "counting"; }
  NodeSpec spec() const override { return {}; }
  mutable std::size_t calls = 0, points = 0;

 protected:
  void evalPoints(const PointSet& p, HeightSample* out, BatchScratch&) const override {
    ++calls;
    points += p.n;
    for (std::size_t i = 0; i < p.n; ++i) out[i] = eval(p.x[i]);
  }

 private:
  double bias_;
};

// The batch path evaluates the graph as a DAG: a layer that is also another layer's mask runs
// once per batch, the masked layer runs only where the mask's weight is not 0, and the result is
// bit-identical to eval() (which evaluates the graph as a tree).
// The crater batch path computes each cell's crater once per batch and class (a table in the
// batch scratch) and must give eval's result bit for bit: on a tile-like patch (cells shared by
// many points, all cached), on points scattered over the sphere (more cells than the table
// caches: the direct fallback), with the last class faded in (band limiting), and with one class.
TEST(Layers, CraterBatchIsEvalBitForBit) {
  const double R = 1.7374e6;
  const LayerContext ctx{R};
  CraterParams cp;
  cp.maxRadiusMeters = 3e4;
  cp.classes = 7;
  cp.density = 0.7;
  cp.seed = 21;
  const NodePtr full = makeCraters(ctx, cp);
  BandLimitMemo memo;
  // The limited field: the kept classes (the last faded in) plus the mean of the others.
  const NodePtr limited = full->withoutDetailBelow(3e-4, memo);
  ASSERT_TRUE(limited && limited->spec().kind == NodeSpec::Kind::Sum);
  const HeightNode* kept = limited->children()[0];
  ASSERT_TRUE(kept->spec().kind == NodeSpec::Kind::Craters && kept->spec().lastClassFade < 1.0)
      << "the cut fades its last class in";
  const NodePtr faded = std::shared_ptr<const HeightNode>(limited, kept);
  CraterParams one = cp;
  one.classes = 1;
  std::mt19937_64 rng(4);
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  std::vector<glm::dvec3> patch, scattered;
  const glm::dvec3 c = glm::normalize(glm::dvec3(0.3, -0.5, 0.8));
  const glm::dvec3 e1 = glm::normalize(glm::cross(c, glm::dvec3(0, 0, 1))), e2 = glm::cross(c, e1);
  for (int j = 0; j < 71; ++j)
    for (int i = 0; i < 71; ++i) patch.push_back(glm::normalize(c + (0.02 * (i - 35) / 35) * e1 + (0.02 * (j - 35) / 35) * e2));
  for (int i = 0; i < 6000; ++i) scattered.push_back(glm::normalize(glm::dvec3(u(rng), u(rng), u(rng))));
  int nonzero = 0;
  for (const NodePtr& node : {full, faded, limited, makeCraters(ctx, one)})
    for (const auto* pts : {&patch, &scattered}) {
      std::vector<HeightSample> out(pts->size());
      node->evalBatch(pts->data(), pts->size(), out.data());
      for (std::size_t i = 0; i < pts->size(); ++i) {
        const HeightSample r = node->eval((*pts)[i]);
        ASSERT_EQ(out[i].value, r.value) << i;
        ASSERT_EQ(out[i].grad.x, r.grad.x) << i;
        ASSERT_EQ(out[i].grad.y, r.grad.y) << i;
        ASSERT_EQ(out[i].grad.z, r.grad.z) << i;
        nonzero += r.value != 0.0;
      }
    }
  EXPECT_GT(nonzero, 5000) << "the points see craters";
}

TEST(Layers, BatchEvaluatesSharedNodesOnceAndSkipsMaskedOutPoints) {
  auto shared = std::make_shared<CountingNode>(-50.0);  // the mask's weight is 0 at about half
  auto masked = std::make_shared<CountingNode>(10.0);
  const NodePtr g = makeSum({shared, makeMask(masked, shared, 0.0, 150.0), makeScale(shared, 0.5)});
  std::mt19937_64 rng(44);
  std::vector<glm::dvec3> xs(3000);
  for (auto& x : xs) x = randomUnit(rng);
  std::size_t weighted = 0;
  for (const auto& x : xs) weighted += shared->eval(x).value > 0.0 ? 1 : 0;
  ASSERT_GT(weighted, xs.size() / 5);
  ASSERT_LT(weighted, xs.size() * 4 / 5);
  std::vector<HeightSample> out(xs.size());
  BatchScratch scratch;
  for (int pass = 0; pass < 2; ++pass) {  // the second pass reuses the scratch
    shared->calls = shared->points = masked->calls = masked->points = 0;
    g->evalBatch(xs.data(), xs.size(), out.data(), scratch);
    EXPECT_EQ(shared->calls, 1u);
    EXPECT_EQ(shared->points, xs.size());
    EXPECT_EQ(masked->points, weighted);
    for (std::size_t i = 0; i < xs.size(); ++i) {
      const HeightSample r = g->eval(xs[i]);
      ASSERT_EQ(out[i].value, r.value) << i;
      ASSERT_EQ(out[i].grad, r.grad) << i;
    }
  }
}

// The glue's SIMD lanes (the mask's blend, a noise node's result times its amplitude, added into
// a sum) give the scalar code's bits on every compiled target: a mask as the root (its own
// result), with every weight above 0 (no compaction) and inside a sum after its first child; and
// fBm layers alone and summed, against their kernels' own output scaled in double.
TEST(Layers, GlueLanesGiveTheScalarBitsOnEveryTarget) {
  struct Restore {
    ~Restore() { simd::forceTarget(0); }
  } restore;
  auto base = std::make_shared<CountingNode>(-50.0);  // weights below 0, in (0, 1) and above 1
  auto high = std::make_shared<CountingNode>(400.0);  // every weight above 0
  auto layer = std::make_shared<CountingNode>(10.0);
  const NodePtr masks[] = {makeMask(layer, base, 0.0, 150.0), makeMask(layer, high, 0.0, 500.0),
                           makeSum({base, makeMask(layer, base, 0.0, 150.0)})};
  const LayerContext ctx{kR};
  const NodePtr f1 = makeFbm(ctx, noise(NoiseBasis::Perlin, 5, 2.0e5, 3));
  const NodePtr f2 = makeFbm(ctx, noise(NoiseBasis::Simplex, 4, 7.0e4, 4));
  const NodePtr sum = makeSum({f1, f2});
  std::mt19937_64 rng(46);
  const std::size_t n = 1001;  // no multiple of any vector width
  std::vector<glm::dvec3> xs(n);
  for (auto& x : xs) x = randomUnit(rng);
  std::vector<double> px(n), py(n), pz(n);
  for (std::size_t i = 0; i < n; ++i) {
    px[i] = xs[i].x;
    py[i] = xs[i].y;
    pz[i] = xs[i].z;
  }
  std::vector<HeightSample> out(n);
  for (const simd::Target& t : simd::supportedTargets()) {
    simd::forceTarget(t.id);
    SCOPED_TRACE("target " + t.name);
    for (const NodePtr& g : masks) {
      g->evalBatch(xs.data(), n, out.data());
      for (std::size_t i = 0; i < n; ++i) {
        const HeightSample r = g->eval(xs[i]);
        ASSERT_EQ(out[i].value, r.value) << i;
        ASSERT_EQ(out[i].grad, r.grad) << i;
      }
    }
    // The kernels' float results, scaled and summed in double here.
    std::vector<float> v[2], gx[2], gy[2], gz[2];
    const NodePtr fs[2] = {f1, f2};
    for (int k = 0; k < 2; ++k) {
      v[k].resize(n), gx[k].resize(n), gy[k].resize(n), gz[k].resize(n);
      simd::fbmBatch(fs[k]->spec().fbm[0], px.data(), py.data(), pz.data(), n, v[k].data(),
                     gx[k].data(), gy[k].data(), gz[k].data());
    }
    auto term = [&](int k, std::size_t i) {
      const double a = fs[k]->spec().amplitude;
      return HeightSample{a * v[k][i], a * glm::dvec3(gx[k][i], gy[k][i], gz[k][i])};
    };
    f1->evalBatch(xs.data(), n, out.data());
    for (std::size_t i = 0; i < n; ++i) {
      ASSERT_EQ(out[i].value, term(0, i).value) << i;
      ASSERT_EQ(out[i].grad, term(0, i).grad) << i;
    }
    sum->evalBatch(xs.data(), n, out.data());
    for (std::size_t i = 0; i < n; ++i) {
      const HeightSample a = term(0, i), b = term(1, i);
      ASSERT_EQ(out[i].value, (0.0 + a.value) + b.value) << i;
      ASSERT_EQ(out[i].grad, (glm::dvec3(0.0) + a.grad) + b.grad) << i;
    }
  }
}

// Band limiting keeps a shared layer shared: the Earth-like pattern (a layer that is also the
// mask of another), cut at a texel that drops octaves of both.
TEST(Layers, BandLimitKeepsSharedNodesShared) {
  const LayerContext ctx{kR};
  const NodePtr continents = makeFbm(ctx, noise(NoiseBasis::Perlin, 8, 4e5, 1));
  ErodedParams ep;
  ep.noise = noise(NoiseBasis::Perlin, 10, 6e4, 2);
  const NodePtr g = makeSum({continents, makeMask(makeEroded(ctx, ep), continents, 0, 200)});
  const NodePtr lim = bandLimit(g, 2e-3);  // 2 km texels on a 1000 km body
  ASSERT_NE(lim, g);
  const auto top = lim->children();
  ASSERT_EQ(top.size(), 2u);
  const auto mask = top[1]->children();
  ASSERT_EQ(mask.size(), 2u);
  EXPECT_NE(top[0], continents.get());  // octaves were cut
  EXPECT_EQ(top[0], mask[1]);           // and the cut layer is still one node
}

// A layer that band limiting leaves as nothing (its coarsest octave finer than the texel can hold)
// is dropped from its sum, and the limited sum is bit for bit the sum that keeps it as a zero
// (batch and eval alike), including at points where the kept layers sum to exactly zero.
TEST(Layers, BandLimitDropsLayersLeftAsNothingFromSums) {
  const LayerContext ctx{kR};
  const NodePtr coarse = makeFbm(ctx, noise(NoiseBasis::Perlin, 6, 4e5, 1));
  const NodePtr fine = makeFbm(ctx, noise(NoiseBasis::Simplex, 4, 50.0, 2));  // 50 m cells
  const NodePtr g = makeSum({makeConstant(0.0), coarse, fine, makeScale(coarse, -1.0)});
  const double texel = 2e-3;  // 2 km texels on a 1000 km body: nothing of `fine` fits
  const NodePtr lim = bandLimit(g, texel);
  ASSERT_NE(lim, g);
  // The cut layer is dropped; the world's own constant stays (band limiting did not change it).
  EXPECT_EQ(lim->children().size(), 3u);
  const NodePtr kept = makeSum({makeConstant(0.0), bandLimit(coarse, texel), makeConstant(0.0),
                                makeScale(bandLimit(coarse, texel), -1.0)});
  std::mt19937_64 rng(45);
  std::vector<glm::dvec3> xs(2000);
  for (auto& x : xs) x = randomUnit(rng);
  std::vector<HeightSample> a(xs.size()), b(xs.size());
  lim->evalBatch(xs.data(), xs.size(), a.data());
  kept->evalBatch(xs.data(), xs.size(), b.data());
  for (std::size_t i = 0; i < xs.size(); ++i) {
    ASSERT_EQ(std::signbit(a[i].value), std::signbit(b[i].value)) << i;
    ASSERT_EQ(a[i].value, b[i].value) << i;
    ASSERT_EQ(a[i].grad, b[i].grad) << i;
    const HeightSample r = lim->eval(xs[i]), q = kept->eval(xs[i]);
    ASSERT_EQ(std::signbit(r.value), std::signbit(q.value)) << i;
    ASSERT_EQ(r.value, q.value) << i;
    ASSERT_EQ(r.grad, q.grad) << i;
  }
  // Everything cut: the sum itself becomes nothing.
  EXPECT_EQ(bandLimit(makeSum({fine, fine}), texel)->spec().kind, NodeSpec::Kind::Constant);
}

// Band limiting keeps the mean of what it leaves out (docs/math.md 12): billow, ridged and crater
// layers (one field of fresh craters, one of deep bowls whose mean is below 0) cut at a texel
// that drops most of their octaves or classes differ from the full
// layer by a mean of 0 over the sphere, within 4 standard errors of 20,000 random points, and the
// kept part alone (the limited node's first child, without the constant) would not: its mean
// difference is more than 10 standard errors from 0. An fBm layer (mean 0 by its gradient set)
// gets no constant.
TEST(Layers, BandLimitKeepsTheMeanOfWhatItLeavesOut) {
  const LayerContext ctx{kR};
  RidgedParams rp;
  rp.noise = noise(NoiseBasis::Perlin, 8, 2e4, 3);
  CraterParams cp;
  cp.maxRadiusMeters = 1e4;
  cp.classes = 8;
  cp.density = 0.6;
  cp.seed = 5;
  CraterParams deep = cp;
  deep.depthRatio = 0.5;
  deep.rimRatio = 0.01;
  deep.ejectaReach = 1.5;
  deep.seed = 6;
  struct Cut {
    const char* name;
    NodePtr full;
    double texel;
  };
  // Texels of 1.5e-3 (1.5 km on the 1000 km body) keep 3 of the noise layers' octaves and 3 of
  // the crater classes (diameters 20 km down to 156 m), the last one faded in.
  const std::vector<Cut> cuts = {
      {"billow", makeBillow(ctx, noise(NoiseBasis::Perlin, 8, 2e4, 2)), 1.5e-3},
      {"billow simplex", makeBillow(ctx, noise(NoiseBasis::Simplex, 8, 2e4, 4)), 1.5e-3},
      {"ridged", makeRidged(ctx, rp), 1.5e-3},
      {"craters", makeCraters(ctx, cp), 1.5e-3},
      // Deep bowls, low rims, short ejecta: the bowl's term of the mean decides its sign.
      {"deep craters", makeCraters(ctx, deep), 1.5e-3},
  };
  std::mt19937_64 rng(46);
  std::vector<glm::dvec3> xs(20000);
  for (auto& x : xs) x = randomUnit(rng);
  for (const Cut& c : cuts) {
    const NodePtr lim = bandLimit(c.full, c.texel);
    ASSERT_EQ(lim->spec().kind, NodeSpec::Kind::Sum) << c.name << ": the kept octaves and a constant";
    const auto parts = lim->children();
    ASSERT_EQ(parts.size(), 2u) << c.name;
    ASSERT_EQ(parts[1]->spec().kind, NodeSpec::Kind::Constant) << c.name;
    double sum = 0, sq = 0, sumKept = 0, sqKept = 0;
    for (const glm::dvec3& x : xs) {
      const double f = c.full->eval(x).value, d = lim->eval(x).value - f, dk = parts[0]->eval(x).value - f;
      sum += d;
      sq += d * d;
      sumKept += dk;
      sqKept += dk * dk;
    }
    const double n = static_cast<double>(xs.size());
    const double mean = sum / n, se = std::sqrt((sq / n - mean * mean) / n);
    const double meanKept = sumKept / n, seKept = std::sqrt((sqKept / n - meanKept * meanKept) / n);
    std::printf("%s: constant %.4g m; mean difference %.4g +- %.2g m with it, %.4g +- %.2g m without\n", c.name,
                parts[1]->eval(xs[0]).value, mean, se, meanKept, seKept);
    EXPECT_LT(std::abs(mean), 4.0 * se) << c.name;
    EXPECT_GT(std::abs(meanKept), 10.0 * seKept) << c.name;
  }
  const NodePtr fbm = makeFbm(ctx, noise(NoiseBasis::Perlin, 8, 2e4, 1));
  EXPECT_EQ(bandLimit(fbm, 1.5e-3)->spec().kind, NodeSpec::Kind::Fbm) << "fBm: no constant";
  // A computed mean is not held to the range a world file's constant is (|height| <= 1e7 m).
  NoiseParams big = noise(NoiseBasis::Perlin, 8, 2e4, 2);
  big.amplitudeMeters = 1e9;
  NodePtr bigLim;
  EXPECT_NO_THROW(bigLim = bandLimit(makeBillow(ctx, big), 1.5e-3));
  ASSERT_TRUE(bigLim);
  EXPECT_LT(bigLim->children().at(1)->eval(xs[0]).value, -1e7);
}

TEST(Layers, BoundsHoldOnSamples) {
  // maxAbsHeight bounds |H| (bounding shells); maxGradient bounds |dH/dx| (safe ray steps).
  std::mt19937_64 rng(44);
  for (const Case& c : allLayers()) {
    double m = 0, g = 0;
    for (int i = 0; i < 5000; ++i) {
      const HeightSample s = c.node->eval(randomUnit(rng));
      m = std::max(m, std::abs(s.value));
      g = std::max(g, glm::length(s.grad));
    }
    EXPECT_LE(m, c.node->maxAbsHeight()) << c.name;
    EXPECT_LE(g, c.node->maxGradient()) << c.name;
  }
}

namespace {
std::string errorOf(const std::function<void()>& f) {
  try {
    f();
  } catch (const regolith::Error& e) {
    return e.what();
  }
  return "<no error>";
}
}  // namespace

TEST(Layers, BadParametersAreRefusedClearly) {
  const LayerContext ctx{kR};
  auto withOctaves = [&](int o) {
    auto p = noise(NoiseBasis::Perlin, o, 1e5, 1);
    return [=] { makeFbm(ctx, p); };
  };
  EXPECT_EQ(errorOf(withOctaves(0)), "fbm.octaves must be in [1, 32], got 0");
  EXPECT_EQ(errorOf(withOctaves(64)), "fbm.octaves must be in [1, 32], got 64");
  auto p = noise(NoiseBasis::Perlin, 4, -3.0, 1);
  EXPECT_EQ(errorOf([&] { makeFbm(ctx, p); }), "fbm.wavelength must be finite and > 0, got -3");
  p.wavelengthMeters = std::nan("");
  EXPECT_EQ(errorOf([&] { makeFbm(ctx, p); }), "fbm.wavelength must be finite and > 0, got nan");
  p = noise(NoiseBasis::Perlin, 4, 1e5, 1);
  p.amplitudeMeters = std::nan("");
  EXPECT_EQ(errorOf([&] { makeRidged(ctx, {p}); }), "ridged.amplitude must be finite, got nan");
  p.amplitudeMeters = -1;
  EXPECT_EQ(errorOf([&] { makeBillow(ctx, p); }), "billow.amplitude must be >= 0 metres, got -1");
  p = noise(NoiseBasis::Perlin, 4, 1e5, 1);
  p.gain = 0;
  EXPECT_EQ(errorOf([&] { makeFbm(ctx, p); }), "fbm.gain must be in (0, 1], got 0");
  p = noise(NoiseBasis::Perlin, 32, 1e-3, 1);  // finest octave far below a lattice double resolves
  EXPECT_NE(errorOf([&] { makeFbm(ctx, p); }).find("beyond the supported"), std::string::npos);
  CraterParams cp;
  cp.density = 0;
  EXPECT_EQ(errorOf([&] { makeCraters(ctx, cp); }), "craters.density must be in (0, 1], got 0");
  EXPECT_EQ(errorOf([&] { makeConstant(INFINITY); }), "constant.height must be finite, got inf");
  EXPECT_EQ(errorOf([&] { makeMask(makeConstant(1), makeConstant(1), 2, 1); }),
            "mask.high must be > mask.low, got 2 and 1");
  EXPECT_EQ(errorOf([&] { makeFbm(LayerContext{-5}, noise(NoiseBasis::Perlin, 4, 1e5, 1)); }),
            "radius must be finite and > 0, got -5");
}

TEST(Layers, DescribeGraphListsEveryNode) {
  const LayerContext ctx{kR};
  auto g = makeSum({makeFbm(ctx, noise(NoiseBasis::Perlin, 4, 1e5, 1)), makeConstant(3)});
  const std::string d = describeGraph(*g);
  EXPECT_NE(d.find("sum of 2"), std::string::npos);
  EXPECT_NE(d.find("  fbm perlin octaves=4"), std::string::npos);
  EXPECT_NE(d.find("  constant 3m"), std::string::npos);
}

// The layer-kind descriptors (layer_kinds.hpp): every kind builds from its table's defaults and
// required keys, every range of the table is enforced by the C++ API with the kind and key named,
// and the parameter tables of docs/worlds.md are the ones the descriptors generate.
namespace {
// A value inside a parameter's range, for the required keys.
double inside(const LayerParam& p) {
  if (p.key == "wavelength") return 1e5;
  if (p.key == "max_radius") return 2e4;
  if (std::isinf(p.hi)) return p.lo + 100.0;
  return 0.5 * (p.lo + p.upper(kR));  // (a range may end at a multiple of the radius)
}
}  // namespace

TEST(LayerKinds, EveryKindBuildsFromItsTable) {
  const LayerContext ctx{kR};
  std::mt19937_64 rng(45);
  for (const LayerKind* k : layerKinds()) {
    LayerValues v;
    for (const LayerParam& p : k->params)
      if (!p.def && p.type != LayerParam::Type::Choice) v.set(p.key, inside(p));
    const NodePtr n = makeLayer(k->name, ctx, v);
    ASSERT_TRUE(n) << k->name;
    for (int i = 0; i < 100; ++i) {
      const HeightSample h = n->eval(randomUnit(rng));
      ASSERT_TRUE(std::isfinite(h.value) && std::isfinite(glm::length(h.grad))) << k->name;
      ASSERT_LE(std::abs(h.value), n->maxAbsHeight()) << k->name;
    }
  }
}

TEST(LayerKinds, RangesOfTheTableAreEnforced) {
  const LayerContext ctx{kR};
  for (const LayerKind* k : layerKinds()) {
    LayerValues base;
    for (const LayerParam& p : k->params)
      if (!p.def && p.type != LayerParam::Type::Choice) base.set(p.key, inside(p));
    for (const LayerParam& p : k->params) {
      if (p.type == LayerParam::Type::Choice) {
        LayerValues v = base;
        v.set(p.key, std::string("no-such-word"));
        EXPECT_NE(errorOf([&] { makeLayer(k->name, ctx, v); }).find(k->name + "." + p.key + " must be one of"),
                  std::string::npos);
        continue;
      }
      const double below = p.lo - 1.0;  // every range here has a finite lower end
      LayerValues v = base;
      v.set(p.key, below);
      const std::string e = errorOf([&] { makeLayer(k->name, ctx, v); });
      EXPECT_EQ(e.rfind(k->name + "." + p.key + " must be", 0), 0u) << k->name << "." << p.key << ": " << e;
    }
    LayerValues v = base;
    v.set("no_such_key", 1.0);
    EXPECT_EQ(errorOf([&] { makeLayer(k->name, ctx, v); }), k->name + " has no parameter \"no_such_key\"");
  }
  EXPECT_NE(errorOf([&] { makeLayer("plateau", ctx, {}); }).find("unknown layer kind \"plateau\""), std::string::npos);
  EXPECT_EQ(errorOf([&] { makeLayer("fbm", ctx, LayerValues().set("amplitude", 1.0)); }), "fbm.wavelength is required");
}

TEST(LayerKinds, WorldsDocHoldsTheGeneratedTables) {
  std::ifstream f(REGOLITH_SOURCE_DIR "/docs/worlds.md");
  ASSERT_TRUE(f) << "docs/worlds.md";
  const std::string doc((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  EXPECT_NE(doc.find(layerKindsMarkdown()), std::string::npos)
      << "docs/worlds.md must hold the output of `worldgen info --kinds` verbatim:\n" << layerKindsMarkdown();
}

// A world file with the terrace kind reads through the same table (defaults and ranges), and its
// height is the layer makeLayer builds from the same values.
TEST(LayerKinds, TerraceReadsFromAWorldFile) {
  const WorldDesc w = parseWorld(R"(
[shape]
type = "sphere"
radius = 1.0e6
[[layers]]
type = "terrace"
wavelength = 2.0e5
amplitude = 400.0
steps = 3.0
seed = 11
)");
  const NodePtr ref = makeLayer("terrace", LayerContext{1e6}, LayerValues().set("wavelength", 2e5)
                                                                  .set("amplitude", 400.0).set("steps", 3.0).set("seed", 11));
  std::mt19937_64 rng(46);
  for (int i = 0; i < 50; ++i) {
    const glm::dvec3 x = randomUnit(rng);
    EXPECT_EQ(w.height->eval(x).value, ref->eval(x).value);
  }
  EXPECT_NE(errorOf([] {
              parseWorld("[shape]\ntype = \"sphere\"\nradius = 1.0e6\n[[layers]]\ntype = \"terrace\"\n"
                         "wavelength = 2.0e5\namplitude = 400.0\nsteps = 0.0\n");
            }).find("layers[0].steps must be in (0, 100]"),
            std::string::npos);
}
