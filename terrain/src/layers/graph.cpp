// The height graph's machinery: batch evaluation as a DAG (BatchScratch, shared nodes), band
// limiting (BandLimitMemo, cutOctaves) and printing (describeGraph). See layers.hpp.
#include <algorithm>
#include <cstdint>
#include <memory>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include "regolith/terrain/error.hpp"
#include "regolith/terrain/layers.hpp"

namespace regolith::terrain {

// ------------------------------------------------------------------ batch evaluation
struct BatchScratch::Block {
  std::unique_ptr<std::byte[]> data;
  std::size_t size = 0, used = 0;
  std::size_t start = 0;  // offset of the first 64-byte aligned byte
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
  b.size = std::max<std::size_t>(
      {size, std::size_t{1} << 16, blocks_.empty() ? 0 : 2 * blocks_.back().size});
  // operator new[] aligns to __STDCPP_DEFAULT_NEW_ALIGNMENT__ only; over-allocate and align.
  b.data.reset(new std::byte[b.size + kAlign]);
  const std::size_t off =
      (kAlign - reinterpret_cast<std::uintptr_t>(b.data.get()) % kAlign) % kAlign;
  b.start = off;
  b.used = off + size;
  b.size += off;
  blocks_.push_back(std::move(b));
  block_ = blocks_.size() - 1;
  return blocks_.back().data.get() + off;
}

void BatchScratch::reset() {
  for (Block& b : blocks_) b.used = b.start;  // kept, emptied
  block_ = 0;
  memo_.clear();
  coords_.clear();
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

bool HeightNode::sharedIn(const HeightNode& c, const BatchScratch& s) {
  return s.shared_ && std::find(s.shared_->begin(), s.shared_->end(), &c) != s.shared_->end();
}

const HeightSample* HeightNode::sharedResult(const HeightNode& c, const PointSet& p,
                                             BatchScratch& s) {
  for (const BatchScratch::Memo& m : s.memo_)
    if (m.node == &c && m.set == p.id) return m.result;
  HeightSample* out = s.take<HeightSample>(p.n);
  c.evalPoints(p, out, s);
  s.memo_.push_back({&c, p.id, out});  // never written again: callers copy it or only read it
  return out;
}

void HeightNode::evalChild(const HeightNode& c, const PointSet& p, HeightSample* out,
                           BatchScratch& s) {
  if (!sharedIn(c, s)) {
    c.evalPoints(p, out, s);
    return;
  }
  const HeightSample* r = sharedResult(c, p, s);
  std::copy(r, r + p.n, out);
}

const HeightSample* HeightNode::viewChild(const HeightNode& c, const PointSet& p,
                                          BatchScratch& s) {
  if (sharedIn(c, s)) return sharedResult(c, p, s);
  HeightSample* out = s.take<HeightSample>(p.n);
  c.evalPoints(p, out, s);
  return out;
}

const double* HeightNode::soaPoints(const PointSet& p, BatchScratch& s) {
  for (const BatchScratch::Coords& c : s.coords_)
    if (c.set == p.id) return c.xyz;
  double* xyz = s.take<double>(3 * p.n);
  for (std::size_t i = 0; i < p.n; ++i) {
    xyz[i] = p.x[i].x;
    xyz[p.n + i] = p.x[i].y;
    xyz[2 * p.n + i] = p.x[i].z;
  }
  s.coords_.push_back({p.id, xyz});
  return xyz;
}

bool HeightNode::addPoints(const PointSet&, HeightSample*, bool, BatchScratch&) const {
  return false;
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
      auto it =
          std::find_if(count.begin(), count.end(), [c](const auto& e) { return e.first == c; });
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

NodePtr HeightNode::withoutDetailBelow(double, BandLimitMemo&) const {
  return nullptr;
}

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
void describeRec(const HeightNode& n, int depth, std::ostringstream& os) {
  os << std::string(static_cast<std::size_t>(2 * depth), ' ') << n.describe() << "\n";
  for (const HeightNode* c : n.children()) describeRec(*c, depth + 1, os);
}
}  // namespace

std::string describeGraph(const HeightNode& root) {
  std::ostringstream os;
  describeRec(root, 0, os);
  return os.str();
}

}  // namespace regolith::terrain
