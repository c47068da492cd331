// The fractal noise kinds: fBm, billow, ridged and eroded fBm (layers.hpp; docs/math.md 10).
#include <algorithm>
#include <cmath>
#include <memory>
#include <sstream>
#include <string>
#include <vector>

#include "common.hpp"
#include "regolith/terrain/layer_kinds.hpp"
#include "regolith/terrain/layers.hpp"

namespace regolith::terrain {

const LayerKind& fbmKind();
const LayerKind& billowKind();
const LayerKind& ridgedKind();
const LayerKind& erodedKind();

namespace {
using namespace layer_detail;

class FbmNode final : public FractalNode<FbmNode, NoiseParams> {
 public:
  FbmNode(const LayerContext& ctx, const NoiseParams& p)
      : FractalNode(ctx, p, "fbm", kBandMargin.fbm) {}
  HeightSample eval(const glm::dvec3& x) const override {
    const NoiseSample n = fbmScalar(s_, x);
    return {p_.amplitudeMeters * n.value, p_.amplitudeMeters * n.grad};
  }
  void run(Soa& b, std::size_t n) const { b.fbm(s_, n); }
  double maxAbsHeight() const override { return p_.amplitudeMeters * kNoiseBound * gainSum(s_); }
  double maxGradient() const override {
    return p_.amplitudeMeters * gradBound(s_.basis) * slopeSum(s_);
  }
  std::string describe() const override { return "fbm " + noiseDesc(p_); }
  NodeSpec spec() const override {
    NodeSpec n;
    n.kind = NodeSpec::Kind::Fbm;
    n.layer = &fbmKind();
    n.fbm[0] = s_;
    n.amplitude = p_.amplitudeMeters;
    return n;
  }
};

class BillowNode final : public FractalNode<BillowNode, NoiseParams> {
 public:
  BillowNode(const LayerContext& ctx, const NoiseParams& p)
      : FractalNode(ctx, p, "billow", kBandMargin.billow) {
    // Every octave is 2 |N| - 1 of an independent noise: one mean, times gain^i.
    const std::vector<double> n = noiseValueSamples(s_.basis, s_.seed, kMeanSamples);
    double mu = 0;
    for (double v : n) mu += 2.0 * smoothAbs(v) - 1.0;
    mu /= static_cast<double>(n.size());
    double w = 1;
    for (int i = 0; i < s_.octaves; ++i, w *= s_.gain) octaveMean_.push_back(w * mu);
  }
  HeightSample eval(const glm::dvec3& x) const override {
    HeightSample h;
    forOctaves(s_, x, [&](int, double w, const NoiseSample& n) {
      h.value += w * (2.0 * smoothAbs(n.value) - 1.0);
      h.grad += (w * 2.0 * smoothAbsSlope(n.value)) * n.grad;
    });
    h.value *= p_.amplitudeMeters;
    h.grad *= p_.amplitudeMeters;
    return h;
  }
  void run(Soa& b, std::size_t n) const { b.billow(s_, n); }
  double maxAbsHeight() const override { return p_.amplitudeMeters * 1.2 * gainSum(s_); }
  double maxGradient() const override {
    return 2.0 * p_.amplitudeMeters * gradBound(s_.basis) * slopeSum(s_);
  }
  std::string describe() const override { return "billow " + noiseDesc(p_); }
  NodeSpec spec() const override {
    NodeSpec n;
    n.kind = NodeSpec::Kind::Billow;
    n.layer = &billowKind();
    n.fbm[0] = s_;
    n.amplitude = p_.amplitudeMeters;
    return n;
  }
};

class RidgedNode final : public FractalNode<RidgedNode, RidgedParams> {
 public:
  RidgedNode(const LayerContext& ctx, const RidgedParams& p)
      : FractalNode(ctx, p, "ridged", kBandMargin.ridged) {
    ridgedKind().param("offset_ridge").check("ridged", p.offset);
    ridgedKind().param("ridge_gain").check("ridged", p.ridgeGain);
    // Octave i's s_i = (offset - |N_i|)^2 w_i depends on the octaves before it through w_i: the
    // means come from running eval's recurrence on independent draws, sample j of octave i being
    // the noise sample (j a_i + i) mod count (a_i odd, so each octave sees every sample once).
    const std::vector<double> n = noiseValueSamples(s_.basis, s_.seed, kMeanSamples);
    const std::size_t count = n.size();
    std::vector<double> sum(static_cast<std::size_t>(s_.octaves), 0.0);
    for (std::size_t j = 0; j < count; ++j) {
      double weight = 1.0;
      for (int i = 0; i < s_.octaves; ++i) {
        const std::size_t a = 2 * static_cast<std::size_t>(i) * 40503u + 1;
        const double v = n[(j * a + static_cast<std::size_t>(i)) & (count - 1)];
        const double r = p_.offset - smoothAbs(v);
        const double si = r * r * weight;
        sum[static_cast<std::size_t>(i)] += si;
        weight = nextWeight(si * p_.ridgeGain);
      }
    }
    double w = 1;
    for (int i = 0; i < s_.octaves; ++i, w *= s_.gain)
      octaveMean_.push_back(w * sum[static_cast<std::size_t>(i)] / static_cast<double>(count));
  }
  HeightSample eval(const glm::dvec3& x) const override {
    double weight = 1.0;
    glm::dvec3 gweight{0.0};
    HeightSample h;
    forOctaves(s_, x, [&](int, double w, const NoiseSample& n) {
      const double a = p_.offset - smoothAbs(n.value);
      const glm::dvec3 ga = -smoothAbsSlope(n.value) * n.grad;
      const double s = a * a * weight;
      const glm::dvec3 gs = (2.0 * a * weight) * ga + (a * a) * gweight;
      h.value += w * s;
      h.grad += w * gs;
      // Next octave's weight: a C1 saturation wn (2 - wn) up to 1 instead of a hard clamp
      // (wn >= 0 always, since s >= 0 and ridgeGain >= 0).
      const double wn = s * p_.ridgeGain;
      weight = nextWeight(wn);
      gweight = wn >= 1.0 ? glm::dvec3(0.0) : (2.0 - 2.0 * wn) * p_.ridgeGain * gs;
    });
    h.value *= p_.noise.amplitudeMeters;
    h.grad *= p_.noise.amplitudeMeters;
    return h;
  }
  void run(Soa& b, std::size_t n) const { b.ridged(s_, p_.offset, p_.ridgeGain, n); }
  // The next octave's weight from wn = s_i ridgeGain: a C1 saturation wn (2 - wn) up to 1 (the
  // SIMD kernel and the GLSL twin write the same).
  static double nextWeight(double wn) { return wn >= 1.0 ? 1.0 : wn * (2.0 - wn); }
  double maxAbsHeight() const override {
    const double m = p_.offset + kNoiseBound;
    return p_.noise.amplitudeMeters * m * m * gainSum(s_);
  }
  double maxGradient() const override {
    // |grad s_i| <= 2 a |grad N_i| + a^2 |grad w_i|, |grad w_{i+1}| <= 2 ridgeGain |grad s_i|,
    // a <= offset + |N|.
    const double a = p_.offset + kNoiseBound;
    double gw = 0, sum = 0, k = s_.k0, w = 1;
    for (int i = 0; i < s_.octaves; ++i, k *= s_.lacunarity, w *= s_.gain) {
      const double gs = 2.0 * a * gradBound(s_.basis) * k + a * a * gw;
      sum += octaveWeight(s_, i, w) * gs;
      gw = 2.0 * p_.ridgeGain * gs;
    }
    return p_.noise.amplitudeMeters * sum;
  }
  std::string describe() const override {
    return "ridged " + noiseDesc(p_.noise) + " offset=" + fmt(p_.offset) +
           " ridge_gain=" + fmt(p_.ridgeGain);
  }
  NodeSpec spec() const override {
    NodeSpec n;
    n.kind = NodeSpec::Kind::Ridged;
    n.layer = &ridgedKind();
    n.fbm[0] = s_;
    n.amplitude = p_.noise.amplitudeMeters;
    n.offset = p_.offset;
    n.ridgeGain = p_.ridgeGain;
    return n;
  }
};

class ErodedNode final : public FractalNode<ErodedNode, ErodedParams> {
 public:
  ErodedNode(const LayerContext& ctx, const ErodedParams& p)
      : FractalNode(ctx, p, "eroded", kBandMargin.eroded) {
    erodedKind().param("erosion").check("eroded", p.erosion);
  }
  void run(Soa& b, std::size_t n) const { b.eroded(s_, p_.erosion, n); }
  HeightSample eval(const glm::dvec3& x) const override {
    // D accumulates the raw octave gradients (w.r.t. each octave's q); K = dD/dx.
    glm::dvec3 D{0.0};
    glm::dmat3 K{0.0};
    HeightSample h;
    double k = s_.k0, w = 1.0;
    for (int i = 0; i < s_.octaves; ++i) {
      const NoiseHessianSample n =
          noiseHess(s_.basis, octaveSeed(s_.seed, i), k * x + octaveOffset(s_.seed, i));
      D += n.grad;
      K += k * n.hess;  // symmetric, so K^T = K in the formula below
      const double den = 1.0 + p_.erosion * glm::dot(D, D);
      const double wi = octaveWeight(s_, i, w);
      h.value += wi * n.value / den;
      h.grad += wi * ((k / den) * n.grad - (2.0 * p_.erosion * n.value / (den * den)) * (K * D));
      k *= s_.lacunarity;
      w *= s_.gain;
    }
    h.value *= p_.noise.amplitudeMeters;
    h.grad *= p_.noise.amplitudeMeters;
    return h;
  }
  double maxAbsHeight() const override {
    return p_.noise.amplitudeMeters * kNoiseBound * gainSum(s_);
  }
  double maxGradient() const override {
    // Term 1 <= b_i k_i |g|; term 2 <= b_i |n| 2 e |K| |D| / den^2 <= b_i |n| sqrt(e) |K|
    // (since e |D| / (1 + e |D|^2)^2 <= sqrt(e) / 2), |K_i| <= sum_{j<=i} k_j |Hess|.
    double sum = 0, K = 0, k = s_.k0, w = 1;
    for (int i = 0; i < s_.octaves; ++i, k *= s_.lacunarity, w *= s_.gain) {
      K += k * hessBound(s_.basis);
      sum += octaveWeight(s_, i, w) *
             (k * gradBound(s_.basis) + kNoiseBound * std::sqrt(p_.erosion) * K);
    }
    return p_.noise.amplitudeMeters * sum;
  }
  std::string describe() const override {
    return "eroded " + noiseDesc(p_.noise) + " erosion=" + fmt(p_.erosion);
  }
  NodeSpec spec() const override {
    NodeSpec n;
    n.kind = NodeSpec::Kind::Eroded;
    n.layer = &erodedKind();
    n.fbm[0] = s_;
    n.amplitude = p_.noise.amplitudeMeters;
    n.erosion = p_.erosion;
    return n;
  }
};

}  // namespace

NodePtr makeFbm(const LayerContext& ctx, const NoiseParams& p) {
  return std::make_shared<FbmNode>(ctx, p);
}
NodePtr makeBillow(const LayerContext& ctx, const NoiseParams& p) {
  return std::make_shared<BillowNode>(ctx, p);
}
NodePtr makeRidged(const LayerContext& ctx, const RidgedParams& p) {
  return std::make_shared<RidgedNode>(ctx, p);
}
NodePtr makeEroded(const LayerContext& ctx, const ErodedParams& p) {
  return std::make_shared<ErodedNode>(ctx, p);
}

// ------------------------------------------------------------------ GLSL twins
namespace {
const auto& fl = GlslWriter::f;
const auto& lf = GlslWriter::d;

void fbmGlsl(const NodeSpec& sp, GlslWriter& w, std::ostream& os) {
  os << "  return " << w.fbmField(sp.fbm[0], sp.amplitude) << "(x);\n";
}

void billowGlsl(const NodeSpec& sp, GlslWriter&, std::ostream& os) {
  os << "  vec4 n, acc = vec4(0.0);\n";
  GlslWriter::octaves(os, sp.fbm[0], [&](int, const std::string& n, double w, double k) {
    os << "  acc += vec4(" << fl(w) << " * (2.0 * smoothAbs(" << n << ".x) - 1.0), " << fl(2.0 * w * k)
       << " * smoothAbsSlope(" << n << ".x) * " << n << ".yzw);\n";
  });
  os << "  return " << fl(sp.amplitude) << " * acc;\n";
}

void ridgedGlsl(const NodeSpec& sp, GlslWriter&, std::ostream& os) {
  os << "  vec4 n, acc = vec4(0.0);\n  float weight = 1.0; vec3 gw = vec3(0.0);\n";
  GlslWriter::octaves(os, sp.fbm[0], [&](int, const std::string& n, double w, double k) {
    os << "  { float a = " << fl(sp.offset) << " - smoothAbs(" << n << ".x);\n"
       << "    vec3 ga = -smoothAbsSlope(" << n << ".x) * " << fl(k) << " * " << n << ".yzw;\n"
       << "    float s = a * a * weight; vec3 gs = (2.0 * a * weight) * ga + (a * a) * gw;\n"
       << "    acc += " << fl(w) << " * vec4(s, gs);\n"
       << "    float wn = s * " << fl(sp.ridgeGain) << ";\n"
       << "    if (wn >= 1.0) { weight = 1.0; gw = vec3(0.0); }\n"
       << "    else { weight = wn * (2.0 - wn); gw = (2.0 - 2.0 * wn) * " << fl(sp.ridgeGain) << " * gs; } }\n";
  });
  os << "  return " << fl(sp.amplitude) << " * acc;\n";
}

// ErodedNode::eval: D sums the octaves' raw gradients, K = dD/dx.
void erodedGlsl(const NodeSpec& sp, GlslWriter&, std::ostream& os) {
  const FbmSpec& f = sp.fbm[0];
  if (f.basis != NoiseBasis::Perlin)
    throw Error("method \"reference\": eroded fBm on simplex noise has no GPU port yet (use a tile method)");
  // One loop over constant tables (not unrolled): the octave body with its Hessian is large, and
  // an unrolled copy per octave makes the driver's compile take minutes.
  std::ostringstream seeds, ks, offs, ws;
  double k = f.k0, w = 1.0;
  for (int i = 0; i < f.octaves; ++i) {
    const glm::dvec3 o = octaveOffset(f.seed, i);
    const char* sep = i ? ", " : "";
    seeds << sep << octaveSeed(f.seed, i) << "u";
    ks << sep << lf(k);
    offs << sep << "dvec3(" << lf(o.x) << ", " << lf(o.y) << ", " << lf(o.z) << ")";
    ws << sep << fl(octaveWeight(f, i, w));
    k *= f.lacunarity;
    w *= f.gain;
  }
  const std::string no = std::to_string(f.octaves);
  os << "  const uint seeds[" << no << "] = uint[" << no << "](" << seeds.str() << ");\n"
     << "  const double ks[" << no << "] = double[" << no << "](" << ks.str() << ");\n"
     << "  const dvec3 offs[" << no << "] = dvec3[" << no << "](" << offs.str() << ");\n"
     << "  const float ws[" << no << "] = float[" << no << "](" << ws.str() << ");\n"
     << "  vec3 D = vec3(0.0); mat3 K = mat3(0.0); mat3 H; vec4 acc = vec4(0.0);\n"
     << "  for (int i = 0; i < " << no << "; ++i) {\n"
     << "    vec4 n = perlinHess(seeds[i], ks[i] * x + offs[i], H);\n"
     << "    float k = float(ks[i]);\n"
     << "    D += n.yzw; K += k * H;\n"
     << "    float den = 1.0 + " << fl(sp.erosion) << " * dot(D, D);\n"
     << "    acc += ws[i] * vec4(n.x / den, (k / den) * n.yzw - (2.0 * " << fl(sp.erosion)
     << " * n.x / (den * den)) * (K * D));\n"
     << "  }\n";
  os << "  return " << fl(sp.amplitude) << " * acc;\n";
}
}  // namespace

// ------------------------------------------------------------------ descriptors
namespace {
using T = LayerParam::Type;
// The noise keys followed by a kind's own.
std::vector<LayerParam> withNoise(std::vector<LayerParam> own) {
  std::vector<LayerParam> v = noiseParams();
  v.insert(v.end(), own.begin(), own.end());
  return v;
}
}  // namespace

const LayerKind& fbmKind() {
  static const LayerKind k{"fbm", "Fractal Brownian motion: H = A sum_i gain^i N_i.", "",
                           withNoise({}), [](const LayerContext& ctx, const LayerValues& v) {
                             return makeFbm(ctx, noiseFromValues(v, "fbm"));
                           }, fbmGlsl};
  return k;
}

const LayerKind& billowKind() {
  static const LayerKind k{
      "billow", "Billowy fBm: H = A sum_i gain^i (2 |N_i| - 1), |.| the smooth absolute value.",
      "billow", withNoise({}), [](const LayerContext& ctx, const LayerValues& v) {
        return makeBillow(ctx, noiseFromValues(v, "billow"));
      }, billowGlsl};
  return k;
}

const LayerKind& ridgedKind() {
  static const LayerKind k{
      "ridged",
      "Musgrave's ridged multifractal: s_i = (offset - |N_i|)^2 w_i, w_{i+1} = sat(s_i "
      "ridge_gain), "
      "H = A sum_i gain^i s_i (>= 0).",
      "ridged multifractal",
      withNoise({{"offset_ridge", T::Number, 0, 2, true, false, 0, 1.0, {}, "", "the ridge offset"},
                 {"ridge_gain",
                  T::Number,
                  0,
                  8,
                  false,
                  false,
                  0,
                  2.0,
                  {},
                  "",
                  "feedback of each octave into the next one's weight"}}),
      [](const LayerContext& ctx, const LayerValues& v) {
        RidgedParams p;
        p.noise = noiseFromValues(v, "ridged");
        p.offset = v.number(ridgedKind().param("offset_ridge"), "ridged");
        p.ridgeGain = v.number(ridgedKind().param("ridge_gain"), "ridged");
        return makeRidged(ctx, p);
      }, ridgedGlsl};
  return k;
}

const LayerKind& erodedKind() {
  static const LayerKind k{
      "eroded",
      "Slope-damped fBm (Quilez form, docs/math.md 10): H = A sum_i gain^i N_i / (1 + erosion "
      "|D_i|^2), D_i "
      "the sum of the octave gradients so far; exact gradient through each octave's Hessian.",
      "eroded fBm (Hessians)",
      withNoise({{"erosion",
                  T::Number,
                  0,
                  100,
                  false,
                  false,
                  0,
                  1.0,
                  {},
                  "",
                  "how strongly slopes damp finer octaves"}}),
      [](const LayerContext& ctx, const LayerValues& v) {
        ErodedParams p;
        p.noise = noiseFromValues(v, "eroded");
        p.erosion = v.number(erodedKind().param("erosion"), "eroded");
        return makeEroded(ctx, p);
      }, erodedGlsl};
  return k;
}

}  // namespace regolith::terrain
