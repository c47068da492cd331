#pragma once
// A body: base shape r0(w) + height graph h(w), built from a WorldDesc, answering questions in
// planet coordinates. The surface is radial: x(w) = r(w) w with r = r0 + h.
//
// Heights. `heightMeters` is always the *radial* height above the reference surface,
// h_r = |X| - r0(X / |X|). For a sphere that is the geodetic height too; for an ellipsoid the
// geodetic height (along the ellipsoid normal, GeographicLib) differs by ~ h delta^2 / 2 (5.6 mm
// at 1 km on WGS84, docs/math.md 5); queries report both. A latitude/longitude query means the radial
// line through the reference-surface point at geodetic (lat, lon, 0).
//
// Angles: degrees at this API, radians inside. Longitudes are normalised to [-180, 180).
// Positions: double, metres, body frame (+Z polar axis, +X through longitude 0).
//
// Tiles. The tile function is r(w) - R_ref (the full radius, base shape included, relative to
// the reference radius) so the same tiles serve a sphere, an ellipsoid and a shape model; the
// tile height of a node minus r0 there is the terrain height. Queries and ray hits can use the
// tiles at a level (the same tiles the renderer samples) or direct evaluation (the reference).
#include <array>
#include <cstddef>
#include <memory>
#include <optional>
#include <vector>

#include <glm/mat3x3.hpp>
#include <glm/vec3.hpp>

#include "regolith/terrain/hermite_tile.hpp"
#include "regolith/terrain/samplers.hpp"
#include "regolith/terrain/world.hpp"

namespace regolith::terrain {

// The reference shape r0(w).
class TileStore;

class BaseShape {
 public:
  virtual ~BaseShape() = default;
  // r0 (metres) and grad_S r0 (metres per radian, tangent) at unit direction w.
  virtual double radius(const glm::dvec3& w, glm::dvec3* gradS) const = 0;
  // The same at n directions (r and gradS: n each), for batches; the default calls radius().
  virtual void radii(const glm::dvec3* w, std::size_t n, double* r, glm::dvec3* gradS) const {
    for (std::size_t i = 0; i < n; ++i) r[i] = radius(w[i], gradS + i);
  }
  virtual double minRadius() const = 0;
  virtual double maxRadius() const = 0;
  virtual double maxSlope() const = 0;  // bound of |grad_S r0| / r0
};

std::unique_ptr<BaseShape> makeSphereShape(double radius);
std::unique_ptr<BaseShape> makeEllipsoidShape(double a, double f);
struct ShapeDesc;
// r(w) = offset + scale f(w) of a spherical-harmonic expansion (sh.hpp); refuses a radius that
// reaches zero.
std::unique_ptr<BaseShape> makeShShape(const ShapeDesc& d);

// What building a shape-model base shape did (shape_model.hpp).
struct ShapeModelReport {
  std::size_t triangles = 0;
  double voxelMeters = 0;  // 0: shapes are cast exactly (no level set)
  double meanRadius = 0, minRadius = 0, maxRadius = 0;
  std::size_t raysCast = 0;
  double nonStarFraction = 0;   // fraction of ray directions that cross the surface > once
  double levelSetSeconds = 0, bakeSeconds = 0;  // levelSetSeconds: loading the mesh and its BVH
  int bakeLevel = 0, bakeN = 0;
};

// Where a query's surface comes from.
struct Source {
  bool reference = false;  // direct evaluation of the height graph
  int level = -1;          // tile level (-1: the world's default query level); with reference:
                           // the band-limited function the level's tiles hold (-1: full graph)
  SampleMethod method = SampleMethod::Hermite;
  static Source direct() { return {true, -1, SampleMethod::Hermite}; }
  // Direct evaluation of what the level's tiles hold (Body::tileFunction): the function a tile
  // interpolates, for interpolation error apart from band-limit truncation.
  static Source function(int level) { return {true, level, SampleMethod::Hermite}; }
  static Source tiles(int level, SampleMethod m = SampleMethod::Hermite) { return {false, level, m}; }
};

// How a ray march steps and stops. The default is the exact query (safe steps with the body's
// slope bound, stopping at 1e-6 m of radial height, 200 000 steps). A footprint > 0 marches as the
// raymarcher does (shaders/raymarch.glsl), step for step: over-relaxed safe steps bounded along
// the ray, stopping once the gap is below max(t footprint, 1 mm), a probe 4 gaps ahead and
// false position (Illinois) until the outer end is within kRefineWidth of that tolerance of the
// root, by the secant of the bracket's true values (at most
// kRefineMax passes), and, out of steps inside the shell, the last point as the hit. The renderer
// passes both constants to the shader. The report's CPU
// reference uses it with the renderer's own slope bound, so that it stops where the GPU methods
// stop.
struct MarchRule {
  static constexpr int kRefineMax = 10;            // refinement passes at most
  static constexpr double kRefineWidth = 1.0 / 16;  // final distance to the root, in stopping tolerances
  double footprint = 0;  // stopping tolerance per metre of distance (hit fraction x pixel angle)
  int maxSteps = 200000;
  double slope = 0;       // the slope bound m (|grad_S r| / r); 0: the body's own
  double relaxation = 1;  // over-relaxation omega of the footprint march (the renderer's 1.6)
  // March the upper envelope of the terrain and the sea (the world's sea level over the base
  // ellipsoid, as the raymarcher does), so that land and sea are told apart at the same
  // tolerance. The hit's surface is still the terrain's; Body::seaRadius tells sea from land.
  bool withSea = false;
};

struct SurfacePoint {
  glm::dvec3 direction{0};  // unit w
  glm::dvec3 position{0};   // body frame, metres
  glm::dvec3 normal{0};     // unit outward
  double heightMeters = 0;  // radial, above r0
  double radiusMeters = 0;  // r = r0 + h
  double geodeticHeightMeters = 0;  // of `position`, along the ellipsoid normal
  double latDeg = 0, lonDeg = 0;    // geodetic latitude/longitude of `position`
  double slopeDeg = 0;      // angle between the normal and the reference surface's normal
  int level = -1;           // tile level used (-1: reference)
};

struct RayHit {
  double distance = 0;      // metres along the unit direction
  SurfacePoint surface;
  int steps = 0;            // height evaluations
  bool startedInside = false;  // the origin was below the surface: distance 0
};

struct BodyOptions {
  std::size_t tileCacheBytes = std::size_t(256) << 20;  // CPU tile cache budget
  int threads = 0;   // bake threads (0: TBB default)
  int queryLevel = -1;  // default level for tile queries (-1: min(world max_level, 12))
};

class Body {
 public:
  // Builds the base shape (bakes a shape model if the world has one) and the tile function.
  explicit Body(WorldDesc desc, BodyOptions opt = {});
  ~Body();
  Body(const Body&) = delete;
  Body& operator=(const Body&) = delete;

  const WorldDesc& desc() const { return desc_; }
  const BaseShape& shape() const { return *shape_; }
  const HeightNode& tileFunction() const { return *tileFn_; }  // r(w) - R_ref
  // What a level-L tile samples: the tile function band-limited to the level (the world's
  // [tiles] band_limit, default on), or the full function when band limiting is off.
  const HeightNode& tileFunction(int level) const;
  // A bound of |tileFunction() - tileFunction(level)| in metres: what band limiting leaves out
  // at the level (the difference of the layers' height bounds, +10 %; 0 when nothing is left out).
  double detailBound(int level) const;
  // The band-limited height graph of a level (the full graph where nothing is left out), and the
  // texel spacing (x units, at its smallest) its band limit is cut for.
  NodePtr levelHeight(int level) const;
  double levelTexel(int level) const;
  double referenceRadius() const { return rRef_; }
  double minRadius() const;  // bounding shell of the whole surface
  double maxRadius() const;
  int defaultLevel() const { return queryLevel_; }
  // Set when the base shape is a shape model.
  const std::optional<ShapeModelReport>& shapeReport() const { return shapeReport_; }

  // Coordinates (GeographicLib Geocentric / LocalCartesian on the body's ellipsoid; for a
  // sphere or shape model, the sphere of the reference radius).
  glm::dvec3 geodeticToBody(double latDeg, double lonDeg, double heightMeters) const;
  void bodyToGeodetic(const glm::dvec3& p, double& latDeg, double& lonDeg, double& h) const;
  // Local east-north-up coordinates (GeographicLib LocalCartesian) about the geodetic origin
  // (lat0, lon0, h0): body frame <-> ENU metres.
  glm::dvec3 bodyToEnu(double lat0, double lon0, double h0, const glm::dvec3& p) const;
  glm::dvec3 enuToBody(double lat0, double lon0, double h0, const glm::dvec3& enu) const;
  // Columns east, north, up at the geodetic point.
  glm::dmat3 enuFrame(double latDeg, double lonDeg) const;
  // Geodesic on the body's ellipsoid (GeographicLib Geodesic): distance in metres along the
  // reference surface and the forward azimuths (degrees clockwise from north) at both ends.
  struct GeodesicPath {
    double distanceMeters, azimuth1Deg, azimuth2Deg;
  };
  GeodesicPath geodesic(double lat1, double lon1, double lat2, double lon2) const;
  // The point at `distanceMeters` along the geodesic from (lat, lon) with azimuth `azimuthDeg`.
  void geodesicDirect(double lat, double lon, double azimuthDeg, double distanceMeters,
                      double& lat2, double& lon2) const;
  // Direction of the reference-surface point at geodetic (lat, lon, 0).
  glm::dvec3 directionAt(double latDeg, double lonDeg) const;
  // Altitudes of cameras and points, from the one surface query heights are measured from:
  // geodetic height above the ellipsoid (or sphere) for those shapes; for shape models and
  // SH shapes, radial height above the base shape r0(w), w = directionAt(lat, lon). So altitude
  // 5 m over an asteroid is 5 m over its mesh, wherever the mean sphere lies.
  glm::dvec3 positionAt(double latDeg, double lonDeg, double altitudeMeters) const;
  void altitudeOf(const glm::dvec3& p, double& latDeg, double& lonDeg, double& altitudeMeters) const;

  // Queries.
  SurfacePoint surfaceAt(const glm::dvec3& direction, const Source& src) const;
  SurfacePoint surfaceAtLatLon(double latDeg, double lonDeg, const Source& src) const;
  // Radius of the sea surface along unit w: the world's sea level over the base ellipsoid (axes
  // a + sea, a + sea, c + sea), as the raymarcher draws it; 0 for a world without a sea.
  double seaRadius(const glm::dvec3& w) const;
  std::optional<RayHit> raycast(const glm::dvec3& origin, const glm::dvec3& direction,
                                const Source& src, double maxDistance = 1e300,
                                const MarchRule& rule = {}) const;
  void surfaceBatch(const glm::dvec3* directions, std::size_t n, const Source& src,
                    SurfacePoint* out) const;
  void raycastBatch(const glm::dvec3* origins, const glm::dvec3* directions, std::size_t n,
                    const Source& src, std::optional<RayHit>* out,
                    const MarchRule& rule = {}) const;

  // Tiles of the tile function; tile() caches within the byte budget (thread-safe).
  HermiteTile bakeTile(const TileKey& key) const;  // band-limited as the world says
  HermiteTile bakeTile(const TileKey& key, bool bandLimited) const;
  // The Hermite cell of tile `key` that holds tile-local (s, t), band-limited as bakeTile(key):
  // what a query of a tile nobody has baked evaluates (36 nodes; hermite_tile.hpp).
  TileCell bakeCell(const TileKey& key, glm::dvec2 st) const;
  // A tile of another height graph over this body's shape, at N nodes per edge (the world's other
  // tile settings): a fixed function baked at several N, for convergence studies. exact = true
  // evaluates every node through its scalar double path (no SIMD float rounding in the texels).
  HermiteTile bakeTileOf(const NodePtr& height, const TileKey& key, int N, bool exact = false) const;
  std::shared_ptr<const HermiteTile> tile(const TileKey& key) const;
  std::size_t cachedBytes() const;
  // Whether tile(key) would return a cached tile now (without baking or reading a store).
  bool isCached(const TileKey& key) const;
  // Streaming from a baked store (tile_store.hpp): tile() reads a key from the store when it holds
  // it and bakes otherwise. The store must come from this world (same world hash), else Error.
  // A corrupted stored tile throws TileCorruptError from tile() (it is never drawn). Thread-safe;
  // nullptr detaches.
  void attachStore(std::shared_ptr<const TileStore> store);

 private:
  struct Impl;
  // cellOk: a Hermite query whose tile is neither cached nor in a store bakes only its cell.
  double radiusAt(const glm::dvec3& w, const Source& src, glm::dvec3* gradS, int* level,
                  bool cellOk = false) const;
  SurfacePoint finish(const glm::dvec3& w, double r, const glm::dvec3& gradSr, int level) const;

  WorldDesc desc_;
  BodyOptions opt_;
  std::unique_ptr<BaseShape> shape_;
  NodePtr tileFn_;
  std::array<NodePtr, kMaxTileLevel + 1> levelFn_;
  std::array<double, kMaxTileLevel + 1> detail_{};
  std::array<NodePtr, kMaxTileLevel + 1> levelHeight_;
  double rRef_ = 0;
  int queryLevel_ = 12;
  double slopeBound_ = 0;  // bound of |grad_S r| / r_min over the body
  std::optional<ShapeModelReport> shapeReport_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace regolith::terrain
