#pragma once
// Private helpers shared by the layer kinds (terrain/src/layers/*.cpp): noise bounds, the smooth
// absolute value and septic step, band-limit cuts, noise validation and the SoA batch for the
// SIMD kernels, the means of what band limiting leaves out. See layers.hpp for the contracts and
// docs/math.md sections 8, 10, 11, 12.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>
#include <type_traits>
#include <vector>

#include "regolith/terrain/error.hpp"
#include "regolith/terrain/fbm.hpp"
#include "regolith/terrain/layer_kinds.hpp"
#include "regolith/terrain/layers.hpp"
#include "regolith/terrain/noise_simd.hpp"
#include "graph_simd.hpp"

namespace regolith::terrain::layer_detail {

// Noise range bound used for maxAbsHeight (|N| <= 1.1 for both bases; measured max of Perlin
// with this gradient set is below 1.0, simplex with kSimplexScale below 1.0; see test_noise).
constexpr double kNoiseBound = 1.1;
// |grad N| and Frobenius |Hessian N| bounds per lattice unit: measured maxima over 3e6 random
// points (Perlin 3.15 and 15.1, simplex 6.34 and 50.0) plus 10 %.
constexpr double kGradBound[2] = {3.5, 7.0};
constexpr double kHessBound[2] = {17.0, 55.0};
inline double gradBound(NoiseBasis b) {
  return kGradBound[static_cast<int>(b)];
}
inline double hessBound(NoiseBasis b) {
  return kHessBound[static_cast<int>(b)];
}

// Smooth absolute value sqrt(n^2 + eps^2) - eps and its derivative. Ridged and billow layers use
// it instead of |n| so the height is differentiable everywhere: a Hermite tile stores derivatives,
// and a kinked function has none on its crest lines. eps = 0.01 of the noise range rounds a
// crest over about 1 % of a cell, below a texel at any N <= 100 per cell.
constexpr double kCrestEps = 0.01;
inline double smoothAbs(double n) {
  return std::sqrt(n * n + kCrestEps * kCrestEps) - kCrestEps;
}
inline double smoothAbsSlope(double n) {
  return n / std::sqrt(n * n + kCrestEps * kCrestEps);
}

// The septic smoothstep S7(t) = 35 t^4 - 84 t^5 + 70 t^6 - 20 t^7 on [0, 1]: 0 to 1 with its first
// three derivatives zero at both ends (C3), S7'(t) = 140 t^3 (1 - t)^3. Masks and crater profiles
// use it so the height graph stays C3 (smoothstep's u^2 (3 - 2u) is only C1).
inline double smoothStep7(double t) {
  const double t2 = t * t;
  return t2 * t2 * (35.0 + t * (-84.0 + t * (70.0 - 20.0 * t)));
}

// The band-limit margin of a noise layer kind for its basis.
inline double marginFor(const FbmSpec& s, double base) {
  return s.basis == NoiseBasis::Simplex ? base * kBandMargin.simplexFactor : base;
}
inline OctaveCut cutSpec(const FbmSpec& s, double texel, double base) {
  return cutOctaves(s.k0, s.lacunarity, s.octaves, texel, marginFor(s, base));
}
inline bool unchanged(const FbmSpec& s, const OctaveCut& c) {
  return c.octaves >= s.octaves && c.fade >= 1.0;
}
inline bool isZero(const NodePtr& n) {
  const NodeSpec sp = n->spec();
  return sp.kind == NodeSpec::Kind::Constant && sp.constant == 0.0;
}

inline std::string fmt(double v) {
  char b[64];
  std::snprintf(b, sizeof b, "%.6g", v);
  return b;
}

inline FbmSpec validateNoise(const LayerContext& ctx, const NoiseParams& p, const char* layer) {
  requireAbove("radius", ctx.radiusMeters, 0.0);
  // The ranges of the noise keys' table (layer_kinds.hpp), the same the world reader applies.
  const std::vector<LayerParam>& t = noiseParams();
  t[1].check(layer, p.octaves);
  t[2].check(layer, p.wavelengthMeters);
  t[3].check(layer, p.lacunarity);
  t[4].check(layer, p.gain);
  t[5].check(layer, p.amplitudeMeters);
  const std::string pre = std::string(layer) + ".";
  FbmSpec s;
  s.basis = p.basis;
  s.octaves = p.octaves;
  s.k0 = ctx.radiusMeters / p.wavelengthMeters;
  s.lacunarity = p.lacunarity;
  s.gain = p.gain;
  s.seed = p.seed;
  // Points up to |x| = 2 (warped or off-surface) at the finest octave must stay within the
  // lattice range that double resolves to 1e-6 cells.
  const double finest = s.k0 * std::pow(p.lacunarity, p.octaves - 1);
  if (!(2.0 * finest + 64.0 <= kMaxLatticeCoordinate))
    throw Error(pre + "octaves: the finest octave (wavelength " +
                fmt(p.wavelengthMeters / std::pow(p.lacunarity, p.octaves - 1)) + " m on radius " +
                fmt(ctx.radiusMeters) + " m) needs lattice coordinates up to " + fmt(2.0 * finest) +
                ", beyond the supported " + fmt(kMaxLatticeCoordinate) +
                "; use fewer octaves or a longer wavelength");
  return s;
}

// sum_i gain^i k_i: scales |grad N| into the fBm gradient bound.
inline double slopeSum(const FbmSpec& s) {
  double sum = 0, w = 1, k = s.k0;
  for (int i = 0; i < s.octaves; ++i, w *= s.gain, k *= s.lacunarity)
    sum += octaveWeight(s, i, w) * k;
  return sum;
}

inline double gainSum(const FbmSpec& s) {
  double sum = 0, w = 1;
  for (int i = 0; i < s.octaves; ++i, w *= s.gain) sum += octaveWeight(s, i, w);
  return sum;
}

inline std::string noiseDesc(const NoiseParams& p) {
  return std::string(toString(p.basis)) + " octaves=" + std::to_string(p.octaves) +
         " wavelength=" + fmt(p.wavelengthMeters) + "m lacunarity=" + fmt(p.lacunarity) +
         " gain=" + fmt(p.gain) + " amplitude=" + fmt(p.amplitudeMeters) +
         "m seed=" + std::to_string(p.seed);
}

// A batch of points in SoA form for the SIMD kernels: the point set's coordinates (converted
// once per set, HeightNode::soaPoints) and the kernel's float results, in the batch's scratch.
struct Soa {
  const double *x, *y, *z;
  float *v, *gx, *gy, *gz;
  Soa(const double* xyz, std::size_t n, BatchScratch& s)
      : x(xyz),
        y(xyz + n),
        z(xyz + 2 * n),
        v(s.take<float>(n)),
        gx(s.take<float>(n)),
        gy(s.take<float>(n)),
        gz(s.take<float>(n)) {}
  void fbm(const FbmSpec& s, std::size_t n) { simd::fbmBatch(s, x, y, z, n, v, gx, gy, gz); }
  void eroded(const FbmSpec& s, double erosion, std::size_t n) {
    simd::erodedBatch(s, erosion, x, y, z, n, v, gx, gy, gz);
  }
  void billow(const FbmSpec& s, std::size_t n) { simd::billowBatch(s, kCrestEps, x, y, z, n, v, gx, gy, gz); }
  void ridged(const FbmSpec& s, double offset, double ridgeGain, std::size_t n) {
    simd::ridgedBatch(s, kCrestEps, offset, ridgeGain, x, y, z, n, v, gx, gy, gz);
  }
  glm::dvec3 grad(std::size_t i) const { return {gx[i], gy[i], gz[i]}; }
  // out = a (value, gradient), in SIMD lanes (graph_simd.hpp: the scalar operations, the bits of
  // out[i] = {a * v[i], a * grad(i)}).
  void scaled(double a, std::size_t n, HeightSample* out) const {
    simd::scaledSamples(v, gx, gy, gz, n, a, simd::ScaleMode::Set, out);
  }
  // acc += a (value, gradient), or acc = +0 + a (value, gradient) when `first`: what a sum does
  // with scaled()'s result, without that result's array.
  void addScaled(double a, std::size_t n, HeightSample* acc, bool first) const {
    simd::scaledSamples(v, gx, gy, gz, n, a, first ? simd::ScaleMode::FirstOfSum : simd::ScaleMode::Add,
                        acc);
  }
};

// Iterates the octaves of a spec in double: calls f(i, weight, k, NoiseSample wrt x).
template <class F>
inline void forOctaves(const FbmSpec& s, const glm::dvec3& x, F&& f) {
  double k = s.k0, w = 1.0;
  for (int i = 0; i < s.octaves; ++i) {
    NoiseSample n = noiseGrad(s.basis, octaveSeed(s.seed, i), k * x + octaveOffset(s.seed, i));
    n.grad *= k;
    f(i, octaveWeight(s, i, w), n);
    k *= s.lacunarity;
    w *= s.gain;
  }
}

// The mean of what band limiting leaves out (docs/math.md 12). A tile that drops an octave keeps
// that octave's expected value, so the tile function is the low-pass of the full one: with the
// constant, the truncation error has mean 0 and its mean square is the smallest any constant
// gives. A kind whose octaves have mean 0 (fBm: the gradient set sums to 0; eroded fBm and
// terrace, taken as 0) keeps none.
//
// Noise values of basis b at `count` pseudo-random points in lattice coordinates (a splitmix64
// sequence from `seed`, in [0, 2^16)^3, not at integer points, where Perlin noise is 0: many
// cells, so the values are independent draws of the noise's value distribution). The same every
// run and on every machine.
inline std::vector<double> noiseValueSamples(NoiseBasis b, std::uint32_t seed, int count) {
  std::uint64_t z = 0x9E3779B97F4A7C15ull * (std::uint64_t(seed) + 1);
  auto next = [&z] {
    std::uint64_t r = (z += 0x9E3779B97F4A7C15ull);
    r = (r ^ (r >> 30)) * 0xBF58476D1CE4E5B9ull;
    r = (r ^ (r >> 27)) * 0x94D049BB133111EBull;
    r ^= r >> 31;
    return double(r >> 11) * (65536.0 / 9007199254740992.0);  // [0, 2^16)
  };
  std::vector<double> v(static_cast<std::size_t>(count));
  for (double& n : v) {
    const glm::dvec3 q{next(), next(), next()};
    n = noiseGrad(b, seed, q).value;
  }
  return v;
}
// Samples per estimate: the standard error of a mean is below 1 % of the noise's own spread.
constexpr int kMeanSamples = 1 << 14;

// The mean of a spec's content from its octaves' means m[i] (weights gain^i included, unit
// amplitude): the kept octaves, the last one times its fade.
inline double contentMean(const std::vector<double>& m, int octaves, double fade) {
  double sum = 0;
  for (int i = 0; i < octaves && i < static_cast<int>(m.size()); ++i)
    sum += (i == octaves - 1 ? fade : 1.0) * m[static_cast<std::size_t>(i)];
  return sum;
}
// A constant node for a computed value (compose.cpp): finite, without the world key's range.
NodePtr makeComputedConstant(double h);
// `kept` (null: nothing kept) plus the constant `mean` of what was left out.
inline NodePtr withMean(NodePtr kept, double mean) {
  if (mean == 0.0) return kept ? kept : makeConstant(0.0);
  if (!kept) return makeComputedConstant(mean);
  return makeSum({std::move(kept), makeComputedConstant(mean)});
}

// What the fractal kinds share (fbm, billow, ridged, eroded, terrace): their parameters P
// (NoiseParams, or a struct holding one as .noise), the validated octave spec, the amplitude, and
// the band limit (octaves whose cells span fewer than the kind's margin in texels are left out, the
// last kept one faded in). A kind whose batch result is its kernel's times the amplitude has a
// run(Soa&, n) that fills the kernel's arrays; its evalPoints and addPoints come from here.
template <class Derived, class P>
class FractalNode : public HeightNode {
 public:
  FractalNode(const LayerContext& ctx, const P& p, const char* kind, double margin)
      : p_(p), s_(validateNoise(ctx, noise(p_), kind)), kind_(kind), margin_(margin) {}
  void evalPoints(const PointSet& p, HeightSample* out, BatchScratch& s) const override {
    if constexpr (kScaledKernel) {
      Soa b(soaPoints(p, s), p.n, s);
      static_cast<const Derived&>(*this).run(b, p.n);
      b.scaled(amp(), p.n, out);
    } else {
      HeightNode::evalPoints(p, out, s);  // a kind without run() defines its own
    }
  }
  bool addPoints(const PointSet& p, HeightSample* acc, bool first, BatchScratch& s) const override {
    if constexpr (kScaledKernel) {
      Soa b(soaPoints(p, s), p.n, s);
      static_cast<const Derived&>(*this).run(b, p.n);
      b.addScaled(amp(), p.n, acc, first);
      return true;
    } else {
      return false;
    }
  }
  NodePtr withoutDetailBelow(double texel, BandLimitMemo&) const override {
    const OctaveCut cut = cutSpec(s_, texel, margin_);
    if (unchanged(s_, cut)) return nullptr;
    const double left =
        amp() * (contentMean(octaveMean_, s_.octaves, s_.fade) - contentMean(octaveMean_, cut.octaves, cut.fade));
    if (cut.octaves == 0) return withMean(nullptr, left);
    auto c = std::make_shared<Derived>(static_cast<const Derived&>(*this));
    noise(c->p_).octaves = cut.octaves;
    c->s_.octaves = cut.octaves;
    c->s_.fade = cut.fade;
    return withMean(std::move(c), left);
  }

 protected:
  // The noise parameters inside P (P itself, or its .noise).
  template <class Q>
  static auto& noise(Q& q) {
    if constexpr (std::is_same_v<std::remove_const_t<Q>, NoiseParams>) {
      return q;
    } else {
      return q.noise;
    }
  }
  double amp() const { return noise(p_).amplitudeMeters; }
  std::string describeNoise() const { return std::string(kind_) + " " + noiseDesc(noise(p_)); }
  NodeSpec noiseSpec(NodeSpec::Kind k) const {
    NodeSpec n;
    n.kind = k;
    n.fbm[0] = s_;
    n.amplitude = amp();
    return n;
  }
  static constexpr bool kScaledKernel = requires(const Derived& d, Soa& b) { d.run(b, std::size_t{0}); };
  P p_;
  FbmSpec s_;
  const char* kind_;
  double margin_;
  // Octave i's mean at unit amplitude, its weight gain^i included; set by a kind whose octaves'
  // mean is not 0 (empty: every octave's is 0).
  std::vector<double> octaveMean_;
};

}  // namespace regolith::terrain::layer_detail
