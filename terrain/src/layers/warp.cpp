// The domain warp (layers.hpp; docs/math.md 11).
#include <algorithm>
#include <cmath>
#include <memory>
#include <string>
#include <vector>

#include "common.hpp"
#include "regolith/terrain/layers.hpp"

namespace regolith::terrain {
namespace {
using namespace layer_detail;

class WarpNode final : public HeightNode {
 public:
  WarpNode(const LayerContext& ctx, const WarpParams& p, NodePtr child)
      : p_(p), child_(std::move(child)) {
    if (!child_) throw Error("warp: the warped layer is missing");
    findShared();
    for (int c = 0; c < 3; ++c) {
      NoiseParams f = p.field;
      f.seed = p.field.seed + static_cast<std::uint32_t>(c);
      s_[c] = validateNoise(ctx, f, "warp");
    }
    scale_ = p.field.amplitudeMeters / ctx.radiusMeters;
  }
  HeightSample eval(const glm::dvec3& x) const override {
    NoiseSample g[3];
    for (int c = 0; c < 3; ++c) g[c] = fbmScalar(s_[c], x);
    const glm::dvec3 q = x + scale_ * glm::dvec3{g[0].value, g[1].value, g[2].value};
    const HeightSample f = child_->eval(q);
    HeightSample h{f.value, f.grad};
    for (int c = 0; c < 3; ++c) h.grad += (scale_ * f.grad[c]) * g[c].grad;
    return h;
  }
  void evalPoints(const PointSet& p, HeightSample* out, BatchScratch& s) const override {
    const double* xyz = soaPoints(p, s);
    Soa b[3] = {Soa(xyz, p.n, s), Soa(xyz, p.n, s), Soa(xyz, p.n, s)};
    for (int c = 0; c < 3; ++c) b[c].fbm(s_[c], p.n);
    glm::dvec3* q = s.take<glm::dvec3>(p.n);
    for (std::size_t i = 0; i < p.n; ++i)
      q[i] = p.x[i] + scale_ * glm::dvec3{b[0].v[i], b[1].v[i], b[2].v[i]};
    evalChild(*child_, newPoints(q, p.n, s), out, s);
    for (std::size_t i = 0; i < p.n; ++i) {
      const glm::dvec3 fg = out[i].grad;
      for (int c = 0; c < 3; ++c) out[i].grad += (scale_ * fg[c]) * b[c].grad(i);
    }
  }
  double maxAbsHeight() const override { return child_->maxAbsHeight(); }
  double maxGradient() const override {
    // |grad h| <= |grad F| (1 + scale sum_c |grad G_c|).
    return child_->maxGradient() * (1.0 + scale_ * 3.0 * gradBound(s_[0].basis) * slopeSum(s_[0]));
  }
  std::string describe() const override { return "warp " + noiseDesc(p_.field); }
  NodeSpec spec() const override {
    NodeSpec n;
    n.kind = NodeSpec::Kind::Warp;
    for (int c = 0; c < 3; ++c) n.fbm[c] = s_[c];
    n.amplitude = scale_;
    return n;
  }
  std::vector<const HeightNode*> children() const override { return {child_.get()}; }

  NodePtr withoutDetailBelow(double texel, BandLimitMemo& memo) const override {
    NodePtr child = memo.limit(child_, texel);
    OctaveCut cut[3];
    bool changed = child != nullptr, none = true;
    for (int c = 0; c < 3; ++c) {
      cut[c] = cutSpec(s_[c], texel, kBandMargin.fbm);
      changed = changed || !unchanged(s_[c], cut[c]);
      none = none && cut[c].octaves == 0;
    }
    if (!changed) return nullptr;
    if (none) return child ? child : child_;  // no displacement left: the (limited) child itself
    auto w = std::make_shared<WarpNode>(*this);
    if (child) w->child_ = std::move(child);
    w->findShared();
    for (int c = 0; c < 3; ++c) {
      w->s_[c].octaves = cut[c].octaves;
      w->s_[c].fade = cut[c].fade;
    }
    w->p_.field.octaves = cut[0].octaves;
    return w;
  }

 private:
  WarpParams p_;
  NodePtr child_;
  FbmSpec s_[3];
  double scale_ = 0;
};

}  // namespace

NodePtr makeWarp(const LayerContext& ctx, const WarpParams& p, NodePtr child) {
  return std::make_shared<WarpNode>(ctx, p, std::move(child));
}

}  // namespace regolith::terrain
