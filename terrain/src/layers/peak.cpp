// A peak: one smooth mountain (or, with a negative height, a pit) of known shape at a given
// latitude and longitude, for volcanoes and isolated massifs, and for tests that need a feature
// whose shadows and slopes are known in closed form.
//   H = h (1 - q^2)^4 for q < 1, 0 beyond;  q = R |x - c| / rho,
// c the unit direction of (lat, lon) on the sphere (geocentric), x the unit point, R the
// reference radius, rho the base radius (measured as a chord, which differs from the arc by
// rho^3 / (24 R^2)). (1 - q^2)^4 has its first three derivatives zero at q = 1, so the peak joins
// the ground C3, as the crater profiles do; its gradient is exact:
//   grad H = -8 h (R / rho)^2 (1 - q^2)^3 (x - c).
#include <cmath>
#include <memory>
#include <numbers>
#include <string>

#include "common.hpp"
#include "regolith/terrain/layer_kinds.hpp"
#include "regolith/terrain/layers.hpp"

namespace regolith::terrain {

const LayerKind& peakKind();

namespace {
using namespace layer_detail;

struct PeakParams {
  double lat = 0, lon = 0, height = 1000, radius = 5000;
};

class PeakNode final : public HeightNode {
 public:
  PeakNode(const LayerContext& ctx, const PeakParams& p) : p_(p), R_(ctx.radiusMeters) {
    const LayerKind& k = peakKind();
    k.param("lat").check("peak", p.lat);
    k.param("lon").check("peak", p.lon);
    k.param("height").check("peak", p.height);
    k.param("radius").check("peak", p.radius, ctx.radiusMeters);
    const double d = std::numbers::pi / 180.0;
    c_ = {std::cos(p.lat * d) * std::cos(p.lon * d), std::cos(p.lat * d) * std::sin(p.lon * d), std::sin(p.lat * d)};
    s_ = R_ / p.radius;
  }
  HeightSample eval(const glm::dvec3& x) const override {
    const glm::dvec3 e = x - c_;
    const double q2 = s_ * s_ * glm::dot(e, e);
    if (q2 >= 1.0) return {};
    const double u = 1.0 - q2, u3 = u * u * u;
    return {p_.height * u3 * u, (-8.0 * p_.height * s_ * s_ * u3) * e};
  }
  double maxAbsHeight() const override { return std::abs(p_.height); }
  // max over q of 8 |h| (R / rho) q (1 - q^2)^3 at q = 1 / sqrt(7).
  double maxGradient() const override {
    const double q = 1.0 / std::sqrt(7.0), u = 1.0 - q * q;
    return 8.0 * std::abs(p_.height) * s_ * q * u * u * u;
  }
  std::string describe() const override {
    return "peak lat=" + fmt(p_.lat) + " lon=" + fmt(p_.lon) + " height=" + fmt(p_.height) + "m radius=" +
           fmt(p_.radius) + "m";
  }
  NodeSpec spec() const override {
    NodeSpec n;
    n.kind = NodeSpec::Kind::Other;
    n.layer = &peakKind();
    n.params = {c_.x, c_.y, c_.z, p_.height, s_};
    return n;
  }
  // Band limit: the default (kept at every level). One feature costs nothing to keep, and a
  // coarse tile holds what its texels can of it.

 private:
  PeakParams p_;
  double R_;
  glm::dvec3 c_{0, 0, 1};
  double s_ = 1;
};

// The GLSL twin: the same profile, in double for the difference x - c.
void peakGlsl(const NodeSpec& sp, GlslWriter&, std::ostream& os) {
  const auto& fl = GlslWriter::f;
  os << "  dvec3 e = x - dvec3(" << GlslWriter::d(sp.params.at(0)) << ", " << GlslWriter::d(sp.params.at(1)) << ", "
     << GlslWriter::d(sp.params.at(2)) << ");\n"
     << "  float s = " << fl(sp.params.at(4)) << ";\n"
     << "  float q2 = float(dot(e, e)) * s * s;\n"
     << "  if (q2 >= 1.0) return vec4(0.0);\n"
     << "  float u = 1.0 - q2, u3 = u * u * u;\n"
     << "  return vec4(" << fl(sp.params.at(3)) << " * u3 * u, (-8.0 * " << fl(sp.params.at(3)) << " * s * s * u3) * vec3(e));\n";
}

}  // namespace

const LayerKind& peakKind() {
  static const LayerKind k{
      "peak",
      "One peak: H = h (1 - q^2)^4 for q = R |x - c| / rho < 1 (c at lat, lon; rho the base radius), 0 "
      "beyond: a C3 mountain (or, with h < 0, a pit) of closed-form shape.",
      "single peak",
      {{"lat", LayerParam::Type::Number, -90, 90, false, false, 0, 0.0, {}, " deg", "latitude of the summit (geocentric)"},
       {"lon", LayerParam::Type::Number, -540, 540, false, false, 0, 0.0, {}, " deg", "longitude of the summit"},
       {"height", LayerParam::Type::Number, -1e5, 1e5, false, false, 0, std::nullopt, {}, " m",
        "height of the summit above the ground around it"},
       {"radius", LayerParam::Type::Number, 0, 0, true, false, 0.5, std::nullopt, {}, " m",
        "base radius (at most half the body radius)"}},
      [](const LayerContext& ctx, const LayerValues& v) -> NodePtr {
        PeakParams p;
        const LayerKind& kk = peakKind();
        p.lat = v.number(kk.param("lat"), "peak");
        p.lon = v.number(kk.param("lon"), "peak");
        p.height = v.number(kk.param("height"), "peak");
        p.radius = v.number(kk.param("radius"), "peak");
        return std::make_shared<PeakNode>(ctx, p);
      },
      peakGlsl};
  return k;
}

}  // namespace regolith::terrain
