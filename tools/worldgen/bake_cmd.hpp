#pragma once
// worldgen bake / merge / verify: the tile store commands (docs/bake.md).
#include <chrono>
#include <cstdio>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "regolith/terrain/body.hpp"
#include "regolith/terrain/tile_key.hpp"
#include "regolith/terrain/tile_store.hpp"

namespace regolith::tools {

struct BakeArgs {
  int maxLevel = 0;
  std::string faces;    // "0,1,..." (empty: all six)
  std::string region;   // "lat0,lon0,lat1,lon1" degrees (empty: whole body)
  std::string shard;    // "i/n" (empty: everything)
  bool shardFromEnv = false;  // i/n from the job array's variables (Slurm, Grid Engine, PBS)
  int shardCount = 0;   // n for schedulers that export only the index (PBS); 0: from the environment
  bool mpi = false;     // share the keys dynamically between MPI ranks (bake_mpi.cpp)
  int threads = 0;      // 0: TBB default
  int batch = 0;        // tiles per transaction (0: automatic)
  std::string output;
  bool quiet = false;
  std::string creator = "worldgen bake";
};
int runBake(const terrain::Body& body, const BakeArgs& a);

// `mpirun -n P worldgen bake ... --mpi`: rank 0 hands out batches of keys, every rank bakes into
// its own part of a store set (the output folder) and verifies it, and rank 0 writes the set's
// index (bake_mpi.cpp).
// Throws Error in a build without MPI, saying how to enable it.
int runBakeMpi(const terrain::Body& body, const BakeArgs& a);
// Whether this process was started by an MPI launcher with more than one rank (its variables).
int mpiLauncherRanks();

// The bake loop that bake and bake --mpi share: it asks `next` for up to `want` keys until it
// returns none, bakes and packs each batch on `threads` threads (oneTBB) and commits it to
// `store` in one transaction, the commit overlapping the next batch's bake. `onCommitted`
// gets the running count of committed tiles after each commit.
struct BakeLoopOptions {
  int threads = 0;            // 0: every core
  int batch = 0;              // 0: adaptive, from 4 x threads until a batch takes about 0.25 s
  std::size_t killAfter = 0;  // fault injection (testKillAfter)
};
struct BakeLoopStats {
  std::size_t committed = 0;
  int threads = 0;
  double secs = 0, bakeSecs = 0, waitSecs = 0;
};
BakeLoopStats bakeLoop(const terrain::Body& body, terrain::TileStore& store, const BakeLoopOptions& o,
                       const std::function<std::vector<terrain::TileKey>(std::size_t want)>& next,
                       const std::function<void(std::size_t committed)>& onCommitted);

// Tiles that arrive out of key order leave B-tree pages part empty. A store whose slack
// (TileStore::slack) is at least this fraction is rewritten compactly (VACUUM, one transaction)
// at the end of a bake or an MPI merge; below it VACUUM would cost seconds per GB to win little
// (docs/bake.md: 0.1 % for N = 65 tiles, whose bytes live in full overflow pages).
inline constexpr double kCompactSlack = 0.10;
// Compacts `store` when its slack is at least kCompactSlack; returns the seconds spent. A failed
// compaction is a warning (every tile is committed).
double compactIfWorthIt(terrain::TileStore& store, const char* tool);

// Seconds since t0 on the steady clock (the bake's timings).
double secondsSince(std::chrono::steady_clock::time_point t0);
// One `CORRUPT <key>: <reason>` line (or `CORRUPT row: ...`) per bad row of a verification.
void printCorrupt(const terrain::TileStore::CheckResult& res);

// Fault injection for tests/tools: REGOLITH_BAKE_TEST_KILL_AFTER=K makes the bake SIGKILL itself
// once K tiles are handed to a commit; REGOLITH_BAKE_TEST_KILL_RANK=r limits that to MPI rank r.
std::size_t testKillAfter(int rank);

// Progress on stderr: a bar on a terminal, otherwise a plain line; `extra` is appended.
void progressLine(std::FILE* f, bool tty, std::size_t done, std::size_t total, double secs, bool final,
                  const std::string& extra);

// The shard i/n of a job-array task from its scheduler's variables, read through `env`: Slurm
// (SLURM_ARRAY_TASK_ID, _MIN, _STEP, _COUNT), Grid Engine (SGE_TASK_ID, _FIRST, _LAST,
// _STEPSIZE), PBS Pro / Torque (PBS_ARRAY_INDEX / PBS_ARRAYID, with `countArg` for n). nullopt
// when none is set; Error for values that do not make a shard. countArg > 0 overrides the count.
std::optional<std::pair<int, int>> shardFromEnvironment(const std::function<const char*(const char*)>& env,
                                                        int countArg);

struct MergeArgs {
  std::string output;
  std::vector<std::string> inputs;
};
int runMerge(const MergeArgs& a);

// `worldgen index DIR`: the index of a store set from what its part-NNNN stores hold.
int runIndex(const std::string& dir);

struct VerifyArgs {
  std::string store;
  int bench = 0;  // also time reads and rebakes of this many tiles and compare them bit for bit
};
// `body` may be null (checksums only); with a body the world hash is checked too.
int runVerify(const terrain::Body* body, const VerifyArgs& a);

// Shard i of n of `keys` (--shard i/n): blocks of kShardBlock consecutive keys in the stores' order
// (ascending signed packed key) dealt to the shards in turn, returned in the order of `keys`.
// Every shard gets every level and a mix of costly and cheap tiles, and the shards of a job array
// indexed as a store set (worldgen index) need one index line per block, not one per tile.
inline constexpr std::size_t kShardBlock = 64;
std::vector<terrain::TileKey> shardOf(const std::vector<terrain::TileKey>& keys, int i, int n);

// The tile keys a bake covers, in the bake's deterministic order (level, face, y, x), before
// sharding. Throws Error on a malformed --faces or --region.
std::vector<terrain::TileKey> selectKeys(const terrain::Body& body, int maxLevel,
                                         const std::string& faces, const std::string& region);

}  // namespace regolith::tools
