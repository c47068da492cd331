#pragma once
// A crash-safe, single-file tile store (docs/bake.md): SQLite with a rollback journal
// (synchronous = FULL), one row per Hermite tile, each tile zstd-compressed and guarded by an
// XXH64 checksum: checksum = XXH64(compressed blob, seed = XXH64(uncompressed bytes, seed = packed
// key)). It covers every stored byte (also the few zstd header bits that do not change the
// output), the decoded content, and the row (a blob copied under another key fails). A metadata table carries the format version, the world hash, the
// tile layout (N, padding, projection, twist), the max level and the creator.
//
// Crash safety: every put() is one transaction; a process killed at any moment (kill -9) leaves
// the store holding exactly the batches that committed. A failed write (disk full, I/O error,
// file size limit) rolls the transaction back and throws regolith::Error; the store stays readable.
//
// Thread safety: a TileStore may be shared between threads (all members are const-callable from
// any thread except put/merge, which may also run concurrently). One SQLite connection is
// serialised by an internal mutex; decompression and checksum checks run outside the lock.
//
// A store set is a directory of ordinary stores (its parts, `part-0000`, `part-0001`, ...) and an
// index that gives every range of keys to one part: what `worldgen bake --mpi` writes, one part
// per rank, so that no tile is copied after the bake (docs/bake.md, "Store sets"). The constructor
// opens a directory as one store: every member works on a set as on one file (a put() is one
// transaction per part it touches). indexSet() writes the index from what the parts hold.
#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "regolith/terrain/error.hpp"
#include "regolith/terrain/hermite_tile.hpp"
#include "regolith/terrain/tile_key.hpp"

namespace regolith::terrain {

class Body;
struct WorldDesc;

// XXH64 (the xxHash 64-bit hash, spec-exact; tested against the reference library's values).
std::uint64_t xxh64(const void* data, std::size_t n, std::uint64_t seed = 0);

// The text the world hash is made of: everything that changes what body.bakeTile returns, in a
// canonical form (the height graph's describeGraph, the base shape with the mesh file's bytes
// hashed, every [tiles] key of the world file except max_level, and the tile layout).
std::string worldCanonicalText(const Body& body);
std::uint64_t worldHash(const Body& body);  // xxh64 of worldCanonicalText
std::string hashHex(std::uint64_t h);       // 16 lowercase hex digits

// 2: checksums seeded with the world hash (a row spliced in from another store fails them), and
// rows checked against the store's tile layout before anything is allocated for them.
// 3: billow and ridged layers bake through their SIMD kernels (float lanes), so tiles of worlds
// that use them differ from version 2's in the last bits.
inline constexpr int kTileStoreFormatVersion = 3;

struct TileStoreMeta {
  int formatVersion = kTileStoreFormatVersion;
  std::uint64_t worldHash = 0;
  std::string worldName;
  int N = 0;
  int pad = 0;
  Projection projection = Projection::EquiAngular;
  TwistMode twist = TwistMode::FiniteDifference;
  int maxLevel = 0;        // deepest level the bake that made the store asked for
  std::string creator;     // e.g. "worldgen bake 0.1.0"
  static TileStoreMeta forBody(const Body& body, int maxLevel, std::string creator);
};

// A corrupted tile: what() names the tile key and the store.
class TileCorruptError : public Error {
 public:
  TileCorruptError(const std::string& what, TileKey key) : Error(what), key_(key) {}
  TileKey key() const { return key_; }

 private:
  TileKey key_;
};

enum class StoreMode : std::uint8_t {
  Create,    // a new store; refuses an existing file
  Resume,    // create when absent, else open for writing; the metadata must match
  ReadOnly,  // open an existing store for reading
};

class TileStore {
 public:
  // `expect` (required for Create and Resume, optional for ReadOnly) is checked against the
  // store's metadata: a different format version or world hash (or tile layout) is refused with
  // an Error naming both values. On Resume the stored maxLevel is raised to expect->maxLevel.
  TileStore(const std::string& path, StoreMode mode, const TileStoreMeta* expect = nullptr);
  ~TileStore();
  TileStore(const TileStore&) = delete;
  TileStore& operator=(const TileStore&) = delete;

  const std::string& path() const { return path_; }
  const TileStoreMeta& meta() const { return meta_; }
  bool isSet() const { return !parts_.empty(); }
  std::size_t partCount() const { return parts_.empty() ? 1 : parts_.size(); }

  bool contains(const TileKey& key) const;
  std::size_t count() const;
  std::vector<std::uint64_t> keys() const;  // packed keys, ascending as unsigned

  // The tile, or nullopt when absent. A checksum mismatch or a blob that does not decompress or
  // parse throws TileCorruptError naming the key: never returns garbage.
  std::optional<HermiteTile> get(const TileKey& key) const;

  // Stores a batch in one transaction (replacing tiles with the same key). Throws Error (and
  // rolls back) on any write failure, including a full disk.
  void put(const std::vector<HermiteTile>& tiles);

  // A stored tile as it is on disk: compressed blob + checksum (see the top of this file).
  struct RawTile {
    std::uint64_t key = 0;
    std::uint32_t rawSize = 0;
    std::uint64_t checksum = 0;
    std::vector<std::uint8_t> blob;
  };
  std::optional<RawTile> getRaw(const TileKey& key) const;
  void putRaw(const std::vector<RawTile>& tiles);  // one transaction; blobs are verified first

  // Up to `limit` rows in the store's row order (ascending signed key), after the row with key
  // `after` (from the first row when absent): a sequential scan for merges and verification.
  std::vector<RawTile> rawAfter(std::optional<std::uint64_t> after, std::size_t limit) const;

  // A row ready to be written as it is: made by pack() (a fresh tile, encoded, compressed and
  // checksummed) or by check() (a raw row whose frame, checksum and layout were verified). It
  // carries the world hash it was checksummed for, and put() refuses it for a store of another
  // world. pack() and check() are const and thread-safe, so bakes compress and merges verify on
  // every core while the one SQLite connection only writes.
  class CheckedRow {
   public:
    const RawTile& raw() const { return raw_; }

   private:
    friend class TileStore;
    CheckedRow(RawTile r, std::uint64_t worldHash) : raw_(std::move(r)), worldHash_(worldHash) {}
    RawTile raw_;
    std::uint64_t worldHash_;
  };
  CheckedRow pack(const HermiteTile& t) const;  // throws Error for a tile of another layout
  CheckedRow check(RawTile raw) const;          // throws TileCorruptError naming this store
  void put(const std::vector<CheckedRow>& rows);  // one transaction

  // Checks every tile (checksum, decompression, layout); returns the corrupted keys with reasons.
  struct CheckResult {
    std::size_t checked = 0;
    std::vector<std::pair<TileKey, std::string>> bad;
    std::vector<std::string> badRows;  // rows whose key is no tile key at all (with the reason)
    std::vector<std::size_t> perLevel;  // tiles held at each level 0..max_level
  };
  CheckResult verify() const;

  // Copies the tiles of `other` (same world hash and format required) that this store lacks,
  // verifying each blob; returns the number copied. Tiles present in both must be identical.
  // One sequential scan of `other`; the rows of a batch are verified in parallel (oneTBB) while
  // the previous batch is written, one transaction per batch.
  std::size_t mergeFrom(const TileStore& other, std::size_t batch = 1024);
  // The same for several inputs in turn, listing this store's keys once (a merge of P shards
  // costs the same per tile for any P); returns the number copied from each input.
  std::vector<std::size_t> mergeFrom(const std::vector<const TileStore*>& inputs, std::size_t batch = 1024);

  // Rewrites the file compactly (SQLite VACUUM; transactional, so a kill leaves the old file).
  void compact();
  // The fraction of the file that holds no tile bytes (part-empty pages, free pages, B-tree and
  // row overhead): what compact() could win back, at most. Reads no tile data (the blob lengths
  // come from the row headers).
  double slack() const;

  // Writes the index of the store set in directory `dir` from what its parts (every `part-<digits>`
  // file there) hold, replacing an older index atomically (written to a temporary name, read back,
  // renamed). A key held by several parts goes to the first; the copies must be identical tiles.
  // The parts must be stores of one world and layout. Reads only keys (and the rows of duplicates).
  // `known` gives the keys of parts (by file name) that the caller has listed already: bake --mpi
  // lets every rank list its own part, so that no process reads the keys of all of them.
  struct SetSummary {
    std::size_t parts = 0, tiles = 0, runs = 0, duplicates = 0;
  };
  static SetSummary indexSet(const std::string& dir,
                             const std::map<std::string, std::vector<std::uint64_t>>* known = nullptr);
  static constexpr const char* kSetIndexName = "index";
  // Every part-<digits> store file in `dir` (not their SQLite journals), in part-number order.
  static std::vector<std::string> setPartFiles(const std::string& dir);
  // `dir`/part-NNNN: the name of part `i` of a store set.
  static std::string setPartPath(const std::string& dir, int i);

  // Serialisation used by the store (exposed for tests): uncompressed tile bytes.
  static std::vector<std::uint8_t> encode(const HermiteTile& t);
  static HermiteTile decode(const std::uint8_t* data, std::size_t n, const TileKey& key);

 private:
  struct Impl;
  std::string path_;
  TileStoreMeta meta_;
  std::unique_ptr<Impl> impl_;
  // A store set: its parts, and the runs of its index (run r holds the keys from runStart_[r], as
  // signed integers, to the next run's start, and lives in part runPart_[r]).
  std::vector<std::unique_ptr<TileStore>> parts_;
  std::vector<std::int64_t> runStart_;
  std::vector<std::uint32_t> runPart_;
  void openSet(StoreMode mode, const TileStoreMeta* expect);
  std::size_t runOf(std::uint64_t key) const;
  const TileStore& owner(std::uint64_t key) const { return *parts_[runPart_[runOf(key)]]; }
  // rawAfter with an exclusive upper bound `before` (signed), for one part's share of a run.
  std::vector<RawTile> rawRange(std::optional<std::uint64_t> after, std::optional<std::int64_t> before,
                                std::size_t limit) const;
  HermiteTile unpack(const RawTile& raw, bool texels = true) const;  // texels: decode them too
  void writeMeta(bool begin = true);  // begin: in its own transaction
  // The checksum seed of a row: its key and the store's world hash, so a row is valid only in
  // the place, and the store, it was written for.
  std::uint64_t checksumSeed(std::uint64_t key) const;
};

// Every tile of `tiles` equal bit for bit (key, layout, header doubles, texels).
bool identicalTiles(const HermiteTile& a, const HermiteTile& b);

}  // namespace regolith::terrain
