// Composition: constant, sum, scale/offset and mask (layers.hpp).
#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "common.hpp"
#include "graph_simd.hpp"
#include "regolith/terrain/layer_kinds.hpp"
#include "regolith/terrain/layers.hpp"

namespace regolith::terrain {

const LayerKind& constantKind();

namespace {
using namespace layer_detail;

class ConstantNode final : public HeightNode {
 public:
  explicit ConstantNode(double v) : v_(v) { constantKind().param("height").check("constant", v); }
  // A constant that band limiting computes (withMean), not one a world file gives: finite, but
  // not held to the world key's range, which is about what a file may write.
  struct Computed {};
  ConstantNode(double v, Computed) : v_(v), computed_(true) {
    requireFinite("the mean of what band limiting leaves out", v);
  }
  HeightSample eval(const glm::dvec3&) const override { return {v_, glm::dvec3(0.0)}; }
  void evalPoints(const PointSet& p, HeightSample* out, BatchScratch&) const override {
    std::fill(out, out + p.n, HeightSample{v_, glm::dvec3(0.0)});
  }
  double maxAbsHeight() const override { return std::abs(v_); }
  double maxGradient() const override { return 0.0; }
  std::string describe() const override { return "constant " + fmt(v_) + "m"; }
  NodeSpec spec() const override {
    NodeSpec n;
    n.kind = NodeSpec::Kind::Constant;
    n.layer = &constantKind();
    n.constant = v_;
    n.leftOutMean = computed_;
    return n;
  }

 private:
  double v_;
  bool computed_ = false;
};

class SumNode final : public HeightNode {
 public:
  explicit SumNode(std::vector<NodePtr> c) : c_(std::move(c)) {
    for (const auto& n : c_)
      if (!n) throw Error("sum: a child layer is missing");
    findShared();
  }
  HeightSample eval(const glm::dvec3& x) const override {
    HeightSample h;
    for (const auto& n : c_) {
      const HeightSample s = n->eval(x);
      h.value += s.value;
      h.grad += s.grad;
    }
    return h;
  }
  // The children's results are read in place (shared ones are not copied). The first is added to
  // zero as eval() does, so a -0 becomes +0 there too.
  void evalPoints(const PointSet& p, HeightSample* out, BatchScratch& s) const override {
    if (c_.empty()) std::fill(out, out + p.n, HeightSample{});
    for (std::size_t c = 0; c < c_.size(); ++c) {
      if (addChild(*c_[c], p, out, c == 0, s)) continue;
      const HeightSample* r = viewChild(*c_[c], p, s);
      if (c == 0) {
        for (std::size_t i = 0; i < p.n; ++i) out[i] = {0.0 + r[i].value, glm::dvec3(0.0) + r[i].grad};
      } else {
        for (std::size_t i = 0; i < p.n; ++i) {
          out[i].value += r[i].value;
          out[i].grad += r[i].grad;
        }
      }
    }
  }
  double maxAbsHeight() const override {
    double s = 0;
    for (const auto& n : c_) s += n->maxAbsHeight();
    return s;
  }
  double maxGradient() const override {
    double s = 0;
    for (const auto& n : c_) s += n->maxGradient();
    return s;
  }
  std::string describe() const override { return "sum of " + std::to_string(c_.size()); }
  NodeSpec spec() const override {
    NodeSpec n;
    n.kind = NodeSpec::Kind::Sum;
    return n;
  }
  std::vector<const HeightNode*> children() const override {
    std::vector<const HeightNode*> v;
    for (const auto& n : c_) v.push_back(n.get());
    return v;
  }

  // A child that band limiting leaves as nothing (the constant 0) is dropped: the sum starts from
  // +0 and its partial sums are never -0, so adding +0 changes no bit.
  NodePtr withoutDetailBelow(double texel, BandLimitMemo& memo) const override {
    bool changed = false;
    std::vector<NodePtr> v;
    for (const auto& n : c_) {
      NodePtr b = memo.limit(n, texel);
      changed = changed || b;
      if (b && isZero(b)) continue;
      v.push_back(b ? b : n);
    }
    if (!changed) return nullptr;
    return v.empty() ? makeConstant(0.0) : std::make_shared<SumNode>(std::move(v));
  }

 private:
  std::vector<NodePtr> c_;
};

class AffineNode final : public HeightNode {
 public:
  AffineNode(NodePtr c, double scale, double offset) : c_(std::move(c)), a_(scale), b_(offset) {
    if (!c_) throw Error("scale/offset: the child layer is missing");
    requireFinite("scale", a_);
    requireFinite("offset", b_);
    findShared();
  }
  HeightSample eval(const glm::dvec3& x) const override {
    const HeightSample s = c_->eval(x);
    return {a_ * s.value + b_, a_ * s.grad};
  }
  void evalPoints(const PointSet& p, HeightSample* out, BatchScratch& s) const override {
    evalChild(*c_, p, out, s);
    for (std::size_t i = 0; i < p.n; ++i) out[i] = {a_ * out[i].value + b_, a_ * out[i].grad};
  }
  double maxAbsHeight() const override { return std::abs(a_) * c_->maxAbsHeight() + std::abs(b_); }
  double maxGradient() const override { return std::abs(a_) * c_->maxGradient(); }
  std::string describe() const override { return "scale " + fmt(a_) + " offset " + fmt(b_) + "m"; }
  NodeSpec spec() const override {
    NodeSpec n;
    n.kind = NodeSpec::Kind::Affine;
    n.scale = a_;
    n.constant = b_;
    return n;
  }
  std::vector<const HeightNode*> children() const override { return {c_.get()}; }

  NodePtr withoutDetailBelow(double texel, BandLimitMemo& memo) const override {
    NodePtr b = memo.limit(c_, texel);
    return b ? std::make_shared<AffineNode>(b, a_, b_) : nullptr;
  }

 private:
  NodePtr c_;
  double a_, b_;
};

class MaskNode final : public HeightNode {
 public:
  MaskNode(NodePtr c, NodePtr m, double lo, double hi)
      : c_(std::move(c)), m_(std::move(m)), lo_(lo), hi_(hi) {
    if (!c_ || !m_) throw Error("mask: the masked layer or the mask is missing");
    requireFinite("mask.low", lo);
    requireFinite("mask.high", hi);
    if (!(hi > lo)) throw Error("mask.high must be > mask.low, got " + fmt(lo) + " and " + fmt(hi));
    findShared();
  }
  HeightSample eval(const glm::dvec3& x) const override {
    const HeightSample m = m_->eval(x);
    const double u = weight(m);
    return u > 0.0 ? combine(c_->eval(x), m, u) : HeightSample{};
  }
  // The mask first; the masked layer only where its weight S is not 0 (elsewhere the result is
  // 0 whatever the layer's value, see combine()), on the compacted subset of the points.
  void evalPoints(const PointSet& p, HeightSample* out, BatchScratch& s) const override {
    std::fill(out, out + p.n, HeightSample{});
    masked(p, s, [out](std::size_t i, const HeightSample& r) { out[i] = r; });
  }
  // In a sum, after its first child: the masked points' results are added to acc in place, and
  // the others are left alone, which is what adding the +0 they hold did (a sum's partial sums
  // are never -0, see SumNode).
  bool addPoints(const PointSet& p, HeightSample* acc, bool first, BatchScratch& s) const override {
    if (first) return false;
    masked(p, s, [acc](std::size_t i, const HeightSample& r) {
      acc[i].value += r.value;
      acc[i].grad += r.grad;
    });
    return true;
  }
  double maxAbsHeight() const override { return c_->maxAbsHeight(); }
  double maxGradient() const override {
    // |S grad c + c S' grad m| <= |grad c| + |c| 2.1875 / (hi - lo) |grad m|
    // (max S7' = 140/64 per unit u, at u = 1/2)
    return c_->maxGradient() + c_->maxAbsHeight() * 2.1875 / (hi_ - lo_) * m_->maxGradient();
  }
  std::string describe() const override {
    return "mask low=" + fmt(lo_) + "m high=" + fmt(hi_) + "m (first child masked by second)";
  }
  NodeSpec spec() const override {
    NodeSpec n;
    n.kind = NodeSpec::Kind::Mask;
    n.low = lo_;
    n.high = hi_;
    return n;
  }
  std::vector<const HeightNode*> children() const override { return {c_.get(), m_.get()}; }

  NodePtr withoutDetailBelow(double texel, BandLimitMemo& memo) const override {
    NodePtr c = memo.limit(c_, texel), m = memo.limit(m_, texel);
    if (!c && !m) return nullptr;
    if (c && isZero(c)) return c;  // nothing left to mask
    return std::make_shared<MaskNode>(c ? c : c_, m ? m : m_, lo_, hi_);
  }

 private:
  // u = (m - low) / (high - low): the mask's weight S is not 0 where u > 0 (never for a NaN mask).
  double weight(const HeightSample& m) const { return weightOf(m.value, lo_, invSpan_); }
  static double weightOf(double m, double lo, double invSpan) { return (m - lo) * invSpan; }
  // Where S = 0 the result is exactly +0 (value and gradient), whatever the masked layer's value:
  // so the batch path may skip the layer there and stay bit-identical. u = weight(m).
  HeightSample combine(const HeightSample& c, const HeightSample& m, double u) const {
    if (!(u > 0.0)) return {};
    return combinePositive(c, m, u);
  }
  // combine() for u > 0, without branches (a tile's weights cross 1 along the mask's edge, where
  // a branch per point mispredicts): S = 1 and S' = 0 from u = 1 on.
  HeightSample combinePositive(const HeightSample& c, const HeightSample& m, double u) const {
    const double v = u * (1.0 - u);
    const bool full = u >= 1.0;
    const double S = full ? 1.0 : smoothStep7(u);  // C3, like the crater profile
    const double dS = full ? 0.0 : dScale_ * (v * v * v);
    return {c.value * S, S * c.grad + (c.value * dS) * m.grad};
  }
  // The batch: the mask's result read in place, the weights, the points where they are > 0
  // (branch-free compaction), the masked layer there, and put(i, result) for each of them.
  template <class Put>
  void masked(const PointSet& p, BatchScratch& s, Put&& put) const {
    const HeightSample* m = viewChild(*m_, p, s);
    double* u = s.take<double>(p.n);
    std::uint32_t* idx = s.take<std::uint32_t>(p.n);
    const double lo = lo_, inv = invSpan_;
    for (std::size_t i = 0; i < p.n; ++i) u[i] = weightOf(m[i].value, lo, inv);  // locals: no reloads
    std::size_t k = 0;
    for (std::size_t i = 0; i < p.n; ++i) {
      idx[k] = static_cast<std::uint32_t>(i);
      k += u[i] > 0.0 ? 1 : 0;
    }
    if (k == 0) return;
    HeightSample* c = s.take<HeightSample>(k);
    if (k == p.n) {
      evalChild(*c_, p, c, s);
      simd::maskBlend(c, m, u, k, dScale_, c);  // combinePositive() in SIMD lanes, the same bits
      for (std::size_t i = 0; i < k; ++i) put(i, c[i]);
      return;
    }
    glm::dvec3* xs = s.take<glm::dvec3>(k);
    HeightSample* mk = s.take<HeightSample>(k);
    double* uk = s.take<double>(k);
    for (std::size_t j = 0; j < k; ++j) {
      xs[j] = p.x[idx[j]];
      mk[j] = m[idx[j]];
      uk[j] = u[idx[j]];
    }
    evalChild(*c_, newPoints(xs, k, s), c, s);
    simd::maskBlend(c, mk, uk, k, dScale_, c);
    for (std::size_t j = 0; j < k; ++j) put(idx[j], c[j]);
  }
  NodePtr c_, m_;
  double lo_, hi_;
  double invSpan_ = 1.0 / (hi_ - lo_);    // 1 / (high - low)
  double dScale_ = 140.0 * invSpan_;      // S7'(u) = 140 (u (1 - u))^3, per metre of the mask
};

}  // namespace

NodePtr makeConstant(double h) {
  return std::make_shared<ConstantNode>(h);
}
namespace layer_detail {
NodePtr makeComputedConstant(double h) {
  return std::make_shared<ConstantNode>(h, ConstantNode::Computed{});
}
}  // namespace layer_detail
NodePtr makeSum(std::vector<NodePtr> c) {
  return std::make_shared<SumNode>(std::move(c));
}
NodePtr makeScale(NodePtr c, double f) {
  return std::make_shared<AffineNode>(std::move(c), f, 0.0);
}
NodePtr makeOffset(NodePtr c, double o) {
  return std::make_shared<AffineNode>(std::move(c), 1.0, o);
}
NodePtr makeMask(NodePtr c, NodePtr m, double lo, double hi) {
  return std::make_shared<MaskNode>(std::move(c), std::move(m), lo, hi);
}

namespace {
void constantGlsl(const NodeSpec& sp, GlslWriter&, std::ostream& os) {
  os << "  return vec4(" << GlslWriter::f(sp.constant) << ", 0.0, 0.0, 0.0);\n";
}
}  // namespace

const LayerKind& constantKind() {
  static const LayerKind k{
      "constant",
      "A constant height.",
      "",
      {{"height",
        LayerParam::Type::Number,
        -1e7,
        1e7,
        false,
        false,
        0,
        std::nullopt,
        {},
        " m",
        "the height"}},
      [](const LayerContext&, const LayerValues& v) {
        return makeConstant(v.number(constantKind().param("height"), "constant"));
      }, constantGlsl};
  return k;
}

}  // namespace regolith::terrain
