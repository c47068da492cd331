// The streaming quadtree's CPU side: selection, background production, the CPU cache, and the
// level-blended surface (streaming.hpp has the formulas).
#include "regolith/terrain/streaming.hpp"

#include <algorithm>
#include <deque>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <numbers>
#include <queue>
#include <unordered_set>

#include <glm/geometric.hpp>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include "regolith/terrain/error.hpp"
#include "regolith/terrain/samplers.hpp"

namespace regolith::terrain {

namespace {

double level0Texel(const Body& body) {
  const auto& t = body.desc().tiles;
  const double centre = t.projection == Projection::Gnomonic ? 2.0 : std::numbers::pi / 2;
  return body.referenceRadius() * centre / (t.N - 1);
}

// Geometry of a tile for selection: centre direction, angular radius.
struct TileCone {
  glm::dvec3 centre;
  double radius;  // radians, covers the tile's corners and edge midpoints
};

TileCone coneOf(Projection pr, const TileKey& k) {
  TileCone c;
  c.centre = directionFromFace(pr, k.face, k.projectionCoord({0.5, 0.5}));
  double r = 0;
  for (double s : {0.0, 0.5, 1.0})
    for (double t : {0.0, 0.5, 1.0}) {
      const glm::dvec3 d = directionFromFace(pr, k.face, k.projectionCoord({s, t}));
      r = std::max(r, std::acos(std::clamp(glm::dot(d, c.centre), -1.0, 1.0)));
    }
  // The tile boundary bulges between sampled points by far less than 10 % of the radius.
  c.radius = 1.1 * r + 1e-12;
  return c;
}

// Nearest distance from camera position P to the region {r w : angle(w, c) <= beta, r0 <= r <= r1}.
double nearestDistance(const glm::dvec3& P, const TileCone& cone, double r0, double r1) {
  const double rho = glm::length(P);
  if (rho <= 0) return r0;
  const double gamma = std::acos(std::clamp(glm::dot(P / rho, cone.centre), -1.0, 1.0));
  const double g = std::max(gamma - cone.radius, 0.0);
  const double r = std::clamp(rho * std::cos(g), r0, r1);
  return std::sqrt(std::max(rho * rho + r * r - 2.0 * rho * r * std::cos(g), 0.0));
}

}  // namespace

double lodBias(const Body& body, const View& v, const LodSettings& s) {
  requireAbove("pixels per texel", s.pixelsPerTexel, 0.0);
  requireRange("view height", v.height, 1, 1 << 16);
  requireRange("field of view", v.fovYDeg, 1e-3, 179.0);
  const double pixelAngle = 2.0 * std::tan(0.5 * v.fovYDeg * std::numbers::pi / 180.0) / v.height;
  return std::log2(level0Texel(body) / (pixelAngle * s.pixelsPerTexel));
}

double lodAtDistance(double bias, double d) { return bias - std::log2(std::max(d, 1e-3)); }

namespace {
Selection selectOnce(const Body& body, const View& v, const LodSettings& s,
                     const RadiusRange& range, double bias);
}

Selection selectTiles(const Body& body, const View& v, const LodSettings& s,
                      const RadiusRange& range) {
  // A selection the cap stopped would be incomplete, and the blend is continuous only over a
  // complete one: coarsen the whole view in half-level steps until the cap holds it.
  const double bias0 = lodBias(body, v, s);
  Selection sel;
  for (int step = 0; step <= 2 * kMaxTileLevel; ++step) {
    sel = selectOnce(body, v, s, range, bias0 - 0.5 * step);
    sel.coarsened = 0.5 * step;
    if (!sel.truncated) break;
  }
  return sel;
}

namespace {
Selection selectOnce(const Body& body, const View& v, const LodSettings& s,
                     const RadiusRange& range, double bias) {
  requireRange("blend start", s.blendStart, 0.0, 0.999);
  if (s.maxTiles < 6) throw Error("maxTiles must be at least 6 (the face roots)");
  for (int k = 0; k < 3; ++k) requireFinite("view position", v.position[k]);
  const int maxLevel = s.maxLevel >= 0 ? std::min(s.maxLevel, kMaxTileLevel) : body.desc().maxLevel;
  const Projection pr = body.desc().tiles.projection;
  Selection sel;
  sel.bias = bias;
  const double r0 = body.minRadius(), r1 = body.maxRadius();
  const double rho = glm::length(v.position);
  // Frustum side planes (inward normals), widened by 10 % so tiles at the edge are ready when
  // the view turns a little.
  const glm::dvec3 fw = glm::normalize(v.forward);
  const glm::dvec3 right = glm::normalize(glm::cross(fw, v.up));
  const glm::dvec3 up = glm::cross(right, fw);
  const double ty = 1.1 * std::tan(0.5 * v.fovYDeg * std::numbers::pi / 180.0);
  const double tx = ty * double(v.width) / v.height;
  const glm::dvec3 planes[4] = {glm::normalize(tx * fw + right), glm::normalize(tx * fw - right),
                                glm::normalize(ty * fw + up), glm::normalize(ty * fw - up)};
  const double horizonCam = rho > r0 ? std::acos(r0 / rho) : std::numbers::pi;
  const double horizonTop = std::acos(std::clamp(r0 / r1, -1.0, 1.0));
  auto visible = [&](const TileCone& c) {
    if (!s.cull) return true;
    // Horizon: the nearest point of the cap at the top of the shell must see over the
    // minimum-radius sphere.
    const double gamma = std::acos(std::clamp(glm::dot(v.position / rho, c.centre), -1.0, 1.0));
    if (rho > r0 && gamma - c.radius > horizonCam + horizonTop) return false;
    // Frustum: bounding sphere of the cap between r0 and r1.
    const double rm = 0.5 * (r0 + r1);
    const double cb = std::cos(std::min(c.radius, std::numbers::pi));
    const double rad = std::sqrt(std::max({r0 * r0 + rm * rm - 2 * r0 * rm * cb,
                                           r1 * r1 + rm * rm - 2 * r1 * rm * cb,
                                           (r1 - rm) * (r1 - rm)}));
    const glm::dvec3 q = rm * c.centre - v.position;
    for (const auto& n : planes)
      if (glm::dot(q, n) < -rad) return false;
    return true;
  };
  struct Cand {
    TileKey key;
    double excess;  // lambda at the nearest point - (level + blendStart)
    bool operator<(const Cand& o) const {
      if (excess != o.excess) return excess < o.excess;
      return key.pack() > o.key.pack();
    }
  };
  std::priority_queue<Cand> open;
  std::vector<TileKey> all;
  auto consider = [&](const TileKey& k) {
    all.push_back(k);
    if (k.level >= maxLevel) return;
    const TileCone c = coneOf(pr, k);
    if (!visible(c)) {
      ++sel.culled;
      return;
    }
    double lo = r0, hi = r1;
    if (range && range(k, lo, hi)) {
      lo = std::max(lo, r0);
      hi = std::min(hi, r1);
    }
    const double lam = lodAtDistance(sel.bias, nearestDistance(v.position, c, lo, hi));
    const double ex = lam - (k.level + s.blendStart);
    if (ex > 0) open.push({k, ex});
  };
  for (int f = 0; f < 6; ++f) consider(TileKey::make(f, 0, 0, 0));
  std::size_t internal = 0;
  while (!open.empty()) {
    if (all.size() + 4 > s.maxTiles) {
      sel.truncated = true;
      break;
    }
    const Cand c = open.top();
    open.pop();
    ++internal;
    for (int q = 0; q < 4; ++q) consider(c.key.child(q));
  }
  sel.leaves = all.size() - internal;
  std::sort(all.begin(), all.end(), [](const TileKey& a, const TileKey& b) {
    return a.level != b.level ? a.level < b.level : a.pack() < b.pack();
  });
  for (const auto& k : all) sel.deepest = std::max(sel.deepest, k.level);
  sel.tiles = std::move(all);
  return sel;
}
}  // namespace

// ---------------------------------------------------------------------------------------------

struct TileStreamer::Impl {
  tbb::task_arena arena;
  std::mutex mu;  // guards done, inFlight
  std::condition_variable cv;
  std::vector<std::shared_ptr<const HermiteTile>> done;
  std::unordered_set<std::uint64_t> inFlight;  // requested, not yet collected (incl. done)
  std::unordered_set<std::uint64_t> failed;
  std::string firstFailure;  // why the first failed tile could not be produced
  // The last selection's tiles that are not resident: a worker that finishes a tile goes on with
  // its children among them, without waiting for the next update() (guarded by mu).
  std::unordered_set<std::uint64_t> wanted;
  // Wanted children of finished tiles, waiting for a free slot, coarse first (FIFO: a child is
  // queued when its parent finishes).
  std::deque<TileKey> ready;
  std::size_t producing = 0;  // tiles being produced now (the maxInFlight budget)
  bool stopping = false;      // the destructor runs: no more continuations
  double produceMsSum = 0;
  // Frame-thread state.
  struct Entry {
    std::shared_ptr<const HermiteTile> tile;
    std::uint64_t lastUsed = 0;
  };
  std::unordered_map<std::uint64_t, Entry> resident;
  std::size_t bytes = 0, produced = 0, evicted = 0, requests = 0, hits = 0, missing = 0;
  std::uint64_t frame = 0;
  std::size_t producedAtLast = 0;
  std::chrono::steady_clock::time_point last = std::chrono::steady_clock::now();
  double perSecond = 0;
  // No slot reserved for the frame thread: the workers produce while the frame thread draws.
  // By default one core is left to the frame thread (and TBB's process-wide worker limit is
  // cores - 1 anyway).
  explicit Impl(int threads)
      : arena(threads > 0 ? threads : std::max(1, tbb::this_task_arena::max_concurrency() - 1), 0) {}
};

TileStreamer::TileStreamer(const Body& body, StreamSettings s)
    : body_(body), s_(s), impl_(std::make_unique<Impl>(s.threads)) {
  requireRange("producer threads", s.threads, 0, 256);
  requireRange("tiles in flight", s.maxInFlight, 1, 4096);
  const auto& t = body.desc().tiles;
  const std::size_t tileBytes = std::size_t(t.N + 2 * t.pad) * (t.N + 2 * t.pad) * 16;
  if (s.cpuBudgetBytes < tileBytes * (s.lod.maxTiles + std::size_t(s.maxInFlight)))
    throw Error("the CPU tile budget (" + std::to_string(s.cpuBudgetBytes >> 20) +
                " MiB) must hold maxTiles + maxInFlight tiles of " + std::to_string(tileBytes) +
                " bytes (" + std::to_string((tileBytes * (s.lod.maxTiles + s.maxInFlight)) >> 20) +
                " MiB); raise the budget or lower maxTiles");
}

TileStreamer::~TileStreamer() {
  std::unique_lock<std::mutex> lk(impl_->mu);
  impl_->stopping = true;
  impl_->cv.wait(lk, [&] { return impl_->inFlight.size() == impl_->done.size(); });
}

void TileStreamer::collect() {
  std::vector<std::shared_ptr<const HermiteTile>> got;
  {
    std::lock_guard<std::mutex> lk(impl_->mu);
    got.swap(impl_->done);
  }
  for (auto& t : got) {
    const std::uint64_t id = t->key.pack();
    {
      std::lock_guard<std::mutex> lk(impl_->mu);
      impl_->inFlight.erase(id);
    }
    auto [it, fresh] = impl_->resident.try_emplace(id);
    if (fresh) impl_->bytes += t->bytes();
    it->second.tile = std::move(t);
    it->second.lastUsed = impl_->frame;
    ++impl_->produced;
  }
}

const Selection& TileStreamer::update(const View& view) {
  ++impl_->frame;
  // A tile's radius range: its nearest resident ancestor's node range (the tile itself when
  // resident), widened by what that ancestor's level leaves out and a margin for the
  // reconstruction between nodes.
  const double R = body_.referenceRadius();
  const RadiusRange range = [&](const TileKey& k, double& lo, double& hi) {
    TileKey a = k;
    for (;;) {
      auto it = impl_->resident.find(a.pack());
      if (it != impl_->resident.end()) {
        const HermiteTile& t = *it->second.tile;
        const double pad = body_.detailBound(a.level) + 0.05 * (t.maxHeight - t.minHeight) + 1e-3;
        lo = R + t.minHeight - pad;
        hi = R + t.maxHeight + pad;
        return true;
      }
      if (a.level == 0) return false;
      a = a.parent();
    }
  };
  // Mark what a selection uses; the frontier to produce is the missing tiles whose parent is
  // resident (a finer tile's range, and so whether it is needed at all, is only known once its
  // parent is there), coarse first.
  auto scan = [&](bool count) {
    std::vector<TileKey> want;
    impl_->missing = 0;
    for (const auto& k : sel_.tiles) {
      if (count) ++impl_->requests;
      auto it = impl_->resident.find(k.pack());
      if (it != impl_->resident.end()) {
        it->second.lastUsed = impl_->frame;
        if (count) ++impl_->hits;
        continue;
      }
      ++impl_->missing;
      if (impl_->failed.count(k.pack())) continue;
      if (k.level == 0 || impl_->resident.count(k.parent().pack())) want.push_back(k);
    }
    return want;
  };
  collect();
  sel_ = selectTiles(body_, view, s_.lod, range);
  std::vector<TileKey> want = scan(true);
  if (!s_.wait) {
    std::lock_guard<std::mutex> lk(impl_->mu);
    impl_->wanted.clear();
    for (const auto& k : sel_.tiles)
      if (!impl_->resident.count(k.pack())) impl_->wanted.insert(k.pack());
    std::erase_if(impl_->ready, [&](const TileKey& k) { return !impl_->wanted.count(k.pack()); });
  }
  if (s_.wait) {
    // Deterministic mode: select and produce until the selection is resident, level by level,
    // on the calling thread's arena (all cores), after anything already in flight.
    waitIdle();
    std::atomic<std::size_t> madeSoFar{0};
    for (int pass = 0; pass < 2 * kMaxTileLevel + 4; ++pass) {
      if (pass > 0) {
        sel_ = selectTiles(body_, view, s_.lod, range);
        want = scan(false);
      }
      if (want.empty()) break;
      std::vector<std::shared_ptr<const HermiteTile>> made(want.size());
      std::vector<char> bad(want.size(), 0);
      const auto t0 = std::chrono::steady_clock::now();
      tbb::parallel_for(std::size_t(0), want.size(), [&](std::size_t i) {
        try {
          made[i] = body_.tile(want[i]);
        } catch (const std::exception& e) {
          bad[i] = 1;
          std::lock_guard<std::mutex> lk(impl_->mu);
          if (impl_->firstFailure.empty()) impl_->firstFailure = e.what();
        } catch (...) {
          bad[i] = 1;
        }
        if (s_.onProduced) s_.onProduced(want[i], ++madeSoFar);
      });
      const double ms =
          std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
      {
        std::lock_guard<std::mutex> lk(impl_->mu);
        for (std::size_t i = 0; i < want.size(); ++i) {
          if (bad[i]) {
            impl_->failed.insert(want[i].pack());
            continue;
          }
          impl_->inFlight.insert(want[i].pack());
          impl_->done.push_back(std::move(made[i]));
        }
        // Per-tile time on one worker: wall time times the cores that worked.
        impl_->produceMsSum += ms * double(std::min<std::size_t>(
            want.size(), std::size_t(tbb::this_task_arena::max_concurrency())));
      }
      collect();
    }
    scan(false);
  } else {
    request(want);
  }
  // Evict least recently used tiles above the budget, never one selected this frame.
  if (impl_->bytes > s_.cpuBudgetBytes) {
    std::vector<std::pair<std::uint64_t, std::uint64_t>> old;  // (lastUsed, id)
    for (const auto& [id, e] : impl_->resident)
      if (e.lastUsed < impl_->frame) old.push_back({e.lastUsed, id});
    std::sort(old.begin(), old.end());
    for (const auto& [used, id] : old) {
      if (impl_->bytes <= s_.cpuBudgetBytes) break;
      auto it = impl_->resident.find(id);
      impl_->bytes -= it->second.tile->bytes();
      impl_->resident.erase(it);
      ++impl_->evicted;
    }
  }
  const auto now = std::chrono::steady_clock::now();
  const double dt = std::chrono::duration<double>(now - impl_->last).count();
  if (dt > 0.25) {
    impl_->perSecond = double(impl_->produced - impl_->producedAtLast) / dt;
    impl_->producedAtLast = impl_->produced;
    impl_->last = now;
  }
  return sel_;
}

void TileStreamer::request(const std::vector<TileKey>& keys) {
  std::vector<TileKey> go;
  {
    std::lock_guard<std::mutex> lk(impl_->mu);
    for (const auto& k : keys) {
      if (impl_->producing >= std::size_t(s_.maxInFlight)) break;
      if (impl_->failed.count(k.pack())) continue;
      if (impl_->inFlight.insert(k.pack()).second) {
        ++impl_->producing;
        go.push_back(k);
      }
    }
    const auto more = takeReady();
    go.insert(go.end(), more.begin(), more.end());
  }
  for (const auto& k : go) produce(k);
}

// Under mu: queued children for the free slots, counted as in flight.
std::vector<TileKey> TileStreamer::takeReady() {
  std::vector<TileKey> go;
  while (!impl_->stopping && impl_->producing < std::size_t(s_.maxInFlight) && !impl_->ready.empty()) {
    const TileKey k = impl_->ready.front();
    impl_->ready.pop_front();
    if (!impl_->inFlight.insert(k.pack()).second) continue;
    ++impl_->producing;
    go.push_back(k);
  }
  return go;
}

// Enqueues the production of k (already counted in inFlight and producing): fire and forget, so
// the frame thread never waits for a worker. When k is done, its children that the last
// selection wants are produced next, within the in-flight budget, so a descent goes down several
// levels between two frames instead of one.
void TileStreamer::produce(const TileKey& key) {
  impl_->arena.enqueue([this, key] {
    const auto t0 = std::chrono::steady_clock::now();
    std::shared_ptr<const HermiteTile> t;
    std::string why;
    try {
      t = body_.tile(key);
    } catch (const std::exception& e) {
      t = nullptr;  // cannot be produced: stays missing, its parent keeps standing in
      why = e.what();
    } catch (...) {
      t = nullptr;
      why = "unknown error";
    }
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    std::vector<TileKey> next;
    {
      std::lock_guard<std::mutex> lk(impl_->mu);
      --impl_->producing;
      if (t) {
        impl_->done.push_back(std::move(t));
        impl_->produceMsSum += ms;
        if (!impl_->stopping && key.level < kMaxTileLevel)
          for (int q = 0; q < 4; ++q) {
            const TileKey c = key.child(q);
            const std::uint64_t id = c.pack();
            if (impl_->wanted.count(id) && !impl_->failed.count(id) && !impl_->inFlight.count(id))
              impl_->ready.push_back(c);
          }
      } else {
        impl_->failed.insert(key.pack());
        impl_->inFlight.erase(key.pack());
        if (impl_->firstFailure.empty()) impl_->firstFailure = why;
      }
      next = takeReady();
      impl_->cv.notify_all();
    }
    for (const auto& c : next) produce(c);
  });
}

void TileStreamer::waitIdle() {
  {
    std::unique_lock<std::mutex> lk(impl_->mu);
    impl_->cv.wait(lk, [&] { return impl_->inFlight.size() == impl_->done.size(); });
  }
  collect();
}

std::shared_ptr<const HermiteTile> TileStreamer::find(const TileKey& key) const {
  auto it = impl_->resident.find(key.pack());
  return it == impl_->resident.end() ? nullptr : it->second.tile;
}

StreamStats TileStreamer::stats() const {
  StreamStats st;
  st.selected = sel_.tiles.size();
  st.resident = impl_->resident.size();
  {
    std::lock_guard<std::mutex> lk(impl_->mu);
    st.pending = impl_->inFlight.size() - impl_->done.size();
    st.produceMsMean = impl_->produced ? impl_->produceMsSum / double(impl_->produced) : 0.0;
    st.failed = impl_->failed.size();
    st.firstFailure = impl_->firstFailure;
  }
  st.missing = impl_->missing;
  st.produced = impl_->produced;
  st.evicted = impl_->evicted;
  st.requests = impl_->requests;
  st.hits = impl_->hits;
  st.hitRate = impl_->requests ? double(impl_->hits) / double(impl_->requests) : 0.0;
  st.producedPerSecond = impl_->perSecond;
  st.cpuBytes = impl_->bytes;
  st.cpuBudgetBytes = s_.cpuBudgetBytes;
  st.deepest = sel_.deepest;
  return st;
}

// ---------------------------------------------------------------------------------------------

ResidentSurface::ResidentSurface(const Body& body, double bias, double blendStart)
    : body_(body), bias_(bias), blendStart_(blendStart) {}

void ResidentSurface::add(std::shared_ptr<const HermiteTile> tile, float fade) {
  const std::uint64_t id = tile->key.pack();
  tiles_[id] = {std::move(tile), fade};
}

BlendedSample ResidentSurface::sample(const glm::dvec3& w, double distance) const {
  const Projection pr = body_.desc().tiles.projection;
  const FaceCoord fc = faceFromDirection(pr, w);
  const double lambda = lodAtDistance(bias_, distance);
  const int target = int(std::clamp(std::ceil(lambda), 0.0, double(kMaxTileLevel)));
  const Entry* upper = nullptr;
  const Entry* lower = nullptr;
  TileKey key;
  for (int L = 0; L <= target; ++L) {
    const TileKey k = tileContaining(pr, w, L);
    auto it = tiles_.find(k.pack());
    if (it == tiles_.end()) break;
    lower = upper;
    upper = &it->second;
    key = k;
  }
  if (!upper) throw Error("ResidentSurface: no root tile for face " + std::to_string(fc.face));
  const int Lr = key.level;
  const double fade = Lr == 0 ? 1.0 : upper->fade;
  const double l = std::min(lambda, Lr - 1 + fade);
  const double u = std::clamp(l - (Lr - 1), 0.0, 1.0);
  const double x = std::clamp((u - blendStart_) / (1.0 - blendStart_), 0.0, 1.0);
  const double a = Lr == 0 ? 1.0 : x * x * (3.0 - 2.0 * x);
  auto faceSample = [&](const HermiteTile& t, double& h, double& hU, double& hV) {
    const glm::dvec2 st = t.key.tileCoord(fc.uv);
    const TileSample s = sampleTile(t, SampleMethod::Hermite, st, true);
    const double dsdU = std::ldexp(1.0, t.key.level) * 0.5;
    h = s.height;
    hU = s.hs * dsdU;
    hV = s.ht * dsdU;
  };
  double h1, u1, v1, h0 = 0, u0 = 0, v0 = 0;
  faceSample(*upper->tile, h1, u1, v1);
  if (a < 1.0) faceSample(*lower->tile, h0, u0, v0);
  BlendedSample b;
  b.height = a * h1 + (1 - a) * h0;
  b.gradS = sphereGradientFromFace(pr, fc.face, fc.uv, a * u1 + (1 - a) * u0, a * v1 + (1 - a) * v0);
  b.level = Lr;
  b.weight = a;
  return b;
}

}  // namespace regolith::terrain
