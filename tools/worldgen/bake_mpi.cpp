// worldgen bake --mpi (docs/bake.md, "Bakes on a cluster"): rank 0 hands out batches of tile keys
// on request (tile cost varies more than 10x between sea and mountains, so a static split leaves
// ranks idle), and every rank bakes into its own crash-safe part of a store set: the output is a
// folder holding part-0000 .. part-<P-1> and an index (tile_store.hpp). When every rank is done,
// each verifies its own part (all at once), and rank 0 writes the index from the keys the parts
// hold. No tile is copied after the bake, so nothing after it grows with the tiles' bytes.
//
// Resuming: rank 0 lists what every part in the folder already holds (parts of an earlier run
// with another rank count included) and hands out only the rest. Tiles are deterministic, so a
// resumed bake's store holds the same tiles, byte for byte, as a bake run straight through
// (tests/tools/test_bake_mpi.sh).
#include "bake_cmd.hpp"

#include <cstdlib>

#include "regolith/terrain/error.hpp"

#if REGOLITH_HAS_MPI
#include <mpi.h>
#include <sched.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <exception>
#include <filesystem>
#include <map>
#include <mutex>
#include <thread>
#include <unordered_set>
#endif

namespace regolith::tools {

using namespace regolith::terrain;

int mpiLauncherRanks() {
  // Open MPI's and the PMI launchers' (MPICH, Intel MPI, srun --mpi=pmi2) size variables.
  for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_SIZE"})
    if (const char* v = std::getenv(name)) {
      const int n = std::atoi(v);
      if (n > 0) return n;
    }
  return 1;
}

#if !REGOLITH_HAS_MPI

int runBakeMpi(const Body&, const BakeArgs&) {
  throw Error("bake --mpi: this worldgen was built without MPI. Install Open MPI (apt-get install "
              "openmpi-bin libopenmpi-dev) and configure with -DREGOLITH_WITH_MPI=ON; or split the "
              "bake with --shard i/n or --shard-from-env and `worldgen merge` (docs/bake.md)");
}

#else

namespace {

using Clock = std::chrono::steady_clock;

constexpr int kTagRequest = 1;  // worker -> 0: u64 {tiles committed so far, keys wanted}
constexpr int kTagWork = 2;     // 0 -> worker: u64 packed keys; none: no more work

// Waits for every rank without spinning (a blocking MPI barrier busy-polls, which would take a
// core from rank 0's merge on a shared node).
void quietBarrier() {
  MPI_Request r;
  MPI_Ibarrier(MPI_COMM_WORLD, &r);
  for (int done = 0;;) {
    MPI_Test(&r, &done, MPI_STATUS_IGNORE);
    if (done) return;
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
}

// The keys still to bake, handed out in guided batches: what a rank asks for, but no more than a
// share of what is left, so the last batches are small and ranks finish together.
class WorkPool {
 public:
  WorkPool(std::vector<TileKey> pending, int ranks) : pending_(std::move(pending)), ranks_(ranks) {}
  std::vector<TileKey> take(std::size_t want) {
    std::lock_guard<std::mutex> lk(mu_);
    const std::size_t left = pending_.size() - next_;
    const std::size_t share = std::max<std::size_t>(1, (left + 2 * ranks_ - 1) / (2 * ranks_));
    const std::size_t n = std::min({want, share, left});
    std::vector<TileKey> out(pending_.begin() + std::ptrdiff_t(next_), pending_.begin() + std::ptrdiff_t(next_ + n));
    next_ += n;
    return out;
  }
  std::size_t total() const { return pending_.size(); }

 private:
  std::mutex mu_;
  std::vector<TileKey> pending_;
  std::size_t next_ = 0;
  std::size_t ranks_;
};

int bakeMpi(const Body& body, const BakeArgs& a, int rank, int ranks) {
  const auto t0 = Clock::now();
  const TileStoreMeta meta = TileStoreMeta::forBody(body, a.maxLevel, a.creator + " --mpi");
  BakeLoopOptions o;
  o.threads = a.threads;
  o.batch = a.batch;
  o.killAfter = testKillAfter(rank);

  // 1. Rank 0 makes the set's folder; then every rank opens (creates, or recovers after a kill)
  //    its own part.
  if (rank == 0) std::filesystem::create_directories(a.output);
  quietBarrier();
  const std::string partPath = TileStore::setPartPath(a.output, rank);
  auto mine = std::make_unique<TileStore>(partPath, StoreMode::Resume, &meta);
  quietBarrier();

  // 2. Rank 0 lists the selection and what every part already holds. The keys go out in the
  //    stores' order (ascending signed key), so each batch is one run of keys: a part's rows
  //    arrive in order, and the index needs about one line per batch.
  std::vector<TileKey> selected;
  std::unordered_set<std::uint64_t> present;  // in some part before this run
  std::unique_ptr<WorkPool> pool;
  std::size_t skipped = 0;
  if (rank == 0) {
    selected = selectKeys(body, a.maxLevel, a.faces, a.region);
    for (const auto& path : TileStore::setPartFiles(a.output)) {
      TileStore s(path, StoreMode::ReadOnly, &meta);  // a store of another world is refused
      for (const std::uint64_t k : s.keys()) present.insert(k);
    }
    std::vector<TileKey> pending;
    for (const TileKey& k : selected)
      if (!present.count(k.pack())) pending.push_back(k);
    std::sort(pending.begin(), pending.end(),
              [](const TileKey& x, const TileKey& y) { return std::int64_t(x.pack()) < std::int64_t(y.pack()); });
    skipped = selected.size() - pending.size();
    std::printf("bake: %s -> %s: %zu tiles selected (levels 0..%d), %zu already in the store's parts, "
                "%zu to bake on %d MPI ranks\n",
                body.desc().name.c_str(), a.output.c_str(), selected.size(), a.maxLevel, skipped, pending.size(),
                ranks);
    std::printf("bake: world hash %s\n", hashHex(meta.worldHash).c_str());
    // Open MPI binds each rank to one core when there are at most two: rank 0's bake threads, its
    // commits and its request service then share that core.
    cpu_set_t set;
    const long online = sysconf(_SC_NPROCESSORS_ONLN);
    if (sched_getaffinity(0, sizeof set, &set) == 0 && CPU_COUNT(&set) < online)
      std::printf("bake: note: rank 0 may use %d of this node's %ld CPUs; `mpirun --bind-to none` (or "
                  "--map-by ppr:1:node:PE=T with --threads T) lets its threads use more\n",
                  CPU_COUNT(&set), online);
    std::fflush(stdout);
    pool = std::make_unique<WorkPool>(std::move(pending), ranks);
  }

  // 3. The bake: rank 0 serves requests on its main thread and bakes on a second one.
  BakeLoopStats st;
  if (rank == 0) {
    std::vector<std::size_t> committed(std::size_t(ranks), 0);
    std::atomic<std::size_t> localCommitted{0};
    std::atomic<bool> localDone{false};
    std::exception_ptr localError;
    std::thread local([&] {
      try {
        st = bakeLoop(body, *mine, o, [&](std::size_t want) { return pool->take(want); },
                      [&](std::size_t c) { localCommitted = c; });
      } catch (...) {
        localError = std::current_exception();
      }
      localDone = true;
    });
    const bool tty = isatty(fileno(stderr)) == 1;
    const auto tb = Clock::now();
    auto lastReport = Clock::now();
    int finished = 0;  // remote ranks told there is no more work
    auto report = [&](bool final) {
      committed[0] = localCommitted;
      std::size_t sum = 0, lo = SIZE_MAX, hi = 0;
      for (const std::size_t c : committed) {
        sum += c;
        lo = std::min(lo, c);
        hi = std::max(hi, c);
      }
      const std::string extra = "; tiles per rank " + std::to_string(lo) + ".." + std::to_string(hi);
      progressLine(stderr, tty, sum, pool->total(), secondsSince(tb), final, extra);
    };
    while (!(localDone && finished == ranks - 1)) {
      int flag = 0;
      MPI_Status status;
      MPI_Iprobe(MPI_ANY_SOURCE, kTagRequest, MPI_COMM_WORLD, &flag, &status);
      if (flag) {
        std::uint64_t req[2];
        MPI_Recv(req, 2, MPI_UINT64_T, status.MPI_SOURCE, kTagRequest, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
        committed[std::size_t(status.MPI_SOURCE)] = std::size_t(req[0]);
        const std::vector<TileKey> keys = pool->take(std::size_t(req[1]));
        std::vector<std::uint64_t> packed(keys.size());
        for (std::size_t i = 0; i < keys.size(); ++i) packed[i] = keys[i].pack();
        MPI_Send(packed.data(), int(packed.size()), MPI_UINT64_T, status.MPI_SOURCE, kTagWork, MPI_COMM_WORLD);
        if (packed.empty()) ++finished;
      } else {
        std::this_thread::sleep_for(std::chrono::microseconds(200));
      }
      if (!a.quiet && secondsSince(lastReport) >= (tty ? 0.2 : 2.0)) {
        report(false);
        lastReport = Clock::now();
      }
    }
    local.join();
    if (localError) std::rethrow_exception(localError);
  } else {
    std::size_t myCommitted = 0;
    st = bakeLoop(
        body, *mine, o,
        [&](std::size_t want) {
          const std::uint64_t req[2] = {myCommitted, want};
          MPI_Send(req, 2, MPI_UINT64_T, 0, kTagRequest, MPI_COMM_WORLD);
          MPI_Status status;
          MPI_Probe(0, kTagWork, MPI_COMM_WORLD, &status);
          int n = 0;
          MPI_Get_count(&status, MPI_UINT64_T, &n);
          std::vector<std::uint64_t> packed(std::size_t(std::max(n, 0)));
          MPI_Recv(packed.data(), n, MPI_UINT64_T, 0, kTagWork, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
          std::vector<TileKey> keys;
          keys.reserve(packed.size());
          for (const std::uint64_t k : packed) keys.push_back(TileKey::unpack(k));
          return keys;
        },
        [&](std::size_t c) { myCommitted = c; });
  }
  mine.reset();  // closes the part

  // 4. Every rank verifies its own part, all at once; rank 0 gathers each rank's figures: tiles,
  //    time in the loop, time baking, time waiting, rows checked, rows bad, seconds verifying.
  const auto tv = Clock::now();
  std::size_t badRows = 0, checkedRows = 0;
  std::vector<std::uint64_t> partKeys;
  {
    const TileStore part(partPath, StoreMode::ReadOnly, &meta);
    const auto res = part.verify();
    printCorrupt(res);
    std::fflush(stdout);
    checkedRows = res.checked;
    badRows = res.bad.size() + res.badRows.size();
    partKeys = part.keys();  // for the index: rank 0 then reads no part's keys
  }
  // 5a. Rank 0 gathers every part's keys.
  const int myCount = int(partKeys.size());
  std::vector<int> counts(std::size_t(ranks), 0), offsets(std::size_t(ranks), 0);
  MPI_Gather(&myCount, 1, MPI_INT, counts.data(), 1, MPI_INT, 0, MPI_COMM_WORLD);
  std::vector<std::uint64_t> gathered;
  if (rank == 0) {
    long total = 0;
    for (int r = 0; r < ranks; ++r) {
      offsets[std::size_t(r)] = int(total);
      total += counts[std::size_t(r)];
    }
    if (total > INT32_MAX) throw Error("bake --mpi: more than 2^31 tiles in one set");
    gathered.resize(std::size_t(total));
  }
  MPI_Gatherv(partKeys.data(), myCount, MPI_UINT64_T, gathered.data(), counts.data(), offsets.data(), MPI_UINT64_T, 0,
              MPI_COMM_WORLD);
  const double mineFig[7] = {double(st.committed), st.secs, st.bakeSecs, st.waitSecs, double(checkedRows),
                             double(badRows), secondsSince(tv)};
  std::vector<double> all(std::size_t(7 * ranks));
  MPI_Gather(mineFig, 7, MPI_DOUBLE, all.data(), 7, MPI_DOUBLE, 0, MPI_COMM_WORLD);
  int rc = 0;
  if (rank == 0) {
    double tiles = 0, longest = 0, shortest = 1e300, checked = 0, bad = 0, verifySecs = 0;
    for (int r = 0; r < ranks; ++r) {
      const double* f = &all[std::size_t(7 * r)];
      tiles += f[0];
      longest = std::max(longest, f[1]);
      shortest = std::min(shortest, f[1]);
      checked += f[4];
      bad += f[5];
      verifySecs = std::max(verifySecs, f[6]);
    }
    if (!a.quiet && pool->total() > 0) {
      std::fprintf(stderr, "\n");
      std::fflush(stderr);
    }
    std::printf("bake: baked %.0f tiles in %.2f s on %d ranks x %d threads: %.1f tiles/s\n", tiles, longest, ranks,
                st.threads, longest > 0 ? tiles / longest : 0.0);
    for (int r = 0; r < ranks; ++r) {
      const double* f = &all[std::size_t(7 * r)];
      std::printf("bake: rank %d: %.0f tiles (%.1f%%), %.2f s in the loop (baking %.2f s, waiting for commits "
                  "%.2f s), %.1f tiles/s\n",
                  r, f[0], tiles > 0 ? 100.0 * f[0] / tiles : 0.0, f[1], f[2], f[3], f[1] > 0 ? f[0] / f[1] : 0.0);
    }
    std::printf("bake: balance: the first rank finished %.2f s before the last (%.1f%% of the bake)\n",
                longest - shortest, longest > 0 ? 100.0 * (longest - shortest) / longest : 0.0);
    std::printf("bake: verified %.0f rows in %d parts at once, and listed their keys, in %.2f s: %.0f corrupted\n", checked, ranks,
                verifySecs, bad);
    std::fflush(stdout);

    // 5b. The index, from the keys every part holds (parts of an earlier run with more ranks are
    //     listed by indexSet), then the set opened as one store; every selected key must be in
    //     it: in a part before this run, or in one of the parts' keys gathered now.
    const auto ti = Clock::now();
    std::map<std::string, std::vector<std::uint64_t>> known;
    for (int r = 0; r < ranks; ++r) {
      const auto* k0 = gathered.data() + offsets[std::size_t(r)];
      known[std::filesystem::path(TileStore::setPartPath(a.output, r)).filename().string()].assign(
          k0, k0 + counts[std::size_t(r)]);
    }
    const TileStore::SetSummary sum = TileStore::indexSet(a.output, &known);
    const double indexSecs = secondsSince(ti);
    std::printf("bake: indexed %zu parts (%zu tiles, %zu runs of keys, %zu duplicates) in %.2f s: %.0f tiles/s\n",
                sum.parts, sum.tiles, sum.runs, sum.duplicates, indexSecs, indexSecs > 0 ? double(sum.tiles) / indexSecs : 0.0);
    const TileStore out(a.output, StoreMode::ReadOnly, &meta);
    std::size_t missing = 0;
    std::sort(gathered.begin(), gathered.end());
    for (const TileKey& k : selected)
      if (!present.count(k.pack()) && !std::binary_search(gathered.begin(), gathered.end(), k.pack())) ++missing;
    std::printf("bake: %s: %.0f corrupted, %zu of the selection missing\n", a.output.c_str(), bad, missing);
    if (bad > 0 || missing) {
      std::fprintf(stderr, "bake: error: %s did not verify; rerun the same command (it resumes)\n", a.output.c_str());
      rc = 1;
    } else {
      std::uintmax_t bytes = 0;
      for (const auto& path : TileStore::setPartFiles(a.output)) {
        std::error_code ec;
        bytes += std::filesystem::file_size(path, ec);
      }
      std::printf("bake: store set %s: %zu tiles in %zu parts, %llu bytes\n", a.output.c_str(), sum.tiles, sum.parts,
                  static_cast<unsigned long long>(bytes));
      std::printf("bake: total %.2f s (verify %.2f s, index %.2f s)\n", secondsSince(t0), verifySecs, indexSecs);
    }
  }
  quietBarrier();  // the other ranks wait, without spinning, for the index
  return rc;
}

}  // namespace

int runBakeMpi(const Body& body, const BakeArgs& a) {
  if (a.output.empty()) throw Error("bake: -o STORE is required");
  if (!a.shard.empty() || a.shardFromEnv) throw Error("bake: --mpi shares the keys itself; leave out --shard");
  std::error_code ec;
  if (std::filesystem::exists(a.output, ec) && !std::filesystem::is_directory(a.output, ec))
    throw Error("bake: --mpi writes a store set (a folder of parts and an index), and " + a.output +
                " is a single-file store: give another -o, or resume it without --mpi");
  (void)selectKeys(body, 0, a.faces, a.region);  // a malformed selection fails on every rank, before MPI
  int provided = 0;
  MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided);
  int rank = 0, ranks = 1;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &ranks);
  int rc = 0;
  try {
    rc = bakeMpi(body, a, rank, ranks);
  } catch (const std::exception& e) {
    // One rank's failure ends the job (the other ranks would wait for it forever); a rerun of the
    // same command resumes from the parts.
    std::fprintf(stderr, "worldgen: error: bake --mpi, rank %d of %d: %s\n", rank, ranks, e.what());
    std::fflush(stderr);
    MPI_Abort(MPI_COMM_WORLD, 2);
  }
  MPI_Finalize();
  return rc;
}

#endif

}  // namespace regolith::tools
