// Bodies: base shape + height graph, planet coordinates, queries and ray hits. See body.hpp.
#include "regolith/terrain/body.hpp"

#include <algorithm>
#include <cmath>
#include <list>
#include <mutex>
#include <numbers>
#include <random>
#include <unordered_map>

#include <GeographicLib/Geocentric.hpp>
#include <GeographicLib/Geodesic.hpp>
#include <GeographicLib/LocalCartesian.hpp>
#include <glm/geometric.hpp>
#include <tbb/parallel_for.h>

#include "regolith/terrain/error.hpp"
#include "regolith/terrain/shape_model.hpp"
#include "regolith/terrain/tile_store.hpp"

namespace regolith::terrain {

namespace {

// A bound of |full - lim| (Body::detailBound): the difference of the two graphs' height bounds
// (the layers' bounds add over octaves and classes, so it bounds what was left out), where the
// band limit's own constants (the means of what each layer left out, NodeSpec::leftOutMean) are
// counted twice: lim's bound holds |c| once, and what is left out is the dropped part minus c,
// up to its bound plus |c|. +10 %.
double detailBoundOf(const HeightNode& full, const HeightNode& lim) {
  // Every path to a constant counts (a layer summed twice adds its constant twice); a world's
  // graph has a few dozen paths.
  double means = 0;
  std::vector<const HeightNode*> todo{&lim};
  while (!todo.empty()) {
    const HeightNode* n = todo.back();
    todo.pop_back();
    const NodeSpec sp = n->spec();
    if (sp.kind == NodeSpec::Kind::Constant && sp.leftOutMean) means += std::abs(sp.constant);
    for (const HeightNode* c : n->children()) todo.push_back(c);
  }
  return 1.1 * (std::max(full.maxAbsHeight() - lim.maxAbsHeight(), 0.0) + 2.0 * means);
}

constexpr double kDeg = std::numbers::pi / 180.0;

class SphereShape final : public BaseShape {
 public:
  explicit SphereShape(double r) : r_(r) {}
  double radius(const glm::dvec3&, glm::dvec3* g) const override {
    if (g) *g = glm::dvec3(0.0);
    return r_;
  }
  void radii(const glm::dvec3*, std::size_t n, double* r, glm::dvec3* g) const override {
    std::fill(r, r + n, r_);
    std::fill(g, g + n, glm::dvec3(0.0));
  }
  double minRadius() const override { return r_; }
  double maxRadius() const override { return r_; }
  double maxSlope() const override { return 0.0; }

 private:
  double r_;
};

// Ellipsoid of revolution (docs/math.md 5): r0 = c / sqrt(1 - e^2 (1 - wz^2)),
// grad_S r0 = -kappa wz r0^3 (e_z - wz w), kappa = 1/c^2 - 1/a^2.
class EllipsoidShape final : public BaseShape {
 public:
  EllipsoidShape(double a, double f) : a_(a), c_(a * (1 - f)), e2_(f * (2 - f)) {
    kappa_ = 1.0 / (c_ * c_) - 1.0 / (a_ * a_);
  }
  double radius(const glm::dvec3& w, glm::dvec3* g) const override {
    const double r0 = c_ / std::sqrt(1.0 - e2_ * (1.0 - w.z * w.z));
    if (g) *g = -kappa_ * w.z * r0 * r0 * r0 * (glm::dvec3(0, 0, 1) - w.z * w);
    return r0;
  }
  // radius() per point: the same operations, the same bits, in a loop the compiler vectorises
  // (the constants in locals, no aliasing with the outputs, no branch).
  void radii(const glm::dvec3* w, std::size_t n, double* __restrict r, glm::dvec3* __restrict g) const override {
    const double c = c_, e2 = e2_, kappa = kappa_;
    for (std::size_t i = 0; i < n; ++i) {
      const glm::dvec3 wi = w[i];
      const double r0 = c / std::sqrt(1.0 - e2 * (1.0 - wi.z * wi.z));
      r[i] = r0;
      g[i] = -kappa * wi.z * r0 * r0 * r0 * (glm::dvec3(0, 0, 1) - wi.z * wi);
    }
  }
  double minRadius() const override { return c_; }
  double maxRadius() const override { return a_; }
  double maxSlope() const override { return 1.01 * (a_ - c_) / c_; }  // tan delta <= ~f

 private:
  double a_, c_, e2_, kappa_;
};

// A height graph evaluated through its scalar double path only (eval() per point, no SIMD float
// batch): tiles whose only difference from direct evaluation is interpolation and float storage.
class ScalarPath final : public HeightNode {
 public:
  explicit ScalarPath(NodePtr h) : h_(std::move(h)) {}
  HeightSample eval(const glm::dvec3& x) const override { return h_->eval(x); }
  double maxAbsHeight() const override { return h_->maxAbsHeight(); }
  double maxGradient() const override { return h_->maxGradient(); }
  std::string describe() const override { return h_->describe(); }
  NodeSpec spec() const override { return h_->spec(); }
  std::vector<const HeightNode*> children() const override { return h_->children(); }

 private:
  NodePtr h_;
};

// The tile function r(w) - R_ref = (r0(w) - R_ref) + h(w).
class TileFunction final : public HeightNode {
 public:
  TileFunction(const BaseShape& s, NodePtr h, double rRef) : s_(s), h_(std::move(h)), rRef_(rRef) {
    findShared();
  }
  HeightSample eval(const glm::dvec3& x) const override {
    const glm::dvec3 w = glm::normalize(x);
    glm::dvec3 g;
    const double r0 = s_.radius(w, &g);
    const HeightSample h = h_->eval(w);
    return {r0 - rRef_ + h.value, g + h.grad};
  }
  void evalPoints(const PointSet& p, HeightSample* out, BatchScratch& sc) const override {
    const std::size_t n = p.n;
    // The bake's points are unit vectors already (to an ulp): normalising them again would only
    // move them by an ulp, so only points off the sphere by more than that are divided. When none
    // is, the height graph sees the caller's own point set (no copy).
    const auto onSphere = [](double r2) { return std::abs(r2 - 1.0) <= 1e-15; };
    bool unit = true;
    for (std::size_t i = 0; i < n; ++i) unit = unit && onSphere(glm::dot(p.x[i], p.x[i]));
    const glm::dvec3* w = p.x;
    if (unit) {
      evalChild(*h_, p, out, sc);
    } else {
      glm::dvec3* wn = sc.take<glm::dvec3>(n);
      for (std::size_t i = 0; i < n; ++i) {
        const double r2 = glm::dot(p.x[i], p.x[i]);
        wn[i] = onSphere(r2) ? p.x[i] : p.x[i] / std::sqrt(r2);
      }
      evalChild(*h_, newPoints(wn, n, sc), out, sc);
      w = wn;
    }
    double* r0 = sc.take<double>(n);
    glm::dvec3* g = sc.take<glm::dvec3>(n);
    s_.radii(w, n, r0, g);
    for (std::size_t i = 0; i < n; ++i) {
      out[i].value += r0[i] - rRef_;
      out[i].grad += g[i];
    }
  }
  double maxAbsHeight() const override {
    return std::max(std::abs(s_.maxRadius() - rRef_), std::abs(s_.minRadius() - rRef_)) +
           h_->maxAbsHeight();
  }
  double maxGradient() const override { return s_.maxSlope() * s_.maxRadius() + h_->maxGradient(); }
  std::string describe() const override { return "body radius - reference radius"; }
  NodeSpec spec() const override { return {}; }
  std::vector<const HeightNode*> children() const override { return {h_.get()}; }

 private:
  const BaseShape& s_;
  NodePtr h_;
  double rRef_;
};

double normLon(double lon) {
  double l = std::fmod(lon + 180.0, 360.0);
  if (l < 0) l += 360.0;
  return l - 180.0;
}

}  // namespace

std::unique_ptr<BaseShape> makeSphereShape(double r) {
  requireAbove("sphere radius", r, 0.0);
  return std::make_unique<SphereShape>(r);
}
std::unique_ptr<BaseShape> makeEllipsoidShape(double a, double f) {
  requireAbove("ellipsoid equatorial radius", a, 0.0);
  requireRange("ellipsoid flattening", f, 0.0, 0.5);
  return std::make_unique<EllipsoidShape>(a, f);
}

struct Body::Impl {
  GeographicLib::Geocentric geo;
  GeographicLib::Geodesic geod;
  mutable std::mutex mu;
  mutable std::list<std::uint64_t> lru;  // front = most recent
  struct Entry {
    std::shared_ptr<const HermiteTile> tile;
    std::list<std::uint64_t>::iterator pos;
  };
  mutable std::unordered_map<std::uint64_t, Entry> cache;
  mutable std::size_t bytes = 0;
  std::shared_ptr<const TileStore> store;  // attachStore(); read under mu
  // Bake scratches, one per bake in flight (a pool, not per thread: a thread waiting inside one
  // bake's parallel loop may run another bake).
  mutable std::mutex scratchMu;
  mutable std::vector<std::unique_ptr<TileBakeScratch>> scratches;
  Impl(double a, double f) : geo(a, f), geod(a, f) {}

  // Runs fn(scratch) with a scratch taken from the pool and returned to it.
  template <class Fn>
  auto withScratch(Fn&& fn) const {
    std::unique_ptr<TileBakeScratch> sc;
    {
      const std::lock_guard<std::mutex> lock(scratchMu);
      if (!scratches.empty()) {
        sc = std::move(scratches.back());
        scratches.pop_back();
      }
    }
    if (!sc) sc = std::make_unique<TileBakeScratch>();
    struct Return {
      const Impl& impl;
      std::unique_ptr<TileBakeScratch>& sc;
      ~Return() {
        const std::lock_guard<std::mutex> lock(impl.scratchMu);
        impl.scratches.push_back(std::move(sc));
      }
    } ret{*this, sc};
    return fn(*sc);
  }
  HermiteTile bake(const HeightNode& f, const TileKey& key, const TileBakeSettings& s,
                   double rRef) const {
    return withScratch([&](TileBakeScratch& sc) { return terrain::bakeTile<float>(f, key, s, rRef, sc); });
  }
  // The cached tile, or nullptr (never bakes or reads); hasStore: whether a store is attached.
  std::shared_ptr<const HermiteTile> cached(std::uint64_t id, bool& hasStore) const {
    std::lock_guard<std::mutex> lk(mu);
    hasStore = store != nullptr;
    auto it = cache.find(id);
    return it == cache.end() ? nullptr : it->second.tile;
  }
};

Body::Body(WorldDesc desc, BodyOptions opt) : desc_(std::move(desc)), opt_(opt) {
  const ShapeDesc& sd = desc_.shape;
  double geoA = sd.radiusMeters, geoF = 0.0;
  switch (sd.kind) {
    case ShapeKind::Sphere: shape_ = makeSphereShape(sd.radiusMeters); break;
    case ShapeKind::Ellipsoid:
      shape_ = makeEllipsoidShape(sd.equatorialMeters, sd.flattening);
      geoA = sd.equatorialMeters;
      geoF = sd.flattening;
      break;
    case ShapeKind::Sh: shape_ = makeShShape(sd); break;
    case ShapeKind::Mesh:
      shapeReport_.emplace();
      shape_ = makeMeshShape(sd, ShapeModelOptions{}, &*shapeReport_);
      break;
  }
  rRef_ = sd.referenceRadius();
  if (!desc_.height) desc_.height = makeConstant(0.0);
  tileFn_ = std::make_shared<TileFunction>(*shape_, desc_.height, rRef_);
  // Band-limited tile functions, one per level (docs/streaming.md): a level-L tile holds what
  // its texels can carry (HeightNode::withoutDetailBelow). The texel is taken at its smallest
  // (the face corners: 0.943 x the centre spacing in both projections), so nothing a tile can
  // resolve is dropped.
  for (int L = 0; L <= kMaxTileLevel; ++L) {
    const NodePtr lim = desc_.bandLimit ? bandLimit(desc_.height, levelTexel(L)) : desc_.height;
    levelFn_[L] = lim == desc_.height ? tileFn_ : std::make_shared<TileFunction>(*shape_, lim, rRef_);
    levelHeight_[L] = lim;
    detail_[L] = lim == desc_.height ? 0.0 : detailBoundOf(*desc_.height, *lim);
  }
  impl_ = std::make_unique<Impl>(geoA, geoF);
  queryLevel_ = opt.queryLevel >= 0 ? opt.queryLevel : std::min(desc_.maxLevel, 12);
  requireRange("query level", queryLevel_, 0, kMaxTileLevel);

  // Slope bound for safe ray steps (docs/math.md 7): the analytic bound of each layer is rigorous but
  // can be very loose (ridged feedback), so it is capped at 3x the largest slope seen over 8192
  // directions (a statistical bound; tests check ray hits against height queries).
  const double analytic = tileFn_->maxGradient();
  std::mt19937_64 rng(0x5EED);
  std::normal_distribution<double> nd;
  double seen = 0;
  for (int i = 0; i < 8192; ++i) {
    const glm::dvec3 w = glm::normalize(glm::dvec3(nd(rng), nd(rng), nd(rng)));
    const HeightSample s = tileFn_->eval(w);
    seen = std::max(seen, glm::length(s.grad - glm::dot(s.grad, w) * w));
  }
  slopeBound_ = std::min(analytic, 3.0 * seen) / minRadius();
}

Body::~Body() = default;

double Body::levelTexel(int level) const {
  const double centre = desc_.tiles.projection == Projection::Gnomonic ? 2.0 : std::numbers::pi / 2;
  return 0.943 * centre / std::ldexp(1.0, level) / (desc_.tiles.N - 1);
}

NodePtr Body::levelHeight(int level) const {
  requireRange("tile level", level, 0, kMaxTileLevel);
  return levelHeight_[level];
}

double Body::minRadius() const {
  return std::max(shape_->minRadius() - desc_.height->maxAbsHeight(), 1e-3 * shape_->minRadius());
}
double Body::maxRadius() const { return shape_->maxRadius() + desc_.height->maxAbsHeight(); }

glm::dvec3 Body::geodeticToBody(double lat, double lon, double h) const {
  double x, y, z;
  impl_->geo.Forward(lat, lon, h, x, y, z);
  return {x, y, z};
}

void Body::bodyToGeodetic(const glm::dvec3& p, double& lat, double& lon, double& h) const {
  impl_->geo.Reverse(p.x, p.y, p.z, lat, lon, h);
  lon = normLon(lon);
}

glm::dvec3 Body::bodyToEnu(double lat0, double lon0, double h0, const glm::dvec3& p) const {
  const GeographicLib::LocalCartesian lc(lat0, lon0, h0, impl_->geo);
  double lat, lon, h, e, n, u;
  impl_->geo.Reverse(p.x, p.y, p.z, lat, lon, h);
  lc.Forward(lat, lon, h, e, n, u);
  return {e, n, u};
}

glm::dvec3 Body::enuToBody(double lat0, double lon0, double h0, const glm::dvec3& enu) const {
  const GeographicLib::LocalCartesian lc(lat0, lon0, h0, impl_->geo);
  double lat, lon, h;
  lc.Reverse(enu.x, enu.y, enu.z, lat, lon, h);
  return geodeticToBody(lat, lon, h);
}

glm::dmat3 Body::enuFrame(double lat, double lon) const {
  // GeographicLib's local-frame rotation: geocentric = M enu, M row-major; its columns are
  // east, north and up at the point.
  std::vector<double> M(9);
  double x, y, z;
  impl_->geo.Forward(lat, lon, 0.0, x, y, z, M);
  return glm::dmat3(glm::dvec3(M[0], M[3], M[6]), glm::dvec3(M[1], M[4], M[7]),
                    glm::dvec3(M[2], M[5], M[8]));
}

Body::GeodesicPath Body::geodesic(double lat1, double lon1, double lat2, double lon2) const {
  requireRange("latitude", lat1, -90.0, 90.0);
  requireRange("latitude", lat2, -90.0, 90.0);
  GeodesicPath g{};
  impl_->geod.Inverse(lat1, lon1, lat2, lon2, g.distanceMeters, g.azimuth1Deg, g.azimuth2Deg);
  return g;
}

void Body::geodesicDirect(double lat, double lon, double azi, double dist, double& lat2,
                          double& lon2) const {
  requireRange("latitude", lat, -90.0, 90.0);
  impl_->geod.Direct(lat, lon, azi, dist, lat2, lon2);
  lon2 = normLon(lon2);
}

glm::dvec3 Body::directionAt(double lat, double lon) const {
  return glm::normalize(geodeticToBody(lat, lon, 0.0));
}

namespace {
bool radialAltitudes(ShapeKind k) { return k == ShapeKind::Mesh || k == ShapeKind::Sh; }
}  // namespace

glm::dvec3 Body::positionAt(double lat, double lon, double alt) const {
  if (!radialAltitudes(desc_.shape.kind)) return geodeticToBody(lat, lon, alt);
  const glm::dvec3 w = directionAt(lat, lon);
  return (shape_->radius(w, nullptr) + alt) * w;
}

void Body::altitudeOf(const glm::dvec3& p, double& lat, double& lon, double& alt) const {
  bodyToGeodetic(p, lat, lon, alt);
  if (!radialAltitudes(desc_.shape.kind)) return;
  const double r = glm::length(p);
  alt = r > 0 ? r - shape_->radius(p / r, nullptr) : -shape_->minRadius();
}

double Body::radiusAt(const glm::dvec3& w, const Source& src, glm::dvec3* gradS, int* level,
                      bool cellOk) const {
  if (src.reference) {
    glm::dvec3 g0;
    const double r0 = shape_->radius(w, &g0);
    // Source::direct(): the full graph; Source::function(L): what the level-L tiles hold.
    const HeightSample h = (src.level >= 0 ? *levelHeight(src.level) : *desc_.height).eval(w);
    if (gradS) *gradS = g0 + (h.grad - glm::dot(h.grad, w) * w);
    if (level) *level = src.level >= 0 ? src.level : -1;
    return r0 + h.value;
  }
  const int L = src.level >= 0 ? src.level : queryLevel_;
  const Projection pr = desc_.tiles.projection;
  const TileKey key = tileContaining(pr, w, L);
  const glm::dvec2 st = key.tileCoord(projectOntoFace(pr, key.face, w));
  SurfaceSample s;
  bool hasStore = false;
  std::shared_ptr<const HermiteTile> t = impl_->cached(key.pack(), hasStore);
  if (!t && cellOk && src.method == SampleMethod::Hermite && !hasStore) {
    // A tile nobody has asked for: bake only the query's cell (docs/architecture.md).
    s = sampleSurfaceCell(bakeCell(key, st), st, rRef_);
  } else {
    if (!t) t = tile(key);
    s = sampleSurface(*t, src.method, st, rRef_);
  }
  if (gradS) *gradS = s.gradS;
  if (level) *level = L;
  return rRef_ + s.height;
}

SurfacePoint Body::finish(const glm::dvec3& w, double r, const glm::dvec3& gradSr, int level) const {
  SurfacePoint p;
  p.direction = w;
  p.radiusMeters = r;
  p.position = r * w;
  p.normal = radialNormal(w, r, gradSr);
  glm::dvec3 g0;
  const double r0 = shape_->radius(w, &g0);
  p.heightMeters = r - r0;
  const glm::dvec3 n0 = radialNormal(w, r0, g0);
  p.slopeDeg = std::acos(std::clamp(glm::dot(p.normal, n0), -1.0, 1.0)) / kDeg;
  bodyToGeodetic(p.position, p.latDeg, p.lonDeg, p.geodeticHeightMeters);
  p.level = level;
  return p;
}

SurfacePoint Body::surfaceAt(const glm::dvec3& direction, const Source& src) const {
  const double len = glm::length(direction);
  if (!(len > 0) || !std::isfinite(len)) throw Error("query direction must be finite and non-zero");
  const glm::dvec3 w = direction / len;
  glm::dvec3 g;
  int level;
  const double r = radiusAt(w, src, &g, &level, true);
  return finish(w, r, g, level);
}

SurfacePoint Body::surfaceAtLatLon(double lat, double lon, const Source& src) const {
  requireRange("latitude", lat, -90.0, 90.0);
  requireFinite("longitude", lon);
  return surfaceAt(directionAt(lat, normLon(lon)), src);
}

std::optional<RayHit> Body::raycast(const glm::dvec3& o, const glm::dvec3& dir, const Source& src,
                                    double maxDistance, const MarchRule& rule) const {
  for (int k = 0; k < 3; ++k) {
    requireFinite("ray origin", o[k]);
    requireFinite("ray direction", dir[k]);
  }
  const double len = glm::length(dir);
  if (!(len > 0)) throw Error("ray direction must be non-zero");
  requireRange("march steps", rule.maxSteps, 1, 10000000);
  const glm::dvec3 d = dir / len;
  const double rmax = maxRadius() * (1 + 1e-9);
  // Entry into the bounding sphere.
  const double b = glm::dot(o, d), c = glm::dot(o, o) - rmax * rmax;
  const double disc = b * b - c;
  if (disc < 0) return std::nullopt;
  const double sq = std::sqrt(disc);
  const double t1 = std::min(-b + sq, maxDistance);
  if (t1 < 0) return std::nullopt;
  double t = std::max(-b - sq, 0.0);
  // Tiles interpolate the function: allow a margin over the function's slope bound.
  const double m = rule.slope > 0 ? rule.slope : slopeBound_ * (src.reference ? 1.0 : 1.25);
  const double lambda = std::sqrt(1.0 + m * m);
  const bool sea = rule.withSea && desc_.seaLevelMeters.has_value();
  RayHit hit;
  // The radial gap at distance s along the ray, of the terrain or (withSea) of the upper envelope
  // of terrain and sea; wd = w.d there.
  auto gapAt = [&](double s, double* wd) {
    const glm::dvec3 X = o + s * d;
    const double rho = glm::length(X);
    const glm::dvec3 w = rho > 0 ? X / rho : -d;
    if (wd) *wd = glm::dot(w, d);
    const double r = radiusAt(w, src, nullptr, nullptr);
    ++hit.steps;
    return rho - (sea ? std::max(r, seaRadius(w)) : r);
  };
  auto hitAt = [&](double s) {
    const glm::dvec3 X = o + s * d;
    const glm::dvec3 w = glm::length(X) > 0 ? glm::normalize(X) : -d;
    glm::dvec3 g;
    int level;
    const double r = radiusAt(w, src, &g, &level);
    hit.distance = s;
    hit.surface = finish(w, r, g, level);
    return hit;
  };
  auto inside = [&](double s) {
    hitAt(s);
    hit.startedInside = true;
    hit.distance = 0;
    return hit;
  };
  if (rule.footprint > 0) {
    // The raymarcher's march (shaders/raymarch.glsl), step for step: over-relaxed safe steps with
    // the bound along the ray, taken back when they may have jumped a crossing; stop within the
    // footprint; refine by a probe and false position; out of steps, the last point.
    double omega = std::max(rule.relaxation, 1.0), tPrev = t, rPrev = 0, step = 0, gPrev = 0;
    for (int i = 0; i < rule.maxSteps; ++i) {
      double wd;
      const double g = gapAt(t, &wd);
      if (i == 0 && g < 0) return t == 0 ? inside(0) : hitAt(t);
      const double back = std::min(lambda, std::max(m + (g >= 0 ? wd : -wd), 1e-6));
      if (i > 0 && omega > 1 && std::abs(g) / back + rPrev < step) {
        omega = 1;
        step = rPrev;
        t = tPrev + step;
        continue;
      }
      const double eps = std::max(t * rule.footprint, 1e-3);
      if (g < eps) {
        // Bracket [ta, tb] with gap ga >= 0 > gb, then false position with the Illinois rule
        // (halve the value at the end that stayed twice), keeping the outer point.
        double ta = g < 0 ? tPrev : t, ga = g < 0 ? gPrev : g, tb = g < 0 ? t : t + 4 * g, gb = g;
        if (g == 0) return hitAt(t);
        if (g > 0) {
          gb = gapAt(tb, nullptr);
          if (gb >= 0) return hitAt(t);
        }
        const double width = eps * MarchRule::kRefineWidth;
        double gaTrue = ga, gbTrue = gb;
        // Done when the outer end is within the width of the root, by the secant of the true
        // values over the bracket.
        auto close = [&] { return gaTrue * (tb - ta) <= width * (gaTrue - gbTrue); };
        if (close()) return hitAt(ta);
        int side = -1;
        for (int k = 0; k < MarchRule::kRefineMax; ++k) {
          const double tm = ta + ga * (tb - ta) / (ga - gb);
          const double gm = gapAt(tm, nullptr);
          if (gm >= 0) {
            ta = tm;
            ga = gaTrue = gm;
            if (side == 0) gb *= 0.5;
            side = 0;
          } else {
            tb = tm;
            gb = gbTrue = gm;
            if (side == 1) ga *= 0.5;
            side = 1;
          }
          if (close()) break;
        }
        return hitAt(ta);
      }
      if (m - wd <= 0) return std::nullopt;  // rising away faster than any slope
      tPrev = t;
      gPrev = g;
      rPrev = g / std::min(lambda, m - wd);
      step = omega * rPrev;
      t += step;
      if (t > t1) return std::nullopt;
      if (i == rule.maxSteps - 1) return hitAt(tPrev);
    }
    return std::nullopt;
  }
  const double tol = std::max(1e-6, 1e-12 * rmax);  // metres of radial height
  for (int step = 0; step < rule.maxSteps; ++step) {
    if (t > t1) return std::nullopt;
    const glm::dvec3 X = o + t * d;
    const double rho = glm::length(X);
    if (rho <= 0) {  // exactly at the centre: inside
      hit.startedInside = true;
      hit.distance = 0;
      hit.steps = step;
      hit.surface = surfaceAt(d, src);
      return hit;
    }
    const glm::dvec3 w = X / rho;
    glm::dvec3 g;
    int level;
    const double r = radiusAt(w, src, &g, &level);
    const double gap = rho - (sea ? std::max(r, seaRadius(w)) : r);
    ++hit.steps;
    if (gap < 0 && step == 0 && t == 0) {
      hit.startedInside = true;
      hit.distance = 0;
      hit.surface = finish(w, r, g, level);
      return hit;
    }
    if (gap <= tol) {
      // Newton polish inside [t - step, t] is unnecessary: safe steps never cross the surface,
      // so gap in (-rounding, tol] and the point is within tol / cos(theta) of the hit.
      hit.distance = t;
      hit.surface = finish(w, r, g, level);
      return hit;
    }
    t += gap / lambda;
  }
  return std::nullopt;
}

double Body::seaRadius(const glm::dvec3& w) const {
  if (!desc_.seaLevelMeters) return 0.0;
  const ShapeDesc& sd = desc_.shape;
  const bool ell = sd.kind == ShapeKind::Ellipsoid;
  const double a = ell ? sd.equatorialMeters : rRef_, c = ell ? a * (1.0 - sd.flattening) : rRef_;
  const double sa = a + *desc_.seaLevelMeters, sc = c + *desc_.seaLevelMeters;
  return 1.0 / std::sqrt((w.x * w.x + w.y * w.y) / (sa * sa) + w.z * w.z / (sc * sc));
}

void Body::surfaceBatch(const glm::dvec3* dirs, std::size_t n, const Source& src,
                        SurfacePoint* out) const {
  if (src.reference || src.method != SampleMethod::Hermite) {
    tbb::parallel_for(std::size_t(0), n, [&](std::size_t i) { out[i] = surfaceAt(dirs[i], src); });
    return;
  }
  // Queries grouped by tile: a tile holding more queries than its bake costs in cells is baked
  // whole first (into the cache, where surfaceAt finds it); the others bake their cells
  // (Body::bakeCell). Either way the same nodes and the same blend, so the answers are the same
  // bits whichever way a query goes (and if the cache's budget evicts a tile again).
  const int L = src.level >= 0 ? src.level : queryLevel_;
  requireRange("tile level", L, 0, kMaxTileLevel);
  const Projection pr = desc_.tiles.projection;
  std::vector<std::uint64_t> keys(n);
  tbb::parallel_for(std::size_t(0), n, [&](std::size_t i) {
    const double len = glm::length(dirs[i]);
    if (!(len > 0) || !std::isfinite(len)) throw Error("query direction must be finite and non-zero");
    keys[i] = tileContaining(pr, dirs[i] / len, L).pack();
  });
  std::unordered_map<std::uint64_t, std::size_t> count;
  for (const auto k : keys) ++count[k];
  const int ext = desc_.tiles.pad + (desc_.tiles.twist == TwistMode::FiniteDifference ? 1 : 0);
  const double tileCost = std::pow(desc_.tiles.N + 2.0 * ext, 2), cellCost = 36.0;
  std::vector<std::uint64_t> whole;
  for (const auto& [k, c] : count)
    if (double(c) * cellCost > tileCost) whole.push_back(k);
  tbb::parallel_for(std::size_t(0), whole.size(), [&](std::size_t i) { (void)tile(TileKey::unpack(whole[i])); });
  tbb::parallel_for(std::size_t(0), n, [&](std::size_t i) { out[i] = surfaceAt(dirs[i], src); });
}

void Body::raycastBatch(const glm::dvec3* o, const glm::dvec3* d, std::size_t n, const Source& src,
                        std::optional<RayHit>* out, const MarchRule& rule) const {
  tbb::parallel_for(std::size_t(0), n,
                    [&](std::size_t i) { out[i] = raycast(o[i], d[i], src, 1e300, rule); });
}

HermiteTile Body::bakeTile(const TileKey& key) const { return bakeTile(key, desc_.bandLimit); }

TileCell Body::bakeCell(const TileKey& key, glm::dvec2 st) const {
  const glm::ivec2 c = cellOf(desc_.tiles.N, st);
  TileBakeSettings s = desc_.tiles;
  return impl_->withScratch([&](TileBakeScratch& sc) {
    return bakeTileCell(*levelFn_[key.level], key, s, c.x, c.y, rRef_, sc);
  });
}

HermiteTile Body::bakeTile(const TileKey& key, bool bandLimited) const {
  TileBakeSettings s = desc_.tiles;
  s.threads = opt_.threads;
  return impl_->bake(bandLimited ? *levelFn_[key.level] : *tileFn_, key, s, rRef_);
}

HermiteTile Body::bakeTileOf(const NodePtr& height, const TileKey& key, int N, bool exact) const {
  if (!height) throw Error("bakeTileOf: the height graph is missing");
  TileBakeSettings s = desc_.tiles;
  s.N = N;
  s.threads = opt_.threads;
  const TileFunction f(*shape_, exact ? std::make_shared<ScalarPath>(height) : height, rRef_);
  return impl_->bake(f, key, s, rRef_);
}

double Body::detailBound(int level) const {
  requireRange("tile level", level, 0, kMaxTileLevel);
  return detail_[level];
}

const HeightNode& Body::tileFunction(int level) const {
  requireRange("tile level", level, 0, kMaxTileLevel);
  return *levelFn_[level];
}

std::shared_ptr<const HermiteTile> Body::tile(const TileKey& key) const {
  const std::uint64_t id = key.pack();
  {
    std::lock_guard<std::mutex> lk(impl_->mu);
    auto it = impl_->cache.find(id);
    if (it != impl_->cache.end()) {
      impl_->lru.splice(impl_->lru.begin(), impl_->lru, it->second.pos);
      return it->second.tile;
    }
  }
  std::shared_ptr<const TileStore> store;
  {
    std::lock_guard<std::mutex> lk(impl_->mu);
    store = impl_->store;
  }
  std::optional<HermiteTile> stored;
  if (store) stored = store->get(key);  // outside the lock; throws TileCorruptError if damaged
  auto t = std::make_shared<const HermiteTile>(stored ? std::move(*stored) : bakeTile(key));
  std::lock_guard<std::mutex> lk(impl_->mu);
  auto it = impl_->cache.find(id);
  if (it != impl_->cache.end()) return it->second.tile;  // another thread won the race
  impl_->lru.push_front(id);
  impl_->cache.emplace(id, Impl::Entry{t, impl_->lru.begin()});
  impl_->bytes += t->bytes();
  while (impl_->bytes > opt_.tileCacheBytes && impl_->lru.size() > 1) {
    const std::uint64_t victim = impl_->lru.back();
    impl_->lru.pop_back();
    auto v = impl_->cache.find(victim);
    impl_->bytes -= v->second.tile->bytes();
    impl_->cache.erase(v);  // callers holding the shared_ptr keep their tile alive
  }
  return t;
}

void Body::attachStore(std::shared_ptr<const TileStore> store) {
  if (store && store->meta().worldHash != worldHash(*this))
    throw Error("tile store " + store->path() + ": world hash " + hashHex(store->meta().worldHash) +
                " does not match this world's " + hashHex(worldHash(*this)));
  std::lock_guard<std::mutex> lk(impl_->mu);
  impl_->store = std::move(store);
  impl_->cache.clear();  // tiles baked before may differ in origin; drop them
  impl_->lru.clear();
  impl_->bytes = 0;
}

std::size_t Body::cachedBytes() const {
  std::lock_guard<std::mutex> lk(impl_->mu);
  return impl_->bytes;
}

bool Body::isCached(const TileKey& key) const {
  std::lock_guard<std::mutex> lk(impl_->mu);
  return impl_->cache.count(key.pack()) != 0;
}

}  // namespace regolith::terrain
