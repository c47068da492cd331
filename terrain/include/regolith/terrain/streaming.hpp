#pragma once
// The streaming quadtree (CPU side): which tiles a view needs, produced in the background, kept
// within a byte budget, and the level-blended surface the renderer draws.
//
// Level of detail. For a point p at distance d from the camera the continuous level is
//   lambda(p) = bias - log2(d),   bias = log2(texel0 / (pixelAngle * pixelsPerTexel)),
// the level whose texels at p project to `pixelsPerTexel` pixels (texel0: the level-0 texel at
// the face centre, metres). A tile T of level L splits while lambda at T's nearest point exceeds
// L + blendStart (and L < maxLevel), so every point p with lambda(p) > L + blendStart lies in a
// selected tile of level L + 1. Tiles outside the frustum or behind the horizon (the body's
// minimum-radius sphere hides them, with the tile's maximum height taken into account) do not
// split. The selection is the whole tree: the leaves and all their ancestors (the parent stands
// in while a child is produced, and the blend reads the parent).
//
// Blend (one surface everywhere: the GPU shader does exactly this). At p, walk down to the
// deepest resident tile of level Lr <= ceil(lambda); with f its fade-in weight (0..1, 1 for roots)
//   l = min(lambda, Lr - 1 + f),  u = l - (Lr - 1) in [0, 1],  a = smoothstep(blendStart, 1, u)
//   h = (1 - a) h_{Lr-1} + a h_{Lr}      (and the same for the gradient, in face coordinates)
// which is continuous in p wherever the selection is complete (lambda crosses an integer with
// a = 1 below and a = 0 above), and fades a newly resident tile in over time.
#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <unordered_map>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

#include "regolith/terrain/body.hpp"
#include "regolith/terrain/hermite_tile.hpp"
#include "regolith/terrain/tile_key.hpp"

namespace regolith::terrain {

// What a camera sees: pose in double, body frame.
struct View {
  glm::dvec3 position{0};
  glm::dvec3 forward{0, 0, -1};  // unit
  glm::dvec3 up{0, 1, 0};        // unit
  double fovYDeg = 60.0;
  int width = 640, height = 360;
};

struct LodSettings {
  double pixelsPerTexel = 1.0;  // target texel footprint in pixels, > 0
  int maxLevel = -1;            // -1: the world's max_level
  std::size_t maxTiles = 1536;  // cap of selected tiles (leaves + ancestors), >= 6
  bool cull = true;             // frustum and horizon culling
  double blendStart = 0.5;      // [0, 1): the finer level fades in over the last (1 - b) of a level
};

// bias of lambda(p) = bias - log2(distance) for this view.
double lodBias(const Body& body, const View& view, const LodSettings& s);
// lambda at distance d (metres, clamped below at 1 mm).
double lodAtDistance(double bias, double distance);

struct Selection {
  std::vector<TileKey> tiles;  // leaves and ancestors, coarse to fine, ties by key (deterministic)
  std::size_t leaves = 0;
  std::size_t culled = 0;      // tiles kept unsplit because they are not visible
  int deepest = 0;
  bool truncated = false;      // the maxTiles cap stopped refinement even when coarsened
  double bias = 0;             // the lod bias drawn with: lodBias of the view - coarsened
  double coarsened = 0;        // levels the whole view was coarsened by to fit maxTiles
};
// Radius bounds for a tile's surface (metres from the centre), when known: without them every
// tile spans the body's whole shell [minRadius, maxRadius], which over-refines wherever the
// camera is inside that shell (the streamer bounds a tile by its nearest resident ancestor).
using RadiusRange = std::function<bool(const TileKey&, double& rmin, double& rmax)>;
// When maxTiles cannot hold the view at the target, the whole view is coarsened in half-level
// steps (Selection::coarsened) so that the selection stays complete and the surface continuous.
Selection selectTiles(const Body& body, const View& view, const LodSettings& s,
                      const RadiusRange& range = {});

struct StreamSettings {
  LodSettings lod;
  std::size_t cpuBudgetBytes = std::size_t(192) << 20;  // resident CPU tiles, bytes
  int threads = 0;            // producer threads (0: all cores)
  int maxInFlight = 32;       // tiles being produced at once (a finished tile's wanted children
                              // are produced next, without waiting for the next update())
  bool wait = false;          // update() blocks until the selection is resident (deterministic)
  // Waiting mode: called on a producer thread after each tile is made, with the tile's key and
  // the tiles made so far in this update() (for progress displays; must be thread-safe).
  std::function<void(const TileKey& key, std::size_t madeSoFar)> onProduced;
};

struct StreamStats {
  std::size_t selected = 0, resident = 0, pending = 0, missing = 0;
  std::size_t produced = 0, evicted = 0;  // totals
  std::size_t failed = 0;                 // tiles that could not be produced (e.g. corrupted in a
                                          // store): never drawn, their parents stand in
  std::string firstFailure;               // why the first of them failed
  std::size_t requests = 0, hits = 0;     // selection lookups, of which resident
  double hitRate = 0;
  double producedPerSecond = 0;           // over the last update interval
  double produceMsMean = 0;               // per tile, on one worker
  std::size_t cpuBytes = 0, cpuBudgetBytes = 0;
  int deepest = 0;
};

// Background producer and CPU cache. update() is called by one thread (the frame loop); tile
// production runs on TBB workers and never blocks update() unless settings.wait is set.
class TileStreamer {
 public:
  TileStreamer(const Body& body, StreamSettings s = {});
  ~TileStreamer();  // waits for in-flight production
  TileStreamer(const TileStreamer&) = delete;
  TileStreamer& operator=(const TileStreamer&) = delete;

  // Selects for the view, collects finished tiles, requests missing ones (coarse first), and
  // evicts least recently selected tiles above the budget (never one selected now).
  const Selection& update(const View& view);
  void waitIdle();  // until every requested tile is produced and collected

  const Selection& selection() const { return sel_; }
  // Resident tile or null.
  std::shared_ptr<const HermiteTile> find(const TileKey& key) const;
  StreamStats stats() const;
  const Body& body() const { return body_; }
  const StreamSettings& settings() const { return s_; }

 private:
  struct Impl;
  void collect();
  void request(const std::vector<TileKey>& keys);
  void produce(const TileKey& key);
  std::vector<TileKey> takeReady();
  const Body& body_;
  StreamSettings s_;
  Selection sel_;
  std::unique_ptr<Impl> impl_;
};

// The level-blended surface over a resident set (the CPU twin of the shader's blend). `fade`
// gives a tile's fade-in weight (1 when absent from the map).
struct BlendedSample {
  double height = 0;        // r - R_ref, metres
  glm::dvec3 gradS{0};      // grad_S r, metres per radian
  int level = 0;            // Lr, the deepest level used
  double weight = 1;        // a, weight of level Lr
};
class ResidentSurface {
 public:
  ResidentSurface(const Body& body, double bias, double blendStart);
  void add(std::shared_ptr<const HermiteTile> tile, float fade = 1.0f);
  std::size_t size() const { return tiles_.size(); }
  // At unit direction w seen from distance d. Throws if no root tile of w's face is resident.
  BlendedSample sample(const glm::dvec3& w, double distance) const;

 private:
  const Body& body_;
  double bias_, blendStart_;
  struct Entry {
    std::shared_ptr<const HermiteTile> tile;
    float fade;
  };
  std::unordered_map<std::uint64_t, Entry> tiles_;
};

}  // namespace regolith::terrain
