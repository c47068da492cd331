// Terraced fBm: the fBm value stepped into flat terraces joined by smooth risers.
//   H = A T(n(x)),  T(u) = (floor(s u) + S7(frac(s u))) / s,
// n the unit-amplitude fBm of the noise keys, s = steps per unit of n (so a riser is A / s metres
// high), S7 the septic smoothstep (layers.hpp). S7 has its first three derivatives zero at both
// ends, so T is C3 with T' = S7'(frac(s u)) in [0, 140/64]: terraces are flat, and the gradient is
// exact, grad H = A S7'(frac(s u)) grad n.
#include <cmath>
#include <memory>
#include <string>

#include "common.hpp"
#include "regolith/terrain/layer_kinds.hpp"
#include "regolith/terrain/layers.hpp"

namespace regolith::terrain {

const LayerKind& terraceKind();

namespace {
using namespace layer_detail;

struct TerraceParams {
  NoiseParams noise;
  double steps = 4.0;  // terraces per unit of the noise value
};

class TerraceNode final : public FractalNode<TerraceNode, TerraceParams> {
 public:
  // Band limit: the creased kinds' margin (a riser is steeper than the fBm under it); not measured
  // for this kind.
  TerraceNode(const LayerContext& ctx, const TerraceParams& p)
      : FractalNode(ctx, p, "terrace", kBandMargin.billow) {
    terraceKind().param("steps").check("terrace", p.steps);
  }
  HeightSample eval(const glm::dvec3& x) const override { return step(fbmScalar(s_, x)); }
  void evalPoints(const PointSet& p, HeightSample* out, BatchScratch& s) const override {
    Soa b(soaPoints(p, s), p.n, s);
    b.fbm(s_, p.n);
    for (std::size_t i = 0; i < p.n; ++i) out[i] = step({b.v[i], b.grad(i)});
  }
  double maxAbsHeight() const override {
    return amp() * (kNoiseBound * gainSum(s_) + 1.0 / p_.steps);
  }
  double maxGradient() const override {
    return amp() * (140.0 / 64.0) * gradBound(s_.basis) * slopeSum(s_);
  }
  std::string describe() const override { return describeNoise() + " steps=" + fmt(p_.steps); }
  NodeSpec spec() const override {
    NodeSpec n = noiseSpec(NodeSpec::Kind::Other);
    n.layer = &terraceKind();
    n.params = {p_.steps};
    return n;
  }

 private:
  HeightSample step(const NoiseSample& n) const {
    const double su = p_.steps * n.value, m = std::floor(su), t = su - m, om = 1.0 - t;
    const double dT = 140.0 * t * t * t * om * om * om;
    return {amp() * (m + smoothStep7(t)) / p_.steps, (amp() * dT) * n.grad};
  }
};

// The GLSL twin: the same steps on the fBm field.
void terraceGlsl(const NodeSpec& sp, GlslWriter& w, std::ostream& os) {
  const auto& fl = GlslWriter::f;
  const double steps = sp.params.at(0);
  os << "  vec4 n = " << w.fbmField(sp.fbm[0], 1.0) << "(x);\n"
     << "  float su = " << fl(steps) << " * n.x, m = floor(su), t = su - m, om = 1.0 - t;\n"
     << "  float dT = 140.0 * t * t * t * om * om * om;\n"
     << "  return vec4(" << fl(sp.amplitude) << " * (m + smoothStep7(t)) / " << fl(steps) << ", "
     << fl(sp.amplitude) << " * dT * n.yzw);\n";
}

}  // namespace

const LayerKind& terraceKind() {
  static const LayerKind k{"terrace",
                           "Terraced fBm: H = A T(n), n the unit-amplitude fBm, T(u) = (floor(s u) "
                           "+ S7(frac(s u))) / s with s = "
                           "steps: flat terraces joined by C3 risers A / s metres high.",
                           "terraced fBm",
                           [] {
                             std::vector<LayerParam> v = noiseParams();
                             v.push_back({"steps",
                                          LayerParam::Type::Number,
                                          0,
                                          100,
                                          true,
                                          false,
                                          0,
                                          4.0,
                                          {},
                                          "",
                                          "terraces per unit of the noise value"});
                             return v;
                           }(),
                           [](const LayerContext& ctx, const LayerValues& v) -> NodePtr {
                             TerraceParams p;
                             p.noise = noiseFromValues(v, "terrace");
                             p.steps = v.number(terraceKind().param("steps"), "terrace");
                             return std::make_shared<TerraceNode>(ctx, p);
                           }, terraceGlsl};
  return k;
}

}  // namespace regolith::terrain
