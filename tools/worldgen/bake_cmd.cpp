// worldgen bake / merge / verify (docs/bake.md).
#include "bake_cmd.hpp"

#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <csignal>
#include <cstdlib>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <future>
#include <optional>
#include <sstream>
#include <unordered_set>

#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include "regolith/terrain/cube_sphere.hpp"
#include "regolith/terrain/error.hpp"
#include "regolith/terrain/tile_store.hpp"

namespace regolith::tools {

using namespace regolith::terrain;
using Clock = std::chrono::steady_clock;

namespace {


std::vector<double> parseNumbers(const std::string& s, const char* what) {
  std::vector<double> v;
  std::stringstream ss(s);
  for (std::string tok; std::getline(ss, tok, ',');) {
    try {
      std::size_t used = 0;
      v.push_back(std::stod(tok, &used));
      if (used != tok.size()) throw std::invalid_argument(tok);
    } catch (const std::exception&) {
      throw Error(std::string(what) + ": '" + tok + "' is not a number");
    }
  }
  return v;
}

struct Region {
  double lat0, lon0, lat1, lon1;
  bool containsLon(double lon) const {
    if (lon0 <= lon1) return lon >= lon0 && lon <= lon1;
    return lon >= lon0 || lon <= lon1;  // across the date line
  }
  bool contains(double lat, double lon) const { return lat >= lat0 && lat <= lat1 && containsLon(lon); }
};

// Whether a tile and the region overlap: a 9 x 9 grid of the tile's points inside the region, or
// a 9 x 9 grid of the region's points inside the tile (catches regions smaller than the tile).
bool tileTouches(const Body& body, const TileKey& k, const Region& r) {
  const Projection p = body.desc().tiles.projection;
  const double R = body.referenceRadius();
  for (int j = 0; j <= 8; ++j)
    for (int i = 0; i <= 8; ++i) {
      const glm::dvec3 w = directionFromFace(p, k.face, k.projectionCoord({i / 8.0, j / 8.0}));
      double lat, lon, h;
      body.bodyToGeodetic(w * R, lat, lon, h);
      if (r.contains(lat, lon)) return true;
    }
  const double span = r.lon0 <= r.lon1 ? r.lon1 - r.lon0 : r.lon1 + 360.0 - r.lon0;
  for (int j = 0; j <= 8; ++j)
    for (int i = 0; i <= 8; ++i) {
      double lon = r.lon0 + span * i / 8.0;
      if (lon >= 180.0) lon -= 360.0;
      const glm::dvec3 w = body.directionAt(r.lat0 + (r.lat1 - r.lat0) * j / 8.0, lon);
      if (tileContaining(p, w, k.level) == k) return true;
    }
  return false;
}

}  // namespace

std::vector<TileKey> shardOf(const std::vector<TileKey>& keys, int i, int n) {
  // Each key's place in the stores' order (ascending signed packed key).
  std::vector<std::pair<std::int64_t, std::size_t>> order(keys.size());
  for (std::size_t k = 0; k < keys.size(); ++k) order[k] = {std::int64_t(keys[k].pack()), k};
  std::sort(order.begin(), order.end());
  std::vector<std::size_t> mine;
  for (std::size_t r = 0; r < order.size(); ++r)
    if ((r / kShardBlock) % std::size_t(n) == std::size_t(i)) mine.push_back(order[r].second);
  std::sort(mine.begin(), mine.end());  // back in the bake order
  std::vector<TileKey> out;
  out.reserve(mine.size());
  for (const std::size_t k : mine) out.push_back(keys[k]);
  return out;
}

std::vector<TileKey> selectKeys(const Body& body, int maxLevel, const std::string& faces,
                                const std::string& region) {
  requireRange("--max-level", maxLevel, 0, kMaxTileLevel);
  bool face[6] = {true, true, true, true, true, true};
  if (!faces.empty()) {
    std::fill(face, face + 6, false);
    for (double f : parseNumbers(faces, "--faces")) {
      if (f != std::floor(f) || f < 0 || f > 5)
        throw Error("--faces: face indices must be integers in [0, 5], got " + detail::show(f));
      face[static_cast<int>(f)] = true;
    }
  }
  std::optional<Region> reg;
  if (!region.empty()) {
    const auto v = parseNumbers(region, "--region");
    if (v.size() != 4) throw Error("--region expects lat0,lon0,lat1,lon1 (degrees)");
    requireRange("--region lat0", v[0], -90.0, 90.0);
    requireRange("--region lat1", v[2], v[0], 90.0);
    requireRange("--region lon0", v[1], -180.0, 180.0);
    requireRange("--region lon1", v[3], -180.0, 180.0);
    reg = Region{v[0], v[1], v[2], v[3]};
  }
  std::vector<TileKey> out, level;
  for (int f = 0; f < 6; ++f)
    if (face[f]) level.push_back(TileKey::make(f, 0, 0, 0));
  for (int L = 0; L <= maxLevel; ++L) {
    std::vector<TileKey> kept;
    for (const TileKey& k : level)
      if (!reg || tileTouches(body, k, *reg)) kept.push_back(k);
    std::sort(kept.begin(), kept.end(), [](const TileKey& a, const TileKey& b) {
      return std::tie(a.face, a.y, a.x) < std::tie(b.face, b.y, b.x);
    });
    out.insert(out.end(), kept.begin(), kept.end());
    if (L == maxLevel) break;
    level.clear();
    for (const TileKey& k : kept)
      for (int q = 0; q < 4; ++q) level.push_back(k.child(q));
  }
  return out;
}

BakeLoopStats bakeLoop(const Body& body, TileStore& store, const BakeLoopOptions& o,
                       const std::function<std::vector<TileKey>(std::size_t want)>& next,
                       const std::function<void(std::size_t committed)>& onCommitted) {
  const int threads = o.threads > 0 ? o.threads : tbb::this_task_arena::max_concurrency();
  tbb::task_arena arena(threads);
  std::size_t batch = o.batch > 0 ? static_cast<std::size_t>(o.batch) : std::size_t(4 * threads);
  BakeLoopStats st;
  std::size_t baked = 0;  // handed to a commit
  const auto tb = Clock::now();
  // The commit of one batch (its own thread: one transaction, fsync) overlaps the bake of the next.
  std::future<double> commit;
  std::size_t inFlight = 0;
  auto finishCommit = [&] {
    if (!commit.valid()) return 0.0;
    const auto tw = Clock::now();
    const double cs = commit.get();  // rethrows a failed write
    st.waitSecs += secondsSince(tw);
    st.committed += inFlight;
    inFlight = 0;
    if (onCommitted) onCommitted(st.committed);
    return cs;
  };
  for (;;) {
    const std::vector<TileKey> keys = next(batch);
    if (keys.empty()) break;
    const std::size_t n = keys.size();
    std::vector<std::optional<TileStore::CheckedRow>> rows(n);
    const auto t1 = Clock::now();
    // Baked, encoded, compressed and checksummed on every thread; the commit only writes.
    arena.execute([&] {
      tbb::parallel_for(std::size_t(0), n, [&](std::size_t i) { rows[i] = store.pack(body.bakeTile(keys[i])); });
    });
    const double bs = secondsSince(t1);
    st.bakeSecs += bs;
    baked += n;
    const double cs = finishCommit();
    inFlight = n;
    std::vector<TileStore::CheckedRow> out;
    out.reserve(n);
    for (auto& r : rows) out.push_back(std::move(*r));
    commit = std::async(std::launch::async, [&store, t = std::move(out)] {
      const auto t2 = Clock::now();
      store.put(t);  // one transaction
      return secondsSince(t2);
    });
    // Fault injection for the bake tests: die by SIGKILL once this many tiles of this run have
    // been handed to a commit (which is then in flight: the kill lands mid-transaction).
    if (o.killAfter > 0 && baked >= o.killAfter) std::raise(SIGKILL);
    // Aim for about a quarter second per batch: fewer fsyncs, still little lost to a kill.
    if (o.batch <= 0 && std::max(bs, cs) < 0.25 && batch < 4096) batch *= 2;
  }
  finishCommit();
  st.threads = threads;
  st.secs = secondsSince(tb);
  return st;
}

double secondsSince(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

void printCorrupt(const TileStore::CheckResult& res) {
  for (const auto& [k, why] : res.bad) std::printf("CORRUPT %s: %s\n", k.toString().c_str(), why.c_str());
  for (const auto& why : res.badRows) std::printf("CORRUPT row: %s\n", why.c_str());
}

double compactIfWorthIt(TileStore& store, const char* tool) {
  const double slack = store.slack();
  if (slack < kCompactSlack) return 0.0;
  const auto tv = Clock::now();
  try {
    store.compact();  // needs free space about the store's size
  } catch (const Error& e) {
    std::fprintf(stderr, "%s: warning: every tile is committed, but compaction failed: %s\n", tool, e.what());
  }
  return secondsSince(tv);
}

std::size_t testKillAfter(int rank) {
  const char* k = std::getenv("REGOLITH_BAKE_TEST_KILL_AFTER");
  if (!k) return 0;
  if (const char* r = std::getenv("REGOLITH_BAKE_TEST_KILL_RANK"); r && std::atoi(r) != rank) return 0;
  return std::strtoull(k, nullptr, 10);
}

void progressLine(std::FILE* f, bool tty, std::size_t done, std::size_t total, double secs, bool final,
                  const std::string& extra) {
  const double rate = secs > 0 ? double(done) / secs : 0.0;
  const double eta = rate > 0 ? double(total - done) / rate : 0.0;
  const double pct = total ? 100.0 * double(done) / double(total) : 100.0;
  const int e = static_cast<int>(eta + 0.5);
  if (tty) {
    constexpr int W = 30;
    const int fill = total ? static_cast<int>(W * double(done) / double(total)) : W;
    std::string b(fill, '#');
    b.resize(W, '.');
    std::fprintf(f, "\r[%s] %zu/%zu %5.1f%% %8.1f tiles/s ETA %d:%02d:%02d%s%s", b.c_str(), done,
                 total, pct, rate, e / 3600, e / 60 % 60, e % 60, extra.c_str(), final ? "\n" : "");
  } else {
    std::fprintf(f, "bake: %zu/%zu tiles (%.1f%%), %.1f tiles/s, ETA %d s%s\n", done, total, pct, rate, e,
                 extra.c_str());
  }
  std::fflush(f);
}

std::optional<std::pair<int, int>> shardFromEnvironment(const std::function<const char*(const char*)>& env,
                                                        int countArg) {
  auto num = [&](const char* name) -> std::optional<long long> {
    const char* v = env(name);
    if (!v || !*v) return std::nullopt;
    char* end = nullptr;
    errno = 0;
    const long long x = std::strtoll(v, &end, 10);
    if (errno || *end || x < 0 || x > (1 << 30))
      throw Error(std::string("--shard-from-env: ") + name + "='" + v + "' is not a task index");
    return x;
  };
  auto make = [&](long long i, long long n, const std::string& from) -> std::pair<int, int> {
    if (n < 1 || i < 0 || i >= n)
      throw Error("--shard-from-env: " + from + " gives shard " + std::to_string(i) + " of " + std::to_string(n) +
                  ", not one of 0.." + std::to_string(n - 1));
    return {int(i), int(n)};
  };
  // Slurm: task IDs run from MIN in steps of STEP (--array=1-64:1); COUNT is the number of tasks.
  if (auto id = num("SLURM_ARRAY_TASK_ID")) {
    const long long mn = num("SLURM_ARRAY_TASK_MIN").value_or(0), step = num("SLURM_ARRAY_TASK_STEP").value_or(1);
    auto count = num("SLURM_ARRAY_TASK_COUNT");
    if (countArg > 0) count = countArg;
    if (!count) throw Error("--shard-from-env: SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not");
    if (step < 1 || *id < mn || (*id - mn) % step)
      throw Error("--shard-from-env: SLURM_ARRAY_TASK_ID " + std::to_string(*id) + " is not MIN + k STEP (" +
                  std::to_string(mn) + ", " + std::to_string(step) + "): use a plain range, --array=0-N");
    return make((*id - mn) / step, *count, "Slurm (SLURM_ARRAY_TASK_ID, _MIN, _STEP, _COUNT)");
  }
  // Grid Engine: SGE_TASK_ID in SGE_TASK_FIRST..SGE_TASK_LAST, step SGE_TASK_STEPSIZE (1-based).
  if (auto id = num("SGE_TASK_ID")) {
    const long long first = num("SGE_TASK_FIRST").value_or(1), step = num("SGE_TASK_STEPSIZE").value_or(1);
    auto last = num("SGE_TASK_LAST");
    if (!last && countArg <= 0) throw Error("--shard-from-env: SGE_TASK_ID is set but SGE_TASK_LAST is not");
    if (step < 1 || *id < first || (*id - first) % step)
      throw Error("--shard-from-env: SGE_TASK_ID is not SGE_TASK_FIRST + k SGE_TASK_STEPSIZE");
    const long long n = countArg > 0 ? countArg : (*last - first) / step + 1;
    return make((*id - first) / step, n, "Grid Engine (SGE_TASK_ID, _FIRST, _LAST, _STEPSIZE)");
  }
  // PBS Pro (PBS_ARRAY_INDEX) and Torque (PBS_ARRAYID) export the index only: the count comes from
  // --shard-count, and the index is taken as 0-based (qsub -J 0-N).
  for (const char* name : {"PBS_ARRAY_INDEX", "PBS_ARRAYID"})
    if (auto id = num(name)) {
      if (countArg <= 0)
        throw Error(std::string("--shard-from-env: ") + name +
                    " is set, but PBS does not export the array's size: add --shard-count N (qsub -J 0-" +
                    "<N-1>)");
      return make(*id, countArg, std::string("PBS (") + name + ", --shard-count)");
    }
  return std::nullopt;
}

int runBake(const Body& body, const BakeArgs& a) {
  if (a.output.empty()) throw Error("bake: -o STORE is required");
  const auto t0 = Clock::now();
  std::string shard = a.shard;
  if (a.shardFromEnv) {
    if (!shard.empty()) throw Error("bake: --shard and --shard-from-env exclude each other");
    const auto s = shardFromEnvironment([](const char* n) { return std::getenv(n); }, a.shardCount);
    if (!s)
      throw Error("--shard-from-env: no job-array variables (SLURM_ARRAY_TASK_ID, SGE_TASK_ID, PBS_ARRAY_INDEX "
                  "or PBS_ARRAYID) are set: run it as an array task, or give --shard i/n");
    shard = std::to_string(s->first) + "/" + std::to_string(s->second);
  } else if (a.shardCount > 0) {
    throw Error("bake: --shard-count goes with --shard-from-env");
  }
  std::vector<TileKey> keys = selectKeys(body, a.maxLevel, a.faces, a.region);
  const std::size_t selected = keys.size();
  if (!shard.empty()) {
    int i = -1, n = -1;
    char slash = 0;
    std::istringstream ss(shard);
    if (!(ss >> i >> slash >> n) || slash != '/' || !ss.eof() || n < 1 || i < 0 || i >= n)
      throw Error("--shard expects i/n with 0 <= i < n, got '" + shard + "'");
    keys = shardOf(keys, i, n);
  }
  const TileStoreMeta meta = TileStoreMeta::forBody(body, a.maxLevel, a.creator);
  TileStore store(a.output, StoreMode::Resume, &meta);
  std::vector<TileKey> pending;
  {
    const auto have = store.keys();
    const std::unordered_set<std::uint64_t> present(have.begin(), have.end());
    for (const TileKey& k : keys)
      if (!present.count(k.pack())) pending.push_back(k);
  }
  const std::size_t skipped = keys.size() - pending.size();
  std::printf("bake: %s -> %s: %zu tiles selected (levels 0..%d)%s, %zu already in the store, %zu to bake\n",
              body.desc().name.c_str(), a.output.c_str(), selected, a.maxLevel,
              shard.empty() ? "" : (", shard " + shard + ": " + std::to_string(keys.size())).c_str(),
              skipped, pending.size());
  std::printf("bake: world hash %s\n", hashHex(meta.worldHash).c_str());
  std::fflush(stdout);

  const bool tty = isatty(fileno(stderr)) == 1;
  const auto tb = Clock::now();
  auto lastReport = Clock::now();
  std::size_t handed = 0;
  BakeLoopOptions o;
  o.threads = a.threads;
  o.batch = a.batch;
  o.killAfter = testKillAfter(0);
  const BakeLoopStats st = bakeLoop(
      body, store, o,
      [&](std::size_t want) {
        const std::size_t n = std::min(want, pending.size() - handed);
        std::vector<TileKey> out(pending.begin() + std::ptrdiff_t(handed), pending.begin() + std::ptrdiff_t(handed + n));
        handed += n;
        return out;
      },
      [&](std::size_t done) {
        const double since = secondsSince(lastReport);
        if (!a.quiet && since >= (tty ? 0.2 : 2.0)) {
          progressLine(stderr, tty, done, pending.size(), secondsSince(tb), false, "");
          lastReport = Clock::now();
        }
      });
  const std::size_t done = st.committed;
  if (!a.quiet && !pending.empty()) progressLine(stderr, tty, done, pending.size(), secondsSince(tb), true, "");
  const double secs = st.secs;
  const double vacuumSecs = done > 0 ? compactIfWorthIt(store, "bake") : 0.0;
  std::error_code ec;
  const auto fileBytes = std::filesystem::file_size(a.output, ec);
  const std::size_t stored = store.count();
  std::printf("bake: baked %zu tiles in %.2f s on %d threads: %.1f tiles/s (baking %.2f s, waiting for "
              "commits %.2f s)\n",
              done, secs, st.threads, secs > 0 ? double(done) / secs : 0.0, st.bakeSecs, st.waitSecs);
  std::printf("bake: store %s: %zu tiles, %llu bytes, %.0f bytes per tile (raw %zu bytes per tile)\n",
              a.output.c_str(), stored, static_cast<unsigned long long>(fileBytes),
              stored ? double(fileBytes) / double(stored) : 0.0,
              TileStore::encode(body.bakeTile(TileKey{})).size());
  std::printf("bake: total %.2f s (compaction %.2f s)\n", secondsSince(t0), vacuumSecs);
  return 0;
}

namespace {
// What each level holds of the whole body (a region or a shard holds part of it).
std::string coverage(const std::vector<std::size_t>& perLevel, int maxLevel, bool* completeOut = nullptr) {
  std::string cov;
  bool complete = true;
  for (std::size_t L = 0; L < perLevel.size(); ++L) {
    const std::size_t all = std::size_t(6) << (2 * L);
    complete = complete && perLevel[L] == all;
    cov += (L ? ", " : "") + ("L" + std::to_string(L) + " " + std::to_string(perLevel[L]) + "/" + std::to_string(all));
  }
  if (completeOut) *completeOut = complete;
  return "coverage up to max level " + std::to_string(maxLevel) + ": " + cov + ": " +
         (complete ? "complete" : "INCOMPLETE (a region, a missing shard, or a bake that has not finished)");
}
}  // namespace

namespace {
// The tiles a store holds at each level 0..max_level, from its keys alone.
std::vector<std::size_t> tilesPerLevel(const TileStore& store) {
  std::vector<std::size_t> perLevel(std::size_t(store.meta().maxLevel) + 1, 0);
  for (const std::uint64_t k : store.keys()) {
    const int L = TileKey::unpack(k).level;
    if (L < int(perLevel.size())) ++perLevel[std::size_t(L)];
  }
  return perLevel;
}
}  // namespace

int runMerge(const MergeArgs& a) {
  if (a.inputs.empty()) throw Error("merge: no input stores");
  std::vector<std::unique_ptr<TileStore>> inputs;
  std::vector<const TileStore*> in;
  for (const auto& path : a.inputs) {
    inputs.push_back(std::make_unique<TileStore>(path, StoreMode::ReadOnly));
    in.push_back(inputs.back().get());
  }
  TileStoreMeta m = inputs.front()->meta();
  m.creator = "worldgen merge";
  auto out = std::make_unique<TileStore>(a.output, StoreMode::Resume, &m);
  const auto t0 = Clock::now();
  const std::vector<std::size_t> per = out->mergeFrom(in);
  const double secs = secondsSince(t0);
  std::size_t copied = 0, scanned = 0;
  for (std::size_t i = 0; i < in.size(); ++i) {
    const std::size_t n = in[i]->count();
    std::printf("merge: %s: %zu tiles, %zu new\n", in[i]->path().c_str(), n, per[i]);
    copied += per[i];
    scanned += n;
  }
  std::printf("merge: %zu tiles of %zu stores read, checked and merged in %.2f s: %.0f tiles/s\n", scanned, in.size(),
              secs, secs > 0 ? double(scanned) / secs : 0.0);
  std::printf("merge: %s now holds %zu tiles (%zu copied)\n", a.output.c_str(), out->count(), copied);
  // A merge of shards that leaves levels short is most often a missing shard: say so.
  const std::vector<std::size_t> perLevel = tilesPerLevel(*out);
  bool complete = true;
  const std::string cov = coverage(perLevel, out->meta().maxLevel, &complete);
  std::printf("merge: %s\n", cov.c_str());
  if (!complete) std::fprintf(stderr, "merge: warning: %s is incomplete; was a shard left out?\n", a.output.c_str());
  return 0;
}

int runIndex(const std::string& dir) {
  const auto t0 = Clock::now();
  const TileStore::SetSummary sum = TileStore::indexSet(dir);
  const double secs = secondsSince(t0);
  std::printf("index: %s: %zu parts, %zu tiles in %zu runs of keys (%zu tiles held twice, kept once) in %.2f s\n",
              dir.c_str(), sum.parts, sum.tiles, sum.runs, sum.duplicates, secs);
  const TileStore set(dir, StoreMode::ReadOnly);
  const std::vector<std::size_t> perLevel = tilesPerLevel(set);
  std::printf("index: %s\n", coverage(perLevel, set.meta().maxLevel).c_str());
  return 0;
}

int runVerify(const Body* body, const VerifyArgs& a) {
  TileStore store(a.store, StoreMode::ReadOnly);
  const TileStoreMeta& m = store.meta();
  std::printf("store %s: format %d, world '%s' hash %s, N=%d pad=%d %s twist=%s, max level %d, "
              "creator '%s'\n",
              a.store.c_str(), m.formatVersion, m.worldName.c_str(), hashHex(m.worldHash).c_str(),
              m.N, m.pad, toString(m.projection), toString(m.twist), m.maxLevel, m.creator.c_str());
  int rc = 0;
  if (body) {
    const std::uint64_t h = worldHash(*body);
    if (h != m.worldHash) {
      std::printf("world hash MISMATCH: this world's is %s\n", hashHex(h).c_str());
      rc = 1;
    } else {
      std::printf("world hash matches\n");
    }
  }
  const auto t0 = Clock::now();
  const auto res = store.verify();
  const double s = secondsSince(t0);
  printCorrupt(res);
  std::printf("checked %zu tiles of %s in %.2f s: %zu corrupted\n", res.checked, a.store.c_str(), s,
              res.bad.size() + res.badRows.size());
  if (!res.bad.empty() || !res.badRows.empty()) rc = 1;
  std::printf("%s\n", coverage(res.perLevel, m.maxLevel).c_str());
  if (a.bench > 0 && body && rc == 0) {
    const auto keys = store.keys();
    const std::size_t n = std::min<std::size_t>(a.bench, keys.size());
    double readS = 0, bakeS = 0;
    std::size_t same = 0;
    tbb::task_arena one(1);  // production time on one thread
    for (std::size_t i = 0; i < n; ++i) {
      const TileKey k = TileKey::unpack(keys[i * keys.size() / n]);
      const auto r0 = Clock::now();
      const auto t = store.get(k);
      readS += secondsSince(r0);
      HermiteTile b;
      one.execute([&] {
        const auto b0 = Clock::now();
        b = body->bakeTile(k);
        bakeS += secondsSince(b0);
      });
      if (t && identicalTiles(*t, b)) ++same;
    }
    std::printf("bench: %zu tiles: read %.3f ms/tile (SQLite + zstd + checksum), produce %.3f ms/tile "
                "(bakeTile, 1 thread); speed-up %.1fx; identical to a fresh bake: %zu/%zu\n",
                n, 1e3 * readS / double(n), 1e3 * bakeS / double(n), readS > 0 ? bakeS / readS : 0.0, same, n);
    if (same != n) rc = 1;
  }
  return rc;
}

}  // namespace regolith::tools
