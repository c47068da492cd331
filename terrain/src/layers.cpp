// Height layers with exact gradients. See layers.hpp for the contracts and docs/math.md sections 8,
// 10, 11 for the formulas.
#include "regolith/terrain/layers.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

#include "regolith/terrain/error.hpp"
#include "regolith/terrain/fbm.hpp"
#include "regolith/terrain/noise_simd.hpp"

namespace regolith::terrain {

// ------------------------------------------------------------------ batch evaluation
struct BatchScratch::Block {
  std::unique_ptr<std::byte[]> data;
  std::size_t size = 0, used = 0;
};

BatchScratch::BatchScratch() = default;
BatchScratch::~BatchScratch() = default;

void* BatchScratch::bytes(std::size_t size) {
  constexpr std::size_t kAlign = 64;
  size = (size + kAlign - 1) / kAlign * kAlign;
  for (; block_ < blocks_.size(); ++block_) {
    Block& b = blocks_[block_];
    if (b.size - b.used >= size) {
      void* p = b.data.get() + b.used;
      b.used += size;
      return p;
    }
  }
  // A new block, at least twice the last: a few per scratch over its lifetime.
  Block b;
  b.size = std::max<std::size_t>({size, std::size_t{1} << 16, blocks_.empty() ? 0 : 2 * blocks_.back().size});
  // operator new[] aligns to __STDCPP_DEFAULT_NEW_ALIGNMENT__ only; over-allocate and align.
  b.data.reset(new std::byte[b.size + kAlign]);
  const std::size_t off = (kAlign - reinterpret_cast<std::uintptr_t>(b.data.get()) % kAlign) % kAlign;
  b.used = off + size;
  b.size += off;
  blocks_.push_back(std::move(b));
  block_ = blocks_.size() - 1;
  return blocks_.back().data.get() + off;
}

void BatchScratch::reset() {
  // Blocks are kept but emptied (the first one keeps its alignment offset).
  for (Block& b : blocks_) {
    const std::size_t off = (64 - reinterpret_cast<std::uintptr_t>(b.data.get()) % 64) % 64;
    b.used = off;
  }
  block_ = 0;
  memo_.clear();
  shared_ = nullptr;
  running_ = false;
}

void HeightNode::evalBatch(const glm::dvec3* x, std::size_t n, HeightSample* out) const {
  BatchScratch s;
  evalBatch(x, n, out, s);
}

void HeightNode::evalBatch(const glm::dvec3* x, std::size_t n, HeightSample* out,
                           BatchScratch& s) const {
  if (n == 0) return;
  if (s.running_) throw Error("evalBatch: this scratch is already in use by a running batch");
  struct Done {
    BatchScratch& s;
    ~Done() { s.reset(); }
  } done{s};
  s.running_ = true;
  s.shared_ = &shared_;
  evalPoints(newPoints(x, n, s), out, s);
}

void HeightNode::evalPoints(const PointSet& p, HeightSample* out, BatchScratch&) const {
  for (std::size_t i = 0; i < p.n; ++i) out[i] = eval(p.x[i]);
}

void HeightNode::evalChild(const HeightNode& c, const PointSet& p, HeightSample* out,
                           BatchScratch& s) {
  const bool shared = s.shared_ && std::find(s.shared_->begin(), s.shared_->end(), &c) != s.shared_->end();
  if (!shared) {
    c.evalPoints(p, out, s);
    return;
  }
  for (const BatchScratch::Memo& m : s.memo_)
    if (m.node == &c && m.set == p.id) {
      std::copy(m.result, m.result + p.n, out);
      return;
    }
  c.evalPoints(p, out, s);
  HeightSample* keep = s.take<HeightSample>(p.n);
  std::copy(out, out + p.n, keep);
  s.memo_.push_back({&c, p.id, keep});
}

PointSet HeightNode::newPoints(const glm::dvec3* x, std::size_t n, BatchScratch& s) {
  return {x, n, ++s.sets_};
}

void HeightNode::findShared() {
  // Incoming edges per node reachable from this one (each node's children listed once per visit
  // of the node, so a node's count is its number of parent edges in the DAG).
  std::vector<std::pair<const HeightNode*, int>> count;
  std::vector<const HeightNode*> stack{this};
  while (!stack.empty()) {
    const HeightNode* n = stack.back();
    stack.pop_back();
    for (const HeightNode* c : n->children()) {
      auto it = std::find_if(count.begin(), count.end(), [c](const auto& e) { return e.first == c; });
      if (it == count.end()) {
        count.emplace_back(c, 1);
        stack.push_back(c);  // first visit: walk its children once
      } else {
        ++it->second;
      }
    }
  }
  shared_.clear();
  for (const auto& [node, k] : count)
    if (k > 1) shared_.push_back(node);
}

NodePtr HeightNode::withoutDetailBelow(double, BandLimitMemo&) const { return nullptr; }

NodePtr BandLimitMemo::limit(const NodePtr& n, double texel) {
  for (const auto& [node, limited] : done_)
    if (node == n.get()) return limited;
  NodePtr b = n->withoutDetailBelow(texel, *this);
  done_.emplace_back(n.get(), b);
  return b;
}

NodePtr bandLimit(const NodePtr& n, double texel) {
  if (!n) return n;
  BandLimitMemo memo;
  NodePtr b = memo.limit(n, texel);
  return b ? b : n;
}

OctaveCut cutOctaves(double k0, double ratio, int count, double texel, double margin) {
  OctaveCut c;
  double k = k0, kLast = 0;
  for (int i = 0; i < count; ++i, k *= ratio)
    if (1.0 / (k * texel) >= margin) {
      c.octaves = i + 1;
      kLast = k;
    }
  if (c.octaves == 0) return {0, 0.0};
  // Texels per cell of the last kept octave: margin when it has just entered, ratio x margin
  // when the next one enters.
  const double cells = 1.0 / (kLast * texel);
  c.fade = std::clamp((cells / margin - 1.0) / (ratio - 1.0), 0.0, 1.0);
  return c;
}

namespace {

// Noise range bound used for maxAbsHeight (|N| <= 1.1 for both bases; measured max of Perlin
// with this gradient set is below 1.0, simplex with kSimplexScale below 1.0; see test_noise).
constexpr double kNoiseBound = 1.1;
// |grad N| and Frobenius |Hessian N| bounds per lattice unit: measured maxima over 3e6 random
// points (Perlin 3.15 and 15.1, simplex 6.34 and 50.0) plus 10 %.
constexpr double kGradBound[2] = {3.5, 7.0};
constexpr double kHessBound[2] = {17.0, 55.0};
double gradBound(NoiseBasis b) { return kGradBound[static_cast<int>(b)]; }
double hessBound(NoiseBasis b) { return kHessBound[static_cast<int>(b)]; }

// Smooth absolute value sqrt(n^2 + eps^2) - eps and its derivative. Ridged and billow layers use
// it instead of |n| so the height is differentiable everywhere: a Hermite tile stores derivatives,
// and a kinked function has none on its crest lines. eps = 0.01 of the noise range rounds a
// crest over about 1 % of a cell, below a texel at any N <= 100 per cell.
constexpr double kCrestEps = 0.01;
inline double smoothAbs(double n) { return std::sqrt(n * n + kCrestEps * kCrestEps) - kCrestEps; }
inline double smoothAbsSlope(double n) { return n / std::sqrt(n * n + kCrestEps * kCrestEps); }

// The septic smoothstep S7(t) = 35 t^4 - 84 t^5 + 70 t^6 - 20 t^7 on [0, 1]: 0 to 1 with its first
// three derivatives zero at both ends (C3), S7'(t) = 140 t^3 (1 - t)^3. Masks and crater profiles
// use it so the height graph stays C3 (smoothstep's u^2 (3 - 2u) is only C1).
inline double smoothStep7(double t) {
  const double t2 = t * t;
  return t2 * t2 * (35.0 + t * (-84.0 + t * (70.0 - 20.0 * t)));
}

// The band-limit margin of a noise layer kind for its basis.
double marginFor(const FbmSpec& s, double base) {
  return s.basis == NoiseBasis::Simplex ? base * kBandMargin.simplexFactor : base;
}
OctaveCut cutSpec(const FbmSpec& s, double texel, double base) {
  return cutOctaves(s.k0, s.lacunarity, s.octaves, texel, marginFor(s, base));
}
bool unchanged(const FbmSpec& s, const OctaveCut& c) { return c.octaves >= s.octaves && c.fade >= 1.0; }
bool isZero(const NodePtr& n) {
  const NodeSpec sp = n->spec();
  return sp.kind == NodeSpec::Kind::Constant && sp.constant == 0.0;
}

std::string fmt(double v) {
  char b[64];
  std::snprintf(b, sizeof b, "%.6g", v);
  return b;
}

FbmSpec validateNoise(const LayerContext& ctx, const NoiseParams& p, const char* layer) {
  const std::string pre = std::string(layer) + ".";
  requireAbove("radius", ctx.radiusMeters, 0.0);
  requireRange((pre + "octaves").c_str(), p.octaves, 1, kMaxOctaves);
  requireAbove((pre + "wavelength").c_str(), p.wavelengthMeters, 0.0);
  if (!(p.lacunarity > 1.0 && p.lacunarity <= 8.0))
    throw Error(pre + "lacunarity must be in (1, 8], got " + detail::show(p.lacunarity));
  if (!(p.gain > 0.0 && p.gain <= 1.0))
    throw Error(pre + "gain must be in (0, 1], got " + detail::show(p.gain));
  requireFinite((pre + "amplitude").c_str(), p.amplitudeMeters);
  if (p.amplitudeMeters < 0.0)
    throw Error(pre + "amplitude must be >= 0 metres, got " + detail::show(p.amplitudeMeters));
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
                fmt(p.wavelengthMeters / std::pow(p.lacunarity, p.octaves - 1)) +
                " m on radius " + fmt(ctx.radiusMeters) + " m) needs lattice coordinates up to " +
                fmt(2.0 * finest) + ", beyond the supported " + fmt(kMaxLatticeCoordinate) +
                "; use fewer octaves or a longer wavelength");
  return s;
}

// sum_i gain^i k_i: scales |grad N| into the fBm gradient bound.
double slopeSum(const FbmSpec& s) {
  double sum = 0, w = 1, k = s.k0;
  for (int i = 0; i < s.octaves; ++i, w *= s.gain, k *= s.lacunarity) sum += octaveWeight(s, i, w) * k;
  return sum;
}

double gainSum(const FbmSpec& s) {
  double sum = 0, w = 1;
  for (int i = 0; i < s.octaves; ++i, w *= s.gain) sum += octaveWeight(s, i, w);
  return sum;
}

std::string noiseDesc(const NoiseParams& p) {
  return std::string(toString(p.basis)) + " octaves=" + std::to_string(p.octaves) +
         " wavelength=" + fmt(p.wavelengthMeters) + "m lacunarity=" + fmt(p.lacunarity) +
         " gain=" + fmt(p.gain) + " amplitude=" + fmt(p.amplitudeMeters) +
         "m seed=" + std::to_string(p.seed);
}

// A batch of points in SoA form for the SIMD kernels, in the batch's scratch.
struct Soa {
  double *x, *y, *z;
  float *v, *gx, *gy, *gz;
  Soa(const PointSet& p, BatchScratch& s)
      : x(s.take<double>(p.n)), y(s.take<double>(p.n)), z(s.take<double>(p.n)),
        v(s.take<float>(p.n)), gx(s.take<float>(p.n)), gy(s.take<float>(p.n)),
        gz(s.take<float>(p.n)) {
    for (std::size_t i = 0; i < p.n; ++i) {
      x[i] = p.x[i].x;
      y[i] = p.x[i].y;
      z[i] = p.x[i].z;
    }
  }
  void fbm(const FbmSpec& s, std::size_t n) { simd::fbmBatch(s, x, y, z, n, v, gx, gy, gz); }
  void eroded(const FbmSpec& s, double erosion, std::size_t n) {
    simd::erodedBatch(s, erosion, x, y, z, n, v, gx, gy, gz);
  }
  glm::dvec3 grad(std::size_t i) const { return {gx[i], gy[i], gz[i]}; }
  // out = a (value, gradient).
  void scaled(double a, std::size_t n, HeightSample* out) const {
    for (std::size_t i = 0; i < n; ++i) out[i] = {a * v[i], a * grad(i)};
  }
};

class FbmNode final : public HeightNode {
 public:
  FbmNode(const LayerContext& ctx, const NoiseParams& p) : p_(p), s_(validateNoise(ctx, p, "fbm")) {}
  HeightSample eval(const glm::dvec3& x) const override {
    const NoiseSample n = fbmScalar(s_, x);
    return {p_.amplitudeMeters * n.value, p_.amplitudeMeters * n.grad};
  }
  void evalPoints(const PointSet& p, HeightSample* out, BatchScratch& s) const override {
    Soa b(p, s);
    b.fbm(s_, p.n);
    b.scaled(p_.amplitudeMeters, p.n, out);
  }
  double maxAbsHeight() const override { return p_.amplitudeMeters * kNoiseBound * gainSum(s_); }
  double maxGradient() const override {
    return p_.amplitudeMeters * gradBound(s_.basis) * slopeSum(s_);
  }
  std::string describe() const override { return "fbm " + noiseDesc(p_); }
  NodeSpec spec() const override {
    NodeSpec n;
    n.kind = NodeSpec::Kind::Fbm;
    n.fbm[0] = s_;
    n.amplitude = p_.amplitudeMeters;
    return n;
  }

  NodePtr withoutDetailBelow(double texel, BandLimitMemo&) const override {
    const OctaveCut cut = cutSpec(s_, texel, kBandMargin.fbm);
    if (unchanged(s_, cut)) return nullptr;
    if (cut.octaves == 0) return makeConstant(0.0);
    auto c = std::make_shared<FbmNode>(*this);
    c->p_.octaves = cut.octaves;
    c->s_.octaves = cut.octaves;
    c->s_.fade = cut.fade;
    return c;
  }

 private:
  NoiseParams p_;
  FbmSpec s_;
};

// Iterates the octaves of a spec in double: calls f(i, weight, k, NoiseSample wrt x).
template <class F>
void forOctaves(const FbmSpec& s, const glm::dvec3& x, F&& f) {
  double k = s.k0, w = 1.0;
  for (int i = 0; i < s.octaves; ++i) {
    NoiseSample n = noiseGrad(s.basis, octaveSeed(s.seed, i), k * x + octaveOffset(s.seed, i));
    n.grad *= k;
    f(i, octaveWeight(s, i, w), n);
    k *= s.lacunarity;
    w *= s.gain;
  }
}

class BillowNode final : public HeightNode {
 public:
  BillowNode(const LayerContext& ctx, const NoiseParams& p)
      : p_(p), s_(validateNoise(ctx, p, "billow")) {}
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
  double maxAbsHeight() const override { return p_.amplitudeMeters * 1.2 * gainSum(s_); }
  double maxGradient() const override {
    return 2.0 * p_.amplitudeMeters * gradBound(s_.basis) * slopeSum(s_);
  }
  std::string describe() const override { return "billow " + noiseDesc(p_); }
  NodeSpec spec() const override {
    NodeSpec n;
    n.kind = NodeSpec::Kind::Billow;
    n.fbm[0] = s_;
    n.amplitude = p_.amplitudeMeters;
    return n;
  }

  NodePtr withoutDetailBelow(double texel, BandLimitMemo&) const override {
    const OctaveCut cut = cutSpec(s_, texel, kBandMargin.billow);
    if (unchanged(s_, cut)) return nullptr;
    if (cut.octaves == 0) return makeConstant(0.0);
    auto c = std::make_shared<BillowNode>(*this);
    c->p_.octaves = cut.octaves;
    c->s_.octaves = cut.octaves;
    c->s_.fade = cut.fade;
    return c;
  }

 private:
  NoiseParams p_;
  FbmSpec s_;
};

class RidgedNode final : public HeightNode {
 public:
  RidgedNode(const LayerContext& ctx, const RidgedParams& p)
      : p_(p), s_(validateNoise(ctx, p.noise, "ridged")) {
    if (!(p.offset > 0.0 && p.offset <= 2.0))
      throw Error("ridged.offset must be in (0, 2], got " + detail::show(p.offset));
    requireRange("ridged.ridge_gain", p.ridgeGain, 0.0, 8.0);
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
      if (wn >= 1.0) {
        weight = 1.0;
        gweight = glm::dvec3(0.0);
      } else {
        weight = wn * (2.0 - wn);
        gweight = (2.0 - 2.0 * wn) * p_.ridgeGain * gs;
      }
    });
    h.value *= p_.noise.amplitudeMeters;
    h.grad *= p_.noise.amplitudeMeters;
    return h;
  }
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
    n.fbm[0] = s_;
    n.amplitude = p_.noise.amplitudeMeters;
    n.offset = p_.offset;
    n.ridgeGain = p_.ridgeGain;
    return n;
  }

  NodePtr withoutDetailBelow(double texel, BandLimitMemo&) const override {
    const OctaveCut cut = cutSpec(s_, texel, kBandMargin.ridged);
    if (unchanged(s_, cut)) return nullptr;
    if (cut.octaves == 0) return makeConstant(0.0);
    auto c = std::make_shared<RidgedNode>(*this);
    c->p_.noise.octaves = cut.octaves;
    c->s_.octaves = cut.octaves;
    c->s_.fade = cut.fade;
    return c;
  }

 private:
  RidgedParams p_;
  FbmSpec s_;
};

class ErodedNode final : public HeightNode {
 public:
  ErodedNode(const LayerContext& ctx, const ErodedParams& p)
      : p_(p), s_(validateNoise(ctx, p.noise, "eroded")) {
    requireRange("eroded.erosion", p.erosion, 0.0, 100.0);
  }
  void evalPoints(const PointSet& p, HeightSample* out, BatchScratch& s) const override {
    Soa b(p, s);
    b.eroded(s_, p_.erosion, p.n);
    b.scaled(p_.noise.amplitudeMeters, p.n, out);
  }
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
      sum += octaveWeight(s_, i, w) * (k * gradBound(s_.basis) + kNoiseBound * std::sqrt(p_.erosion) * K);
    }
    return p_.noise.amplitudeMeters * sum;
  }
  std::string describe() const override {
    return "eroded " + noiseDesc(p_.noise) + " erosion=" + fmt(p_.erosion);
  }
  NodeSpec spec() const override {
    NodeSpec n;
    n.kind = NodeSpec::Kind::Eroded;
    n.fbm[0] = s_;
    n.amplitude = p_.noise.amplitudeMeters;
    n.erosion = p_.erosion;
    return n;
  }

  NodePtr withoutDetailBelow(double texel, BandLimitMemo&) const override {
    const OctaveCut cut = cutSpec(s_, texel, kBandMargin.eroded);
    if (unchanged(s_, cut)) return nullptr;
    if (cut.octaves == 0) return makeConstant(0.0);
    auto c = std::make_shared<ErodedNode>(*this);
    c->p_.noise.octaves = cut.octaves;
    c->s_.octaves = cut.octaves;
    c->s_.fade = cut.fade;
    return c;
  }

 private:
  ErodedParams p_;
  FbmSpec s_;
};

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
    Soa b[3] = {Soa(p, s), Soa(p, s), Soa(p, s)};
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

class CraterNode final : public HeightNode {
 public:
  CraterNode(const LayerContext& ctx, const CraterParams& p) : p_(p), R_(ctx.radiusMeters) {
    requireAbove("radius", ctx.radiusMeters, 0.0);
    requireAbove("craters.max_radius", p.maxRadiusMeters, 0.0);
    if (p.maxRadiusMeters > 0.5 * ctx.radiusMeters)
      throw Error("craters.max_radius must be at most half the body radius (" +
                  fmt(0.5 * ctx.radiusMeters) + " m), got " + fmt(p.maxRadiusMeters));
    requireRange("craters.classes", p.classes, 1, 16);
    if (!(p.density > 0.0 && p.density <= 1.0))
      throw Error("craters.density must be in (0, 1], got " + detail::show(p.density));
    requireRange("craters.power_law_slope", p.powerLawSlope, 0.5, 4.0);
    requireRange("craters.depth_ratio", p.depthRatio, 0.0, 1.0);
    requireRange("craters.rim_ratio", p.rimRatio, 0.0, 1.0);
    if (!(p.ejectaReach > 1.0 && p.ejectaReach <= 4.0))
      throw Error("craters.ejecta_reach must be in (1, 4], got " + detail::show(p.ejectaReach));
    const double finest =
        R_ / (2.0 * p.ejectaReach * p.maxRadiusMeters / std::pow(2.0, p.classes - 1));
    if (!(2.0 * finest + 64.0 <= kMaxLatticeCoordinate))
      throw Error("craters.classes: the smallest craters are too small for this radius");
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
    return "craters max_radius=" + fmt(p_.maxRadiusMeters) + "m classes=" +
           std::to_string(p_.classes) + " density=" + fmt(p_.density) + " slope=" +
           fmt(p_.powerLawSlope) + " depth_ratio=" + fmt(p_.depthRatio) + " rim_ratio=" +
           fmt(p_.rimRatio) + " ejecta_reach=" + fmt(p_.ejectaReach) +
           " seed=" + std::to_string(p_.seed);
  }
  NodeSpec spec() const override {
    NodeSpec n;
    n.kind = NodeSpec::Kind::Craters;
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
    if (cut.octaves == 0) return makeConstant(0.0);
    auto c = std::make_shared<CraterNode>(*this);
    c->p_.classes = cut.octaves;
    c->fade_ = cut.fade;
    return c;
  }


 private:
  static double unit(std::uint32_t h) { return (h >> 8) * (1.0 / 16777216.0); }

  // Class j: rim radii in [rmax/2, rmax], rmax = maxRadius / 2^j; lattice cell = 2 reach rmax,
  // so every crater's ejecta (chord q_e rho <= 1/2 cell) reaches only points within half a cell
  // of its centre: the 2x2x2 block of cells nearest x holds every crater that can reach x, and
  // at most 8 craters of a class overlap anywhere.
  void addClass(int j, const glm::dvec3& x, HeightSample& h) const {
    const double rmax = p_.maxRadiusMeters / std::ldexp(1.0, j);
    const double rmin = 0.5 * rmax;
    const double k = R_ / (2.0 * p_.ejectaReach * rmax);  // lattice units per unit x
    const std::uint32_t seed = octaveSeed(p_.seed ^ 0xC3A7E125u, j);
    const glm::dvec3 p = k * x;
    // First cell of the 2x2x2 block covering [p - 1/2, p + 1/2] on each axis.
    const std::int64_t c0[3] = {static_cast<std::int64_t>(std::floor(p.x - 0.5)),
                                static_cast<std::int64_t>(std::floor(p.y - 0.5)),
                                static_cast<std::int64_t>(std::floor(p.z - 0.5))};
    const double qe = p_.ejectaReach;
    const double lo = std::pow(rmin / rmax, p_.powerLawSlope);
    for (int dz = 0; dz <= 1; ++dz)
      for (int dy = 0; dy <= 1; ++dy)
        for (int dx = 0; dx <= 1; ++dx) {
          const std::int64_t cx = c0[0] + dx, cy = c0[1] + dy, cz = c0[2] + dz;
          const std::uint32_t h0 = latticeHash(seed, cx, cy, cz);
          if (unit(h0) >= p_.density) continue;
          const std::uint32_t h1 = latticeHash(h0, cx, cy, cz), h2 = latticeHash(h1, cx, cy, cz),
                              h3 = latticeHash(h2, cx, cy, cz), h4 = latticeHash(h3, cx, cy, cz);
          const glm::dvec3 pc{double(cx) + unit(h1), double(cy) + unit(h2),
                              double(cz) + unit(h3)};
          // Power law N(>r) ~ r^-b truncated to [rmin, rmax], by inverse CDF.
          const double u = unit(h4);
          const double r = rmin * std::pow(1.0 - u * (1.0 - lo), -1.0 / p_.powerLawSlope);
          const double rho = k * 2.0 * std::sin(r / (2.0 * R_));  // rim radius as a chord
          const glm::dvec3 d = p - pc;
          const double q2 = glm::dot(d, d) / (rho * rho);
          if (q2 >= qe * qe) continue;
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
  }

  CraterParams p_;
  double R_;
  double fade_ = 1.0;  // weight of the last class
};

class ConstantNode final : public HeightNode {
 public:
  explicit ConstantNode(double v) : v_(v) { requireFinite("constant.height", v); }
  HeightSample eval(const glm::dvec3&) const override { return {v_, glm::dvec3(0.0)}; }
  double maxAbsHeight() const override { return std::abs(v_); }
  double maxGradient() const override { return 0.0; }
  std::string describe() const override { return "constant " + fmt(v_) + "m"; }
  NodeSpec spec() const override {
    NodeSpec n;
    n.kind = NodeSpec::Kind::Constant;
    n.constant = v_;
    return n;
  }

 private:
  double v_;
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
  void evalPoints(const PointSet& p, HeightSample* out, BatchScratch& s) const override {
    std::fill(out, out + p.n, HeightSample{});
    HeightSample* tmp = s.take<HeightSample>(p.n);
    for (const auto& c : c_) {
      evalChild(*c, p, tmp, s);
      for (std::size_t i = 0; i < p.n; ++i) {
        out[i].value += tmp[i].value;
        out[i].grad += tmp[i].grad;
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

  NodePtr withoutDetailBelow(double texel, BandLimitMemo& memo) const override {
    bool changed = false;
    std::vector<NodePtr> v;
    for (const auto& n : c_) {
      NodePtr b = memo.limit(n, texel);
      changed = changed || b;
      v.push_back(b ? b : n);
    }
    return changed ? std::make_shared<SumNode>(std::move(v)) : nullptr;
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
    return weighs(m) ? combine(c_->eval(x), m) : HeightSample{};
  }
  // The mask first; the masked layer only where its weight S is not 0 (elsewhere the result is
  // 0 whatever the layer's value, see combine()), on the compacted subset of the points.
  void evalPoints(const PointSet& p, HeightSample* out, BatchScratch& s) const override {
    HeightSample* m = s.take<HeightSample>(p.n);
    evalChild(*m_, p, m, s);
    std::uint32_t* idx = s.take<std::uint32_t>(p.n);
    std::size_t k = 0;
    for (std::size_t i = 0; i < p.n; ++i)
      if (weighs(m[i])) idx[k++] = static_cast<std::uint32_t>(i);
    if (k == p.n) {
      evalChild(*c_, p, out, s);
      for (std::size_t i = 0; i < p.n; ++i) out[i] = combine(out[i], m[i]);
      return;
    }
    std::fill(out, out + p.n, HeightSample{});
    if (k == 0) return;
    glm::dvec3* xs = s.take<glm::dvec3>(k);
    for (std::size_t j = 0; j < k; ++j) xs[j] = p.x[idx[j]];
    HeightSample* c = s.take<HeightSample>(k);
    evalChild(*c_, newPoints(xs, k, s), c, s);
    for (std::size_t j = 0; j < k; ++j) out[idx[j]] = combine(c[j], m[idx[j]]);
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
  // Whether the mask's weight S is not 0 at m (u > 0; false for a NaN mask, like combine()).
  bool weighs(const HeightSample& m) const { return (m.value - lo_) / (hi_ - lo_) > 0.0; }
  // Where S = 0 the result is exactly +0 (value and gradient), whatever the masked layer's value:
  // so the batch path may skip the layer there and stay bit-identical.
  HeightSample combine(const HeightSample& c, const HeightSample& m) const {
    const double u = (m.value - lo_) / (hi_ - lo_);
    if (!(u > 0.0)) return {};
    double S = 0, dS = 0;
    if (u >= 1.0) {
      S = 1.0;
    } else if (u > 0.0) {
      S = smoothStep7(u);  // C3, like the crater profile
      const double v = u * (1.0 - u);
      dS = 140.0 * v * v * v / (hi_ - lo_);
    }
    return {c.value * S, S * c.grad + (c.value * dS) * m.grad};
  }
  NodePtr c_, m_;
  double lo_, hi_;
};

void describeRec(const HeightNode& n, int depth, std::ostringstream& os) {
  os << std::string(static_cast<std::size_t>(2 * depth), ' ') << n.describe() << "\n";
  for (const HeightNode* c : n.children()) describeRec(*c, depth + 1, os);
}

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
NodePtr makeWarp(const LayerContext& ctx, const WarpParams& p, NodePtr child) {
  return std::make_shared<WarpNode>(ctx, p, std::move(child));
}
NodePtr makeCraters(const LayerContext& ctx, const CraterParams& p) {
  return std::make_shared<CraterNode>(ctx, p);
}
NodePtr makeConstant(double h) { return std::make_shared<ConstantNode>(h); }
NodePtr makeSum(std::vector<NodePtr> c) { return std::make_shared<SumNode>(std::move(c)); }
NodePtr makeScale(NodePtr c, double f) { return std::make_shared<AffineNode>(std::move(c), f, 0.0); }
NodePtr makeOffset(NodePtr c, double o) {
  return std::make_shared<AffineNode>(std::move(c), 1.0, o);
}
NodePtr makeMask(NodePtr c, NodePtr m, double lo, double hi) {
  return std::make_shared<MaskNode>(std::move(c), std::move(m), lo, hi);
}

std::string describeGraph(const HeightNode& root) {
  std::ostringstream os;
  describeRec(root, 0, os);
  return os.str();
}

}  // namespace regolith::terrain
