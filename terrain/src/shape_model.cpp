// Shape-model base shapes: mesh -> OpenVDB level set -> rays from the centre -> Hermite tiles.
#include "regolith/terrain/shape_model.hpp"

#include <atomic>
#include <chrono>
#include <cmath>
#include <limits>

#include <glm/geometric.hpp>

#include "regolith/terrain/error.hpp"

#ifdef REGOLITH_HAS_OPENVDB
#include <openvdb/openvdb.h>
#include <openvdb/tools/Interpolation.h>
#include <openvdb/tools/MeshToVolume.h>
#endif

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

#ifdef REGOLITH_HAS_OPENVDB

namespace {

using Sampler = openvdb::tools::GridSampler<openvdb::FloatGrid::ConstAccessor,
                                            openvdb::tools::BoxSampler>;

// r0 along w by stepping the signed distance inward from the bounding radius (steps of |sdf|
// never pass a crossing), then bisection; continues inward to count further crossings.
class LevelSetRays final : public HeightNode {
 public:
  LevelSetRays(openvdb::FloatGrid::Ptr g, double voxel, double rOuter, double rRef)
      : grid_(std::move(g)), voxel_(voxel), rOuter_(rOuter), rRef_(rRef) {}

  HeightSample eval(const glm::dvec3& x) const override {
    const glm::dvec3 w = glm::normalize(x);
    const openvdb::FloatGrid::ConstAccessor acc = grid_->getConstAccessor();  // the sampler keeps a reference
    Sampler smp(acc, grid_->transform());
    auto sdf = [&](double r) {
      const glm::dvec3 p = r * w;
      return double(smp.wsSample(openvdb::Vec3R(p.x, p.y, p.z)));
    };
    const double minStep = 0.25 * voxel_;
    double r = rOuter_, v = sdf(r);
    double r0 = -1;
    while (r > 0) {
      const double rn = r - std::max(std::abs(v), minStep);
      const double vn = sdf(std::max(rn, 0.0));
      if (vn <= 0) {  // crossing in [rn, r]
        double lo = std::max(rn, 0.0), hi = r;
        for (int i = 0; i < 40; ++i) {
          const double mid = 0.5 * (lo + hi);
          (sdf(mid) > 0 ? lo : hi) = mid;
        }
        r0 = 0.5 * (lo + hi);
        break;
      }
      r = rn;
      v = vn;
    }
    ++rays_;
    if (r0 <= 0) {
      ++failed_;
      r0 = voxel_;  // no surface along this ray: degenerate, reported by the caller
    }
    // Further crossings inward (inside -> outside -> inside ...)?
    double ri = r0 - voxel_;
    bool inside = true;
    int crossings = 1;
    while (ri > voxel_) {
      const double vi = sdf(ri);
      if ((vi > 0) == inside) {
        inside = !inside;
        ++crossings;
      }
      ri -= std::max(std::abs(vi), 0.5 * voxel_);
    }
    if (crossings > 1) ++nonStar_;
    // grad_S r0 = r0 (w - n / (n . w)) from the level set's normal at the hit.
    const glm::dvec3 p = r0 * w;
    glm::dvec3 n;
    // Central differences over 2 voxels: the gradient of a trilinear field jumps at voxel faces,
    // and a half-voxel stencil shows those jumps as terraces in the shading.
    const double h = 2.0 * voxel_;
    for (int a = 0; a < 3; ++a) {
      glm::dvec3 e(0.0);
      e[a] = h;
      const glm::dvec3 pp = p + e, pm = p - e;
      n[a] = smp.wsSample(openvdb::Vec3R(pp.x, pp.y, pp.z)) -
             smp.wsSample(openvdb::Vec3R(pm.x, pm.y, pm.z));
    }
    const double nl = glm::length(n);
    glm::dvec3 gradS(0.0);
    if (nl > 0) {
      n /= nl;
      const double nw = glm::dot(n, w);
      if (nw > 0.05) gradS = r0 * (w - n / nw);  // beyond ~87 degrees the radial model breaks
    }
    return {r0 - rRef_, gradS};
  }
  double maxAbsHeight() const override { return rOuter_; }
  double maxGradient() const override { return 20.0 * rOuter_; }
  std::string describe() const override { return "shape model rays"; }
  NodeSpec spec() const override { return {}; }

  std::size_t rays() const { return rays_; }
  std::size_t nonStar() const { return nonStar_; }
  std::size_t failed() const { return failed_; }

 private:
  openvdb::FloatGrid::Ptr grid_;
  double voxel_, rOuter_, rRef_;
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
  const double voxel = desc.meshVoxelMeters > 0 ? desc.meshVoxelMeters : rRef / 128.0;
  openvdb::initialize();
  auto xform = openvdb::math::Transform::createLinearTransform(voxel);
  std::vector<openvdb::Vec3s> pts;
  std::vector<openvdb::Vec3I> tris;
  pts.reserve(mesh.vertices.size());
  for (const auto& v : mesh.vertices) pts.emplace_back(float(v.x), float(v.y), float(v.z));
  for (const auto& t : mesh.triangles) tris.emplace_back(t[0], t[1], t[2]);
  auto grid = openvdb::tools::meshToLevelSet<openvdb::FloatGrid>(*xform, pts, tris, 3.0f);
  const auto t1 = clock::now();

  auto rays = std::make_shared<LevelSetRays>(grid, voxel, rmax + 4.0 * voxel, rRef);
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
    report->voxelMeters = voxel;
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

#else

std::unique_ptr<BaseShape> makeMeshShape(const ShapeDesc& desc, const ShapeModelOptions&,
                                         ShapeModelReport*) {
  throw Error(desc.meshPath + ": shape models need OpenVDB, which this build leaves out; "
              "reconfigure with -DREGOLITH_WITH_OPENVDB=ON");
}

#endif

}  // namespace regolith::terrain
