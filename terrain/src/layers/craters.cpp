// Crater fields (layers.hpp; docs/math.md 8).
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <memory>
#include <numbers>
#include <string>
#include <vector>

#include "common.hpp"
#include "regolith/terrain/layer_kinds.hpp"
#include "regolith/terrain/layers.hpp"

namespace regolith::terrain {

const LayerKind& cratersKind();

namespace {
using namespace layer_detail;

class CraterNode final : public HeightNode {
 public:
  CraterNode(const LayerContext& ctx, const CraterParams& p) : p_(p), R_(ctx.radiusMeters) {
    requireAbove("radius", ctx.radiusMeters, 0.0);
    // The ranges of the kind's table (below); max_radius's upper end is half the radius.
    const LayerKind& k = cratersKind();
    k.param("max_radius").check("craters", p.maxRadiusMeters);
    if (p.maxRadiusMeters > 0.5 * ctx.radiusMeters)
      throw Error("craters.max_radius must be at most half the body radius (" +
                  fmt(0.5 * ctx.radiusMeters) + " m), got " + fmt(p.maxRadiusMeters));
    k.param("classes").check("craters", p.classes);
    k.param("density").check("craters", p.density);
    k.param("power_law_slope").check("craters", p.powerLawSlope);
    k.param("depth_ratio").check("craters", p.depthRatio);
    k.param("rim_ratio").check("craters", p.rimRatio);
    k.param("ejecta_reach").check("craters", p.ejectaReach);
    const double finest =
        R_ / (2.0 * p.ejectaReach * p.maxRadiusMeters / std::pow(2.0, p.classes - 1));
    if (!(2.0 * finest + 64.0 <= kMaxLatticeCoordinate))
      throw Error("craters.classes: the smallest craters are too small for this radius");
    for (int j = 0; j < p_.classes; ++j) classMean_.push_back(classMean(j));
  }

  HeightSample eval(const glm::dvec3& x) const override {
    HeightSample h;
    for (int j = 0; j + 1 < p_.classes; ++j) addClass(j, x, h);
    HeightSample last;
    addClass(p_.classes - 1, x, last);
    h.value += fade_ * last.value;
    h.grad += fade_ * last.grad;
    return h;
  }
  // Weight of class j (band limiting fades the last one in).
  double classWeight(int j) const { return j == p_.classes - 1 ? fade_ : 1.0; }
  double maxAbsHeight() const override {
    // At most 8 craters of a class reach any point (see addClass); each contributes a value in
    // [-depth, rim], so |H| <= 8 max(depth, rim) per class.
    double sum = 0;
    for (int j = 0; j < p_.classes; ++j)
      sum += classWeight(j) * 8.0 * std::max(p_.depthRatio, p_.rimRatio) * 2.0 *
             p_.maxRadiusMeters / std::pow(2.0, j);
    return sum;
  }
  double maxGradient() const override {
    // Per crater, in p-space: bowl 8 (Hr + D) (1 - q^2)^3 q / rho <= 1.91 (Hr + D) / rho (max at
    // q = 1/sqrt 7); ejecta Hr max|S7'| / ((q_e - 1) rho) with max|S7'| = 140/64 at t = 1/2.
    // rho >= k rmin / (pi/2)
    // (chord of an arc <= pi R). Times k for d/dx, times 8 overlapping craters per class.
    double sum = 0;
    for (int j = 0; j < p_.classes; ++j) {
      const double rmax = p_.maxRadiusMeters / std::ldexp(1.0, j), rmin = 0.5 * rmax;
      const double k = R_ / (2.0 * p_.ejectaReach * rmax);
      const double rho = k * (rmin / R_) * (2.0 / 3.14159265358979);
      const double D = p_.depthRatio * 2.0 * rmax, Hr = p_.rimRatio * 2.0 * rmax;
      const double per = std::max(1.91 * (Hr + D), Hr * (140.0 / 64.0) / (p_.ejectaReach - 1.0));
      sum += classWeight(j) * 8.0 * k * per / rho;
    }
    return sum;
  }
  std::string describe() const override {
    return "craters max_radius=" + fmt(p_.maxRadiusMeters) +
           "m classes=" + std::to_string(p_.classes) + " density=" + fmt(p_.density) +
           " slope=" + fmt(p_.powerLawSlope) + " depth_ratio=" + fmt(p_.depthRatio) +
           " rim_ratio=" + fmt(p_.rimRatio) + " ejecta_reach=" + fmt(p_.ejectaReach) +
           " seed=" + std::to_string(p_.seed);
  }
  NodeSpec spec() const override {
    NodeSpec n;
    n.kind = NodeSpec::Kind::Craters;
    n.layer = &cratersKind();
    n.craters = p_;
    n.radius = R_;
    n.lastClassFade = fade_;
    return n;
  }

  NodePtr withoutDetailBelow(double texel, BandLimitMemo&) const override {
    // Class j has rim radius maxRadius / 2^j: its diameter in x units is the "cell" of the cut.
    const OctaveCut cut =
        cutOctaves(R_ / (2.0 * p_.maxRadiusMeters), 2.0, p_.classes, texel, kBandMargin.craters);
    if (cut.octaves >= p_.classes && cut.fade >= 1.0) return nullptr;
    // What is left out keeps its mean (common.hpp withMean; docs/math.md 12).
    const double left =
        contentMean(classMean_, p_.classes, fade_) - contentMean(classMean_, cut.octaves, cut.fade);
    if (cut.octaves == 0) return withMean(nullptr, left);
    auto c = std::make_shared<CraterNode>(*this);
    c->p_.classes = cut.octaves;
    c->fade_ = cut.fade;
    return withMean(std::move(c), left);
  }

  // The mean height class j adds (docs/math.md 12). A cell holds a crater with probability
  // `density`, its centre uniform in the cell, so at any point the expected sum over craters is
  // density * integral over R^3 of h(|v| / rho) dv = density * 4 pi rho^3 2 r G, where
  // G = integral_0^qe g(q) q^2 dq of the profile in units of the diameter 2 r (g = rim - (rim +
  // depth) (1 - q^2)^4 in the bowl, rim (1 - S7(t)) on the ejecta), averaged over the radius law.
  double classMean(int j) const {
    const ClassConsts c = classConsts(j);
    const double qe = p_.ejectaReach, rim = p_.rimRatio, depth = p_.depthRatio;
    // Composite Simpson on [a, b] with n (even) intervals.
    auto simpson = [](auto f, double a, double b, int n) {
      const double h = (b - a) / n;
      double s = f(a) + f(b);
      for (int i = 1; i < n; ++i) s += (i % 2 ? 4.0 : 2.0) * f(a + i * h);
      return s * h / 3.0;
    };
    // integral_0^1 (1 - q^2)^4 q^2 dq = 1/3 - 4/5 + 6/7 - 4/9 + 1/11 = 128/3465.
    const double bowl = rim / 3.0 - (rim + depth) * (128.0 / 3465.0);
    const double ejecta =
        rim * simpson([&](double q) { return (1.0 - smoothStep7((q - 1.0) / (qe - 1.0))) * q * q; }, 1.0, qe, 256);
    const double G = bowl + ejecta;
    // E over u in [0, 1) of 2 r rho^3, r = rmin (1 - u (1 - lo))^(-1/b) (craterAt's inverse CDF).
    const double e = simpson(
        [&](double u) {
          const double r = c.rmin * std::pow(1.0 - u * (1.0 - c.lo), -1.0 / p_.powerLawSlope);
          const double rho = c.k * 2.0 * std::sin(r / (2.0 * R_));
          return 2.0 * r * rho * rho * rho;
        },
        0.0, 1.0, 256);
    return p_.density * 4.0 * std::numbers::pi * G * e;
  }

 private:
  static double unit(std::uint32_t h) { return (h >> 8) * (1.0 / 16777216.0); }

  // Class j: rim radii in [rmax/2, rmax], rmax = maxRadius / 2^j; lattice cell = 2 reach rmax,
  // so every crater's ejecta (chord q_e rho <= 1/2 cell) reaches only points within half a cell
  // of its centre: the 2x2x2 block of cells nearest x holds every crater that can reach x, and
  // at most 8 craters of a class overlap anywhere.
  // What class j's cells share: the radius range, the lattice scale and the seed.
  struct ClassConsts {
    double rmin, k, lo;
    std::uint32_t seed;
  };
  ClassConsts classConsts(int j) const {
    const double rmax = p_.maxRadiusMeters / std::ldexp(1.0, j);
    return {0.5 * rmax, R_ / (2.0 * p_.ejectaReach * rmax),  // lattice units per unit x
            std::pow(0.5, p_.powerLawSlope),                  // (rmin / rmax)^b
            octaveSeed(p_.seed ^ 0xC3A7E125u, j)};
  }
  // The crater of one lattice cell, if it has one: its centre pc (lattice units), rim radius r
  // (metres) and rho (the rim radius as a chord, lattice units). A function of the cell alone, so
  // a batch computes it once per cell (evalPoints) and gets what eval gets bit for bit.
  struct Crater {
    glm::dvec3 pc;
    double r, rho;
    bool present;
  };
  Crater craterAt(const ClassConsts& c, std::int64_t cx, std::int64_t cy, std::int64_t cz) const {
    const std::uint32_t h0 = latticeHash(c.seed, cx, cy, cz);
    if (unit(h0) >= p_.density) return {glm::dvec3(0.0), 0.0, 0.0, false};
    const std::uint32_t h1 = latticeHash(h0, cx, cy, cz), h2 = latticeHash(h1, cx, cy, cz),
                        h3 = latticeHash(h2, cx, cy, cz), h4 = latticeHash(h3, cx, cy, cz);
    const glm::dvec3 pc{double(cx) + unit(h1), double(cy) + unit(h2), double(cz) + unit(h3)};
    // Power law N(>r) ~ r^-b truncated to [rmin, rmax], by inverse CDF.
    const double u = unit(h4);
    const double r = c.rmin * std::pow(1.0 - u * (1.0 - c.lo), -1.0 / p_.powerLawSlope);
    const double rho = c.k * 2.0 * std::sin(r / (2.0 * R_));  // rim radius as a chord
    return {pc, r, rho, true};
  }
  // First cell of the 2x2x2 block covering [p - 1/2, p + 1/2] on each axis.
  static void firstCell(const glm::dvec3& p, std::int64_t c0[3]) {
    c0[0] = static_cast<std::int64_t>(std::floor(p.x - 0.5));
    c0[1] = static_cast<std::int64_t>(std::floor(p.y - 0.5));
    c0[2] = static_cast<std::int64_t>(std::floor(p.z - 0.5));
  }
  // One crater's height and gradient at lattice point p, added to h.
  void addCrater(const Crater& cr, const ClassConsts& c, const glm::dvec3& p, HeightSample& h) const {
    const double k = c.k, qe = p_.ejectaReach, rho = cr.rho, r = cr.r;
    const glm::dvec3 d = p - cr.pc;
    const double q2 = glm::dot(d, d) / (rho * rho);
    if (q2 >= qe * qe) return;
    const double D = p_.depthRatio * 2.0 * r, Hr = p_.rimRatio * 2.0 * r;
    // C3 profile: the bowl Hr - (Hr + D) (1 - q^2)^4 and the ejecta Hr (1 - S7(t)) both
    // have their first three derivatives zero at the rim (q = 1), and the ejecta at its
    // outer edge, so the height has continuous derivatives up to the third everywhere
    // (what a Hermite tile's order of convergence needs).
    if (q2 <= 1.0) {
      const double a = 1.0 - q2, a2 = a * a;
      h.value += Hr - (Hr + D) * a2 * a2;
      h.grad += (k * 8.0 * (Hr + D) * a2 * a / (rho * rho)) * d;
    } else {
      const double q = std::sqrt(q2);
      const double t = (q - 1.0) / (qe - 1.0);
      const double om = 1.0 - t;
      h.value += Hr * (1.0 - smoothStep7(t));
      const double dE = -140.0 * t * t * t * om * om * om;
      h.grad += (k * Hr * dE / ((qe - 1.0) * rho * rho * q)) * d;
    }
  }

  // Class j: rim radii in [rmax/2, rmax], rmax = maxRadius / 2^j; lattice cell = 2 reach rmax,
  // so every crater's ejecta (chord q_e rho <= 1/2 cell) reaches only points within half a cell
  // of its centre: the 2x2x2 block of cells nearest x holds every crater that can reach x, and
  // at most 8 craters of a class overlap anywhere.
  void addClass(int j, const glm::dvec3& x, HeightSample& h) const {
    const ClassConsts c = classConsts(j);
    const glm::dvec3 p = c.k * x;
    std::int64_t c0[3];
    firstCell(p, c0);
    for (int dz = 0; dz <= 1; ++dz)
      for (int dy = 0; dy <= 1; ++dy)
        for (int dx = 0; dx <= 1; ++dx) {
          const Crater cr = craterAt(c, c0[0] + dx, c0[1] + dy, c0[2] + dz);
          if (cr.present) addCrater(cr, c, p, h);
        }
  }

 public:
  // The batch path: what eval does, with each cell's crater (two hashes to five, a pow and a sin)
  // computed once per batch and class instead of once per point that sees the cell (every point
  // sees 8 cells per class, and a tile's neighbouring points share them). An open-addressed table
  // in the batch scratch; a table more than half full stops caching and computes directly, so
  // the results equal eval's bit for bit either way.
  void evalPoints(const PointSet& ps, HeightSample* out, BatchScratch& s) const override {
    constexpr std::size_t kSlots = 4096;  // a power of two
    struct Slot {
      std::int64_t cx, cy, cz;
      Crater cr;
      bool used;
    };
    Slot* table = s.take<Slot>(kSlots);
    HeightSample* last = s.take<HeightSample>(ps.n);
    for (std::size_t i = 0; i < ps.n; ++i) out[i] = last[i] = HeightSample{};
    for (int j = 0; j < p_.classes; ++j) {
      const ClassConsts c = classConsts(j);
      HeightSample* acc = j + 1 < p_.classes ? out : last;
      for (std::size_t t = 0; t < kSlots; ++t) table[t].used = false;
      std::size_t filled = 0;
      auto lookup = [&](std::int64_t cx, std::int64_t cy, std::int64_t cz) -> Crater {
        std::uint64_t hsh = std::uint64_t(cx) * 0x9E3779B97F4A7C15ull ^ std::uint64_t(cy) * 0xC2B2AE3D27D4EB4Full ^
                            std::uint64_t(cz) * 0x165667B19E3779F9ull;
        hsh ^= hsh >> 29;
        for (std::size_t t = hsh & (kSlots - 1);; t = (t + 1) & (kSlots - 1)) {
          Slot& sl = table[t];
          if (!sl.used) {
            if (2 * filled >= kSlots) return craterAt(c, cx, cy, cz);  // full enough: no caching
            sl = {cx, cy, cz, craterAt(c, cx, cy, cz), true};
            ++filled;
            return sl.cr;
          }
          if (sl.cx == cx && sl.cy == cy && sl.cz == cz) return sl.cr;
        }
      };
      for (std::size_t i = 0; i < ps.n; ++i) {
        const glm::dvec3 p = c.k * ps.x[i];
        std::int64_t c0[3];
        firstCell(p, c0);
        for (int dz = 0; dz <= 1; ++dz)
          for (int dy = 0; dy <= 1; ++dy)
            for (int dx = 0; dx <= 1; ++dx) {
              const Crater cr = lookup(c0[0] + dx, c0[1] + dy, c0[2] + dz);
              if (cr.present) addCrater(cr, c, p, acc[i]);
            }
      }
    }
    for (std::size_t i = 0; i < ps.n; ++i) {
      out[i].value += fade_ * last[i].value;
      out[i].grad += fade_ * last[i].grad;
    }
  }

 private:
  CraterParams p_;
  double R_;
  double fade_ = 1.0;  // weight of the last class
  std::vector<double> classMean_;  // classMean(j) for every class of the full field
};

}  // namespace

NodePtr makeCraters(const LayerContext& ctx, const CraterParams& p) {
  return std::make_shared<CraterNode>(ctx, p);
}

// ------------------------------------------------------------------ GLSL twin
namespace {
// One crater size class (CraterNode::addClass above), value and gradient.
const char* const kCraterGlsl = R"(
// One crater size class (terrain/src/layers/craters.cpp CraterNode::addClass), value and gradient.
float craterUnit(uint h) { return float(h >> 8) * (1.0 / 16777216.0); }
vec4 craterClass(dvec3 x, double k, uint seed, double rmax, float density, float lo, float slope,
                 float qe, float depthRatio, float rimRatio, double R) {
  dvec3 p = k * x;
  dvec3 c0 = floor(p - 0.5);
  vec4 acc = vec4(0.0);
  for (int dz = 0; dz <= 1; ++dz)
  for (int dy = 0; dy <= 1; ++dy)
  for (int dx = 0; dx <= 1; ++dx) {
    dvec3 cc = c0 + dvec3(dx, dy, dz);
    Cell cell = cellOf(cc);
    uint h0 = latticeHash(seed, cell);
    if (craterUnit(h0) >= density) continue;
    uint h1 = latticeHash(h0, cell), h2 = latticeHash(h1, cell), h3 = latticeHash(h2, cell),
         h4 = latticeHash(h3, cell);
    dvec3 pc = cc + dvec3(craterUnit(h1), craterUnit(h2), craterUnit(h3));
    float u = craterUnit(h4);
    double rmin = 0.5 * rmax;
    double r = rmin * double(pow(1.0 - u * (1.0 - lo), -1.0 / slope));
    double rho = k * 2.0 * double(sin(float(r / (2.0 * R))));
    vec3 d = vec3(p - pc);
    float q2 = float(dot(p - pc, p - pc) / (rho * rho));
    if (q2 >= qe * qe) continue;
    float D = depthRatio * 2.0 * float(r), Hr = rimRatio * 2.0 * float(r);
    float kr = float(k / (rho * rho));
    if (q2 <= 1.0) {
      float a = 1.0 - q2, a2 = a * a;
      acc += vec4(Hr - (Hr + D) * a2 * a2, (kr * 8.0 * (Hr + D) * a2 * a) * d);
    } else {
      float q = sqrt(q2);
      float t = (q - 1.0) / (qe - 1.0), om = 1.0 - t;
      float dE = -140.0 * t * t * t * om * om * om;
      acc += vec4(Hr * (1.0 - smoothStep7(t)), (kr * Hr * dE / ((qe - 1.0) * q)) * d);
    }
  }
  return acc;
}
)";

void cratersGlsl(const NodeSpec& sp, GlslWriter& w, std::ostream& os) {
  const auto& fl = GlslWriter::f;
  const auto& lf = GlslWriter::d;
  w.helper("craterClass", kCraterGlsl);
  const auto& p = sp.craters;
  os << "  vec4 acc = vec4(0.0);\n";
  for (int j = 0; j < p.classes; ++j) {
    const double rmax = p.maxRadiusMeters / std::ldexp(1.0, j);
    const double k = sp.radius / (2.0 * p.ejectaReach * rmax);
    const std::uint32_t seed = octaveSeed(p.seed ^ 0xC3A7E125u, j);
    const double weight = j == p.classes - 1 ? sp.lastClassFade : 1.0;
    os << "  acc += " << fl(weight) << " * craterClass(x, " << lf(k) << ", " << seed << "u, " << lf(rmax) << ", "
       << fl(p.density) << ", " << fl(std::pow(0.5, p.powerLawSlope)) << ", " << fl(p.powerLawSlope) << ", "
       << fl(p.ejectaReach) << ", " << fl(p.depthRatio) << ", " << fl(p.rimRatio) << ", " << lf(sp.radius) << ");\n";
  }
  os << "  return acc;\n";
}
}  // namespace

const LayerKind& cratersKind() {
  using T = LayerParam::Type;
  constexpr double inf = std::numeric_limits<double>::infinity();
  static const LayerKind k{
      "craters",
      "Craters in size classes j = 0..classes-1 of rim radius up to max_radius / 2^j, one "
      "candidate per "
      "lattice cell kept with probability density, radii by the power law N(>r) ~ r^-slope; a C3 "
      "bowl, rim "
      "and ejecta profile (docs/math.md 8).",
      "crater field",
      {{"max_radius",
        T::Number,
        0,
        inf,
        true,
        false,
        0.5,
        std::nullopt,
        {},
        " m",
        "rim radius of the largest class, at most half the reference radius R"},
       {"classes",
        T::Integer,
        1,
        16,
        false,
        false,
        0,
        5.0,
        {},
        "",
        "size classes, each halving the radius"},
       {"density",
        T::Number,
        0,
        1,
        true,
        false,
        0,
        0.5,
        {},
        "",
        "probability that a cell holds a crater"},
       {"power_law_slope",
        T::Number,
        0.5,
        4,
        false,
        false,
        0,
        2.0,
        {},
        "",
        "N(>r) ~ r^-slope within a class"},
       {"depth_ratio", T::Number, 0, 1, false, false, 0, 0.2, {}, "", "bowl depth / diameter"},
       {"rim_ratio", T::Number, 0, 1, false, false, 0, 0.04, {}, "", "rim height / diameter"},
       {"ejecta_reach",
        T::Number,
        1,
        4,
        true,
        false,
        0,
        2.2,
        {},
        "",
        "ejecta outer radius / rim radius"},
       {"seed", T::Integer, 0, 4294967295.0, false, false, 0, 0.0, {}, "", "random seed"}},
      [](const LayerContext& ctx, const LayerValues& v) {
        const LayerKind& kind = cratersKind();
        CraterParams p;
        p.maxRadiusMeters = v.number(kind.param("max_radius"), "craters");
        p.classes = static_cast<int>(v.number(kind.param("classes"), "craters"));
        p.density = v.number(kind.param("density"), "craters");
        p.powerLawSlope = v.number(kind.param("power_law_slope"), "craters");
        p.depthRatio = v.number(kind.param("depth_ratio"), "craters");
        p.rimRatio = v.number(kind.param("rim_ratio"), "craters");
        p.ejectaReach = v.number(kind.param("ejecta_reach"), "craters");
        p.seed = static_cast<std::uint32_t>(v.number(kind.param("seed"), "craters"));
        return makeCraters(ctx, p);
      }, cratersGlsl};
  return k;
}

}  // namespace regolith::terrain
