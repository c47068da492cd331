// Shape-model base shapes: mesh -> a BVH -> exact rays from the centre -> Hermite tiles.
#include "regolith/terrain/shape_model.hpp"

#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>

#include <glm/geometric.hpp>

#include "regolith/terrain/error.hpp"

#include <algorithm>
#include <vector>

namespace regolith::terrain {

double meshRadiusAlong(const TriangleMesh& mesh, const glm::dvec3& w) {
  // Moller-Trumbore from the origin along w; the outermost crossing.
  double best = -1;
  for (const auto& t : mesh.triangles) {
    const glm::dvec3 a = mesh.vertices[t[0]], b = mesh.vertices[t[1]], c = mesh.vertices[t[2]];
    const glm::dvec3 e1 = b - a, e2 = c - a;
    const glm::dvec3 p = glm::cross(w, e2);
    const double det = glm::dot(e1, p);
    if (std::abs(det) < 1e-300) continue;
    const double inv = 1.0 / det;
    const glm::dvec3 s = -a;
    const double u = glm::dot(s, p) * inv;
    if (u < 0 || u > 1) continue;
    const glm::dvec3 q = glm::cross(s, e1);
    const double v = glm::dot(w, q) * inv;
    if (v < 0 || u + v > 1) continue;
    const double d = glm::dot(e2, q) * inv;
    if (d > best) best = d;
  }
  return best;
}

namespace {

// A bounding volume hierarchy over the mesh's triangles (median splits on the longest axis,
// up to 4 triangles a leaf), for exact rays from the body centre.
class TriangleBvh {
 public:
  explicit TriangleBvh(const TriangleMesh& m) : m_(m) {
    order_.resize(m.triangles.size());
    for (std::uint32_t i = 0; i < order_.size(); ++i) order_[i] = i;
    centroid_.resize(m.triangles.size());
    for (std::size_t i = 0; i < m.triangles.size(); ++i) {
      const auto& t = m.triangles[i];
      centroid_[i] = (m.vertices[t[0]] + m.vertices[t[1]] + m.vertices[t[2]]) / 3.0;
    }
    if (order_.empty()) throw Error("shape model: the mesh has no triangles");
    nodes_.reserve(order_.size());
    nodes_.emplace_back();
    build(0, 0, std::uint32_t(order_.size()));
  }

  // Every crossing of the ray from the origin along unit w (t > 0): the outermost one's
  // distance and triangle, and how many distinct crossings there are.
  struct Hits {
    double outer = -1;
    std::uint32_t triangle = 0;
    int crossings = 0;
  };
  Hits cast(const glm::dvec3& w) const {
    Hits h;
    double ts[16];
    int nt = 0;
    const glm::dvec3 inv(1.0 / w.x, 1.0 / w.y, 1.0 / w.z);
    std::uint32_t stack[64];
    int sp = 0;
    stack[sp++] = 0;
    while (sp > 0) {
      const Node& n = nodes_[stack[--sp]];
      if (!hitsBox(n, inv)) continue;
      if (n.count > 0) {
        for (std::uint32_t k = n.first; k < n.first + n.count; ++k) {
          const double t = intersect(order_[k], w);
          if (t <= 0) continue;
          // A ray through an edge or a vertex meets two or more triangles at one distance: one
          // crossing.
          bool seen = false;
          for (int q = 0; q < nt; ++q) seen = seen || std::abs(ts[q] - t) <= 1e-9 * t;
          if (!seen && nt < 16) ts[nt++] = t;
          if (t > h.outer) {
            h.outer = t;
            h.triangle = order_[k];
          }
        }
      } else {
        stack[sp++] = n.first;
        stack[sp++] = n.first + 1;
      }
    }
    h.crossings = nt;
    return h;
  }

  glm::dvec3 normal(std::uint32_t tri) const {
    const auto& t = m_.triangles[tri];
    const glm::dvec3 a = m_.vertices[t[0]], b = m_.vertices[t[1]], c = m_.vertices[t[2]];
    return glm::normalize(glm::cross(b - a, c - a));
  }

 private:
  struct Node {
    glm::dvec3 lo, hi;
    std::uint32_t first = 0, count = 0;  // leaf: triangles [first, first + count); inner: children first, first + 1
  };

  // Fills node `id` with the triangles [begin, end); an inner node's two children are allocated
  // together, so it names them by one index.
  void build(std::uint32_t id, std::uint32_t begin, std::uint32_t end) {
    glm::dvec3 lo(std::numeric_limits<double>::infinity()), hi(-lo), clo = lo, chi = hi;
    for (std::uint32_t k = begin; k < end; ++k) {
      const auto& t = m_.triangles[order_[k]];
      for (int v = 0; v < 3; ++v) {
        lo = glm::min(lo, m_.vertices[t[v]]);
        hi = glm::max(hi, m_.vertices[t[v]]);
      }
      clo = glm::min(clo, centroid_[order_[k]]);
      chi = glm::max(chi, centroid_[order_[k]]);
    }
    const double pad = 1e-9 * std::max(glm::length(hi - lo), 1e-300);
    nodes_[id].lo = lo - pad;
    nodes_[id].hi = hi + pad;
    if (end - begin <= 4) {
      nodes_[id].first = begin;
      nodes_[id].count = end - begin;
      return;
    }
    const glm::dvec3 ext = chi - clo;
    const int axis = ext.x >= ext.y && ext.x >= ext.z ? 0 : ext.y >= ext.z ? 1 : 2;
    const std::uint32_t mid = begin + (end - begin) / 2;
    std::nth_element(order_.begin() + begin, order_.begin() + mid, order_.begin() + end,
                     [&](std::uint32_t a, std::uint32_t b) { return centroid_[a][axis] < centroid_[b][axis]; });
    const std::uint32_t c = std::uint32_t(nodes_.size());
    nodes_.emplace_back();
    nodes_.emplace_back();
    nodes_[id].first = c;
    nodes_[id].count = 0;
    build(c, begin, mid);
    build(c + 1, mid, end);
  }

  bool hitsBox(const Node& n, const glm::dvec3& inv) const {
    // Slab test for the ray from the origin, t in (0, inf).
    double t0 = 0, t1 = std::numeric_limits<double>::infinity();
    for (int a = 0; a < 3; ++a) {
      double ta = n.lo[a] * inv[a], tb = n.hi[a] * inv[a];
      if (ta > tb) std::swap(ta, tb);
      if (std::isnan(ta) || std::isnan(tb)) {  // w[a] = 0: inside the slab or never
        if (n.lo[a] > 0 || n.hi[a] < 0) return false;
        continue;
      }
      t0 = std::max(t0, ta);
      t1 = std::min(t1, tb);
    }
    return t0 <= t1;
  }

  // Moller-Trumbore from the origin along w; the distance, or -1.
  double intersect(std::uint32_t tri, const glm::dvec3& w) const {
    const auto& t = m_.triangles[tri];
    const glm::dvec3 a = m_.vertices[t[0]], b = m_.vertices[t[1]], c = m_.vertices[t[2]];
    const glm::dvec3 e1 = b - a, e2 = c - a;
    const glm::dvec3 p = glm::cross(w, e2);
    const double det = glm::dot(e1, p);
    if (std::abs(det) < 1e-300) return -1;
    const double inv = 1.0 / det;
    const glm::dvec3 s = -a;
    const double u = glm::dot(s, p) * inv;
    if (u < 0 || u > 1) return -1;
    const glm::dvec3 q = glm::cross(s, e1);
    const double v = glm::dot(w, q) * inv;
    if (v < 0 || u + v > 1) return -1;
    return glm::dot(e2, q) * inv;
  }

  const TriangleMesh& m_;
  std::vector<std::uint32_t> order_;
  std::vector<glm::dvec3> centroid_;
  std::vector<Node> nodes_;
};

// r0 along w, exactly: the outermost crossing of the ray from the centre with the mesh (a BVH),
// and grad_S r0 = r0 (w - n / (n . w)) from that triangle's normal. Counts the directions whose
// ray crosses the surface more than once (not star-shaped).
class MeshRays final : public HeightNode {
 public:
  MeshRays(const TriangleMesh& mesh, double rOuter, double rRef) : bvh_(mesh), rOuter_(rOuter), rRef_(rRef) {}

  HeightSample eval(const glm::dvec3& x) const override {
    const glm::dvec3 w = glm::normalize(x);
    const TriangleBvh::Hits h = bvh_.cast(w);
    ++rays_;
    if (h.outer <= 0) {
      ++failed_;  // no surface along this ray: reported by the caller
      return {-rRef_, glm::dvec3(0.0)};
    }
    if (h.crossings > 1) ++nonStar_;
    glm::dvec3 n = bvh_.normal(h.triangle);
    if (glm::dot(n, w) < 0) n = -n;  // outward along the ray, whatever the winding
    const double nw = glm::dot(n, w);
    glm::dvec3 gradS(0.0);
    if (nw > 0.05) gradS = h.outer * (w - n / nw);  // beyond ~87 degrees the radial model breaks
    return {h.outer - rRef_, gradS};
  }
  double maxAbsHeight() const override { return rOuter_; }
  double maxGradient() const override { return 20.0 * rOuter_; }
  std::string describe() const override { return "shape model rays"; }
  NodeSpec spec() const override { return {}; }

  std::size_t rays() const { return rays_; }
  std::size_t nonStar() const { return nonStar_; }
  std::size_t failed() const { return failed_; }

 private:
  TriangleBvh bvh_;
  double rOuter_, rRef_;
  mutable std::atomic<std::size_t> rays_{0}, nonStar_{0}, failed_{0};
};

class MeshShape final : public BaseShape {
 public:
  MeshShape(std::vector<HermiteTile> tiles, int level, double rRef)
      : tiles_(std::move(tiles)), level_(level), rRef_(rRef) {
    minR_ = std::numeric_limits<double>::infinity();
    maxR_ = 0;
    double slope = 0;
    for (const auto& t : tiles_) {
      minR_ = std::min(minR_, rRef_ + t.minHeight);
      maxR_ = std::max(maxR_, rRef_ + t.maxHeight);
      slope = std::max(slope, t.maxSlopeRad * rRef_);
    }
    slope_ = slope / minR_;
  }
  double radius(const glm::dvec3& w, glm::dvec3* g) const override {
    const Projection pr = tiles_.front().projection;
    const TileKey key = tileContaining(pr, w, level_);
    const std::size_t per = std::size_t(1) << level_;
    const HermiteTile& t = tiles_[(std::size_t(key.face) * per + key.y) * per + key.x];
    const SurfaceSample s =
        sampleSurface(t, SampleMethod::Hermite, key.tileCoord(projectOntoFace(pr, key.face, w)), rRef_);
    if (g) *g = s.gradS;
    return rRef_ + s.height;
  }
  double minRadius() const override { return minR_; }
  double maxRadius() const override { return maxR_; }
  double maxSlope() const override { return 1.25 * slope_; }  // margin between nodes

 private:
  std::vector<HermiteTile> tiles_;
  int level_;
  double rRef_, minR_, maxR_, slope_;
};

}  // namespace

std::unique_ptr<BaseShape> makeMeshShape(const ShapeDesc& desc, const ShapeModelOptions& opt,
                                         ShapeModelReport* report) {
  using clock = std::chrono::steady_clock;
  const auto t0 = clock::now();
  TriangleMesh mesh = loadMesh(desc.meshPath);
  double rmax = 0;
  for (auto& v : mesh.vertices) {
    v *= desc.meshScale;
    rmax = std::max(rmax, glm::length(v));
  }
  const double rRef = desc.radiusMeters;
  auto rays = std::make_shared<MeshRays>(mesh, rmax, rRef);
  const auto t1 = clock::now();
  TileBakeSettings s;
  s.N = opt.bakeN;
  s.pad = 2;
  s.projection = Projection::EquiAngular;
  s.twist = TwistMode::FiniteDifference;
  std::vector<HermiteTile> tiles;
  const std::uint32_t per = 1u << opt.bakeLevel;
  for (int f = 0; f < 6; ++f)
    for (std::uint32_t y = 0; y < per; ++y)
      for (std::uint32_t x = 0; x < per; ++x)
        tiles.push_back(bakeTile<float>(*rays, TileKey::make(f, opt.bakeLevel, x, y), s, rRef));
  const auto t2 = clock::now();
  const double nonStar = double(rays->nonStar()) / double(std::max<std::size_t>(rays->rays(), 1));
  if (rays->failed() > 0)
    throw Error(desc.meshPath + ": " + std::to_string(rays->failed()) +
                " rays from the body centre found no surface; the mesh must be closed and contain "
                "the origin (centre the shape on its centre of mass)");
  if (nonStar > opt.maxNonStarFraction)
    throw Error(desc.meshPath + ": the shape is not star-shaped about its centre: " +
                std::to_string(100.0 * nonStar) + " % of ray directions cross the surface more "
                "than once (allowed " + std::to_string(100.0 * opt.maxNonStarFraction) +
                " %); a radial heightfield cannot represent it");
  auto shape = std::make_unique<MeshShape>(std::move(tiles), opt.bakeLevel, rRef);
  if (report) {
    report->triangles = mesh.triangles.size();
    report->voxelMeters = 0;  // exact ray/mesh intersection: no voxels
    report->meanRadius = rRef;
    report->minRadius = shape->minRadius();
    report->maxRadius = shape->maxRadius();
    report->raysCast = rays->rays();
    report->nonStarFraction = nonStar;
    report->levelSetSeconds = std::chrono::duration<double>(t1 - t0).count();
    report->bakeSeconds = std::chrono::duration<double>(t2 - t1).count();
    report->bakeLevel = opt.bakeLevel;
    report->bakeN = opt.bakeN;
  }
  return shape;
}


}  // namespace regolith::terrain
