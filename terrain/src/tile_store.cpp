// The tile store: SQLite + zstd + XXH64. See tile_store.hpp and docs/bake.md.
#include "regolith/terrain/tile_store.hpp"

#include <algorithm>
#include <bit>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <future>
#include <fstream>
#include <iterator>
#include <map>
#include <mutex>
#include <sstream>
#include <string_view>

#include <unistd.h>

#include <sqlite3.h>
#include <tbb/parallel_for.h>
#include <toml++/toml.h>
#include <zstd.h>

#include "regolith/terrain/body.hpp"
#include "regolith/terrain/layers.hpp"
#include "regolith/terrain/world.hpp"

static_assert(std::endian::native == std::endian::little,
              "the tile store's blob layout is written for little-endian machines");

namespace regolith::terrain {

// ---------------------------------------------------------------------------------------------
constexpr std::size_t kHeaderBytes = 4 + 8 + 4 + 4 + 4 + 4 * 8 + 4;  // tile record header

// XXH64 (https://github.com/Cyan4973/xxHash/blob/dev/doc/xxhash_spec.md)
namespace {
constexpr std::uint64_t P1 = 11400714785074694791ULL, P2 = 14029467366897019727ULL,
                        P3 = 1609587929392839161ULL, P4 = 9650029242287828579ULL,
                        P5 = 2870177450012600261ULL;
inline std::uint64_t rd64(const std::uint8_t* p) {
  std::uint64_t v;
  std::memcpy(&v, p, 8);
  return v;
}
inline std::uint32_t rd32(const std::uint8_t* p) {
  std::uint32_t v;
  std::memcpy(&v, p, 4);
  return v;
}
inline std::uint64_t xround(std::uint64_t acc, std::uint64_t in) {
  acc += in * P2;
  acc = std::rotl(acc, 31);
  return acc * P1;
}
inline std::uint64_t xmerge(std::uint64_t acc, std::uint64_t v) {
  acc ^= xround(0, v);
  return acc * P1 + P4;
}
}  // namespace

std::uint64_t xxh64(const void* data, std::size_t n, std::uint64_t seed) {
  const auto* p = static_cast<const std::uint8_t*>(data);
  const std::uint8_t* end = p + n;
  std::uint64_t h;
  if (n >= 32) {
    std::uint64_t v1 = seed + P1 + P2, v2 = seed + P2, v3 = seed, v4 = seed - P1;
    const std::uint8_t* limit = end - 32;
    do {
      v1 = xround(v1, rd64(p));
      v2 = xround(v2, rd64(p + 8));
      v3 = xround(v3, rd64(p + 16));
      v4 = xround(v4, rd64(p + 24));
      p += 32;
    } while (p <= limit);
    h = std::rotl(v1, 1) + std::rotl(v2, 7) + std::rotl(v3, 12) + std::rotl(v4, 18);
    h = xmerge(h, v1);
    h = xmerge(h, v2);
    h = xmerge(h, v3);
    h = xmerge(h, v4);
  } else {
    h = seed + P5;
  }
  h += static_cast<std::uint64_t>(n);
  while (p + 8 <= end) {
    h ^= xround(0, rd64(p));
    h = std::rotl(h, 27) * P1 + P4;
    p += 8;
  }
  if (p + 4 <= end) {
    h ^= static_cast<std::uint64_t>(rd32(p)) * P1;
    h = std::rotl(h, 23) * P2 + P3;
    p += 4;
  }
  while (p < end) {
    h ^= static_cast<std::uint64_t>(*p) * P5;
    h = std::rotl(h, 11) * P1;
    ++p;
  }
  h ^= h >> 33;
  h *= P2;
  h ^= h >> 29;
  h *= P3;
  h ^= h >> 32;
  return h;
}

std::string hashHex(std::uint64_t h) {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(h));
  return buf;
}

// ---------------------------------------------------------------------------------------------
// World hash
namespace {
std::string fileHash(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) return "unreadable:" + path;
  const std::string bytes((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  return hashHex(xxh64(bytes.data(), bytes.size())) + " (" + std::to_string(bytes.size()) + " bytes)";
}
std::string showD(double v) {
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}
}  // namespace

std::string worldCanonicalText(const Body& body) {
  const WorldDesc& w = body.desc();
  std::ostringstream os;
  os << "regolith world hash v1\n";
  // What a tile holds depends on the band-limit rule as well as on the world: a store baked under
  // another rule is refused by its hash.
  os << "band limit rule 3 (per-kind margins, last octave faded in, the mean of what is left out kept)\n";
  os << "shape " << toString(w.shape.kind) << " radius " << showD(w.shape.radiusMeters) << " a "
     << showD(w.shape.equatorialMeters) << " f " << showD(w.shape.flattening) << "\n";
  if (w.shape.kind == ShapeKind::Sh) {
    os << "sh " << toString(w.shape.sh.basis) << (w.shape.sh.legacy ? " legacy" : "") << " order "
       << w.shape.sh.order << " offset " << showD(w.shape.shOffset) << " scale " << showD(w.shape.shScale)
       << " coefficients";
    for (double c : w.shape.sh.coefficients) os << " " << showD(c);
    os << "\n";
  }
  if (w.shape.kind == ShapeKind::Mesh)
    os << "mesh " << fileHash(w.shape.meshPath) << " scale " << showD(w.shape.meshScale)
       << " voxel " << showD(w.shape.meshVoxelMeters) << "\n";
  os << "tiles N " << w.tiles.N << " pad " << w.tiles.pad << " projection "
     << toString(w.tiles.projection) << " twist " << toString(w.tiles.twist) << "\n";
  // Every [tiles] key of the world file (toml++ tables iterate in key order), so settings this
  // code does not know by name (band limiting, future options) still change the hash. max_level
  // only says how deep to go; it does not change any tile, so it is left out.
  std::error_code ec;
  if (!w.file.empty() && std::filesystem::is_regular_file(w.file, ec)) {
    try {
      const toml::table top = toml::parse_file(w.file);
      if (const toml::table* t = top["tiles"].as_table()) {
        for (const auto& [k, v] : *t) {
          if (k.str() == "max_level") continue;
          std::ostringstream vs;
          v.visit([&](const auto& node) { vs << node; });
          os << "tiles." << k.str() << " = " << vs.str() << "\n";
        }
      }
    } catch (const std::exception&) {
      os << "tiles table: unparsable\n";
    }
  } else {
    os << "tiles table: not from a file (known fields only)\n";
  }
  os << "graph\n" << describeGraph(body.tileFunction()) << "\n";
  return os.str();
}

std::uint64_t worldHash(const Body& body) {
  const std::string s = worldCanonicalText(body);
  return xxh64(s.data(), s.size());
}

TileStoreMeta TileStoreMeta::forBody(const Body& body, int maxLevel, std::string creator) {
  TileStoreMeta m;
  m.worldHash = terrain::worldHash(body);
  m.worldName = body.desc().name;
  m.N = body.desc().tiles.N;
  m.pad = body.desc().tiles.pad;
  m.projection = body.desc().tiles.projection;
  m.twist = body.desc().tiles.twist;
  m.maxLevel = maxLevel;
  m.creator = std::move(creator);
  return m;
}

// ---------------------------------------------------------------------------------------------
// Tile encoding. Little-endian:
//   "RGT1" | u64 key | i32 N | i32 pad | u8 projection | u8 twist | u16 0 |
//   f64 heightRef minHeight maxHeight maxSlopeRad | u32 texel count | texels (4 x f32 each)
namespace {
template <class T>
void putLE(std::vector<std::uint8_t>& b, const T& v) {
  const auto* p = reinterpret_cast<const std::uint8_t*>(&v);
  b.insert(b.end(), p, p + sizeof(T));
}
template <class T>
T take(const std::uint8_t*& p) {
  T v;
  std::memcpy(&v, p, sizeof(T));
  p += sizeof(T);
  return v;
}
// Before compression the texels are rearranged (lossless): channel planes (all H, all S, ...),
// each plane as the wrapping difference of consecutive float bit patterns (smooth fields give
// small differences), then byte planes (all low bytes, ..., all high bytes) so zstd sees long runs
// of near-zero high bytes. The header bytes are left in place.
void shuffle(const std::uint8_t* in, std::uint8_t* out, std::size_t n, bool forward) {
  if (n < kHeaderBytes || (n - kHeaderBytes) % 16 != 0) {
    std::memcpy(out, in, n);
    return;
  }
  std::memcpy(out, in, kHeaderBytes);
  const std::size_t count = (n - kHeaderBytes) / 16, m = 4 * count;
  const std::uint8_t* a = in + kHeaderBytes;
  std::uint8_t* b = out + kHeaderBytes;
  std::vector<std::uint32_t> w(m);
  if (forward) {
    for (int c = 0; c < 4; ++c) {
      std::uint32_t prev = 0;
      for (std::size_t k = 0; k < count; ++k) {
        const std::uint32_t v = rd32(a + 16 * k + 4 * c);
        w[c * count + k] = v - prev;
        prev = v;
      }
    }
    for (std::size_t i = 0; i < m; ++i)
      for (std::size_t k = 0; k < 4; ++k) b[k * m + i] = static_cast<std::uint8_t>(w[i] >> (8 * k));
  } else {
    for (std::size_t i = 0; i < m; ++i) {
      std::uint32_t v = 0;
      for (std::size_t k = 0; k < 4; ++k) v |= std::uint32_t(a[k * m + i]) << (8 * k);
      w[i] = v;
    }
    for (int c = 0; c < 4; ++c) {
      std::uint32_t prev = 0;
      for (std::size_t k = 0; k < count; ++k) {
        prev += w[c * count + k];
        std::memcpy(b + 16 * k + 4 * c, &prev, 4);
      }
    }
  }
}
constexpr int kZstdLevel = 3;
}  // namespace

std::vector<std::uint8_t> TileStore::encode(const HermiteTile& t) {
  std::vector<std::uint8_t> b;
  b.reserve(kHeaderBytes + t.texels.size() * 16);
  b.insert(b.end(), {'R', 'G', 'T', '1'});
  putLE(b, t.key.pack());
  putLE(b, std::int32_t(t.N));
  putLE(b, std::int32_t(t.pad));
  putLE(b, std::uint8_t(t.projection));
  putLE(b, std::uint8_t(t.twist));
  putLE(b, std::uint16_t(0));
  putLE(b, t.heightRef);
  putLE(b, t.minHeight);
  putLE(b, t.maxHeight);
  putLE(b, t.maxSlopeRad);
  putLE(b, std::uint32_t(t.texels.size()));
  for (const auto& v : t.texels)
    for (int c = 0; c < 4; ++c) putLE(b, float(v[c]));
  return b;
}

namespace {
// A tile record's header and size checked and read; its texels too when `texels` (a merge or a
// verify checks records without keeping their texels).
HermiteTile decodeRecord(const std::uint8_t* data, std::size_t n, const TileKey& key, bool texels);
}  // namespace

HermiteTile TileStore::decode(const std::uint8_t* data, std::size_t n, const TileKey& key) {
  return decodeRecord(data, n, key, true);
}

namespace {
HermiteTile decodeRecord(const std::uint8_t* data, std::size_t n, const TileKey& key, bool texels) {
  auto bad = [&](const std::string& why) {
    return TileCorruptError("tile " + key.toString() + ": " + why, key);
  };
  if (n < kHeaderBytes || std::memcmp(data, "RGT1", 4) != 0) throw bad("not a tile record");
  const std::uint8_t* p = data + 4;
  HermiteTile t;
  const auto packed = take<std::uint64_t>(p);
  if (packed != key.pack()) throw bad("record holds key " + hashHex(packed));
  t.key = key;
  t.N = take<std::int32_t>(p);
  t.pad = take<std::int32_t>(p);
  const auto proj = take<std::uint8_t>(p), twist = take<std::uint8_t>(p);
  (void)take<std::uint16_t>(p);
  if (t.N < kMinTileN || t.N > kMaxTileN || t.pad < 0 || t.pad > kMaxTilePad || proj > 1 || twist > 1)
    throw bad("bad layout");
  t.projection = static_cast<Projection>(proj);
  t.twist = static_cast<TwistMode>(twist);
  t.heightRef = take<double>(p);
  t.minHeight = take<double>(p);
  t.maxHeight = take<double>(p);
  t.maxSlopeRad = take<double>(p);
  const auto count = take<std::uint32_t>(p);
  const std::size_t s = std::size_t(t.N + 2 * t.pad);
  if (count != s * s || n != kHeaderBytes + std::size_t(count) * 16) throw bad("bad texel count");
  if (!texels) return t;
  t.texels.resize(count);
  for (auto& v : t.texels)
    for (int c = 0; c < 4; ++c) v[c] = take<float>(p);
  return t;
}
}  // namespace

bool identicalTiles(const HermiteTile& a, const HermiteTile& b) {
  return TileStore::encode(a) == TileStore::encode(b);
}

// ---------------------------------------------------------------------------------------------
// SQLite
namespace {
struct Stmt {
  sqlite3_stmt* s = nullptr;
  ~Stmt() { sqlite3_finalize(s); }
};

const char* codeName(int rc) {
  switch (rc & 0xff) {
    case SQLITE_FULL: return "SQLITE_FULL: the disk is full";
    case SQLITE_IOERR: return "SQLITE_IOERR: a write or read failed (disk full, file size limit or device error)";
    case SQLITE_READONLY: return "SQLITE_READONLY";
    case SQLITE_BUSY: return "SQLITE_BUSY: another process holds the store";
    case SQLITE_CORRUPT: return "SQLITE_CORRUPT: the file is damaged";
    case SQLITE_NOTADB: return "SQLITE_NOTADB: not an SQLite file";
    case SQLITE_CANTOPEN: return "SQLITE_CANTOPEN";
    default: return sqlite3_errstr(rc);
  }
}
}  // namespace

struct TileStore::Impl {
  sqlite3* db = nullptr;
  mutable std::mutex mu;
  Stmt get, has, ins;
  Stmt range[4];  // rawRange's four queries (no bound, after, before, both)
  std::string path;
  bool readOnly = false;

  [[noreturn]] void fail(const std::string& what, int rc) const {
    std::string msg = "tile store " + path + ": " + what + ": " + codeName(rc);
    if (db) msg += std::string(" (") + sqlite3_errmsg(db) + ")";
    throw Error(msg);
  }
  void exec(const char* sql, const char* what) {
    char* err = nullptr;
    const int rc = sqlite3_exec(db, sql, nullptr, nullptr, &err);
    if (err) sqlite3_free(err);
    if (rc != SQLITE_OK) fail(what, rc);
  }
  void prepare(Stmt& s, const char* sql) {
    const int rc = sqlite3_prepare_v2(db, sql, -1, &s.s, nullptr);
    if (rc != SQLITE_OK) fail(std::string("preparing ") + sql, rc);
  }
  ~Impl() {
    sqlite3_finalize(get.s);
    get.s = nullptr;
    sqlite3_finalize(has.s);
    has.s = nullptr;
    sqlite3_finalize(ins.s);
    ins.s = nullptr;
    for (Stmt& r : range) {
      sqlite3_finalize(r.s);
      r.s = nullptr;
    }
    if (db) sqlite3_close(db);
  }
  // Rolls back an open transaction after a failure (the store keeps what committed before) and
  // throws, with SQLite's message for the failure (taken before the rollback replaces it).
  [[noreturn]] void failAndRollBack(const std::string& what, int rc) {
    std::string msg = db ? sqlite3_errmsg(db) : "";
    if (db && sqlite3_system_errno(db) != 0) msg += std::string("; system: ") + std::strerror(sqlite3_system_errno(db));
    if (db && !sqlite3_get_autocommit(db)) sqlite3_exec(db, "ROLLBACK", nullptr, nullptr, nullptr);
    throw Error("tile store " + path + ": " + what + ": " + codeName(rc) + " (" + msg + ")");
  }
};

namespace {
// A metadata value; found = false when the row or the table is absent. Other failures (a locked
// or damaged file) throw.
// A metadata integer, read whole and in [lo, hi].
int metaInt(const std::string& path, const char* key, const std::string& v, int lo, int hi) {
  char* end = nullptr;
  errno = 0;
  const long x = std::strtol(v.c_str(), &end, 10);
  if (v.empty() || end != v.c_str() + v.size() || errno == ERANGE || x < lo || x > hi)
    throw Error("tile store " + path + ": metadata '" + key + "' is '" + v + "', not an integer in [" +
                std::to_string(lo) + ", " + std::to_string(hi) + "]");
  return int(x);
}

std::string metaValue(sqlite3* db, const std::string& path, const std::string& key, bool& found) {
  sqlite3_stmt* s = nullptr;
  found = false;
  std::string v;
  int rc = sqlite3_prepare_v2(db, "SELECT value FROM meta WHERE key = ?", -1, &s, nullptr);
  if (rc != SQLITE_OK) {
    const std::string msg = sqlite3_errmsg(db);
    sqlite3_finalize(s);
    if (msg.find("no such table") != std::string::npos) return v;
    throw Error("tile store " + path + ": cannot read the metadata: " + codeName(rc) + " (" + msg + ")");
  }
  sqlite3_bind_text(s, 1, key.c_str(), -1, SQLITE_TRANSIENT);
  rc = sqlite3_step(s);
  if (rc == SQLITE_ROW) {
    found = true;
    const auto* text = reinterpret_cast<const char*>(sqlite3_column_text(s, 0));
    if (text) v = text;  // a NULL value (a crafted store) reads as empty, and fails its check
  } else if (rc != SQLITE_DONE) {
    const std::string msg = sqlite3_errmsg(db);
    sqlite3_finalize(s);
    throw Error("tile store " + path + ": cannot read the metadata: " + codeName(rc) + " (" + msg + ")");
  }
  sqlite3_finalize(s);
  return v;
}

// A writer killed mid-transaction leaves a hot journal that only a read-write connection can roll
// back. Before a read-only open, let one do that (it restores the last committed state; when the
// file is not writable the read-only open reports the problem).
void rollBackHotJournal(const std::string& path) {
  std::error_code ec;
  const auto j = path + "-journal";
  if (!std::filesystem::exists(j, ec) || std::filesystem::file_size(j, ec) == 0) return;
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(path.c_str(), &db, SQLITE_OPEN_READWRITE, nullptr) == SQLITE_OK) {
    sqlite3_busy_timeout(db, 30000);
    sqlite3_exec(db, "SELECT COUNT(*) FROM sqlite_master", nullptr, nullptr, nullptr);
  }
  sqlite3_close(db);
}
}  // namespace

TileStore::TileStore(const std::string& path, StoreMode mode, const TileStoreMeta* expect)
    : path_(path), impl_(std::make_unique<Impl>()) {
  impl_->path = path;
  std::error_code ec;
  const bool exists = std::filesystem::exists(path, ec);
  if (exists && std::filesystem::is_directory(path, ec)) {
    if (mode == StoreMode::Create)
      throw Error("tile store " + path + ": already exists (use resume, or remove it)");
    if (mode != StoreMode::ReadOnly && !expect)
      throw Error("tile store " + path + ": creating or resuming needs the world's metadata");
    openSet(mode, expect);
    return;
  }
  if (mode == StoreMode::Create && exists)
    throw Error("tile store " + path + ": already exists (use resume, or remove it)");
  if (mode == StoreMode::ReadOnly && !exists) throw Error("tile store " + path + ": no such file");
  if (mode != StoreMode::ReadOnly && !expect)
    throw Error("tile store " + path + ": creating or resuming needs the world's metadata");
  bool fresh = !exists;
  impl_->readOnly = mode == StoreMode::ReadOnly;
  if (impl_->readOnly) rollBackHotJournal(path);
  const int flags = (impl_->readOnly ? SQLITE_OPEN_READONLY : SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE) |
                    SQLITE_OPEN_FULLMUTEX;
  const int rc = sqlite3_open_v2(path.c_str(), &impl_->db, flags, nullptr);
  if (rc != SQLITE_OK) impl_->fail("cannot open", rc);
  sqlite3_busy_timeout(impl_->db, 30000);
  sqlite3_extended_result_codes(impl_->db, 1);
  // Page size, set before the first table is created: small tiles (a quarter page or less) pack
  // several to a 64 kB page; larger ones spill into overflow pages, where 4 kB pages waste the
  // least (under 4 kB per tile).
  // An existing file without any table (0 bytes, or a bare SQLite file) is a fresh store for a
  // writer: nothing can have been committed into it.
  if (!fresh && !impl_->readOnly) {
    Stmt q;
    impl_->prepare(q, "SELECT COUNT(*) FROM sqlite_master");
    if (sqlite3_step(q.s) == SQLITE_ROW && sqlite3_column_int64(q.s, 0) == 0) fresh = true;
  }
  // Another program's database is refused before anything in it changes (the journal mode
  // included): a store that is not fresh must hold our meta table's format_version.
  if (!fresh) {
    bool found = false;
    (void)metaValue(impl_->db, path, "format_version", found);
    Stmt q;
    impl_->prepare(q, "SELECT COUNT(*) FROM sqlite_master");
    const bool empty = sqlite3_step(q.s) == SQLITE_ROW && sqlite3_column_int64(q.s, 0) == 0;
    if (!found && !empty)
      throw Error("tile store " + path + ": not a Regolith tile store (no format_version in a meta "
                  "table); it was not changed");
  }
  if (!impl_->readOnly) {
    // Rollback journal (the store stays one file at rest) and a full sync at every commit.
    impl_->exec("PRAGMA journal_mode = DELETE", "setting the journal mode");
    impl_->exec("PRAGMA synchronous = FULL", "setting synchronous");
  }
  if (fresh) {
    const std::size_t s = std::size_t(expect->N + 2 * expect->pad), raw = kHeaderBytes + s * s * 16;
    impl_->exec(raw * 4 <= 65536 ? "PRAGMA page_size = 65536" : "PRAGMA page_size = 4096",
                "setting the page size");
  }
  if (fresh) {
    // Tables and metadata in one transaction: a store killed while being created is either
    // absent or complete.
    impl_->exec(
        "BEGIN IMMEDIATE;"
        "CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);"
        "CREATE TABLE tiles (key INTEGER PRIMARY KEY, face INTEGER NOT NULL, level INTEGER NOT NULL,"
        " x INTEGER NOT NULL, y INTEGER NOT NULL, raw_size INTEGER NOT NULL,"
        " checksum INTEGER NOT NULL, data BLOB NOT NULL);",
        "creating the tables");
    meta_ = *expect;
    writeMeta(false);
  } else {
    bool found = false;
    const std::string fv = metaValue(impl_->db, path, "format_version", found);
    if (!found) {
      Stmt q;
      impl_->prepare(q, "SELECT COUNT(*) FROM sqlite_master");
      if (sqlite3_step(q.s) == SQLITE_ROW && sqlite3_column_int64(q.s, 0) == 0)
        throw Error("tile store " + path + ": empty: the bake that made it was stopped before its "
                    "first commit; rerun the bake (it starts afresh)");
      throw Error("tile store " + path + ": not a Regolith tile store (no format_version in a meta table)");
    }
    TileStoreMeta m;
    m.formatVersion = metaInt(path, "format_version", fv, 0, 1 << 20);
    if (m.formatVersion != kTileStoreFormatVersion)
      throw Error("tile store " + path + ": format version " + fv + ", this build reads version " +
                  std::to_string(kTileStoreFormatVersion) + "; rebake the store");
    auto get = [&](const char* k) {
      bool f = false;
      std::string v = metaValue(impl_->db, path, k, f);
      if (!f) throw Error("tile store " + path + ": metadata lacks '" + k + "'");
      return v;
    };
    // Every value checked, so odd metadata is an error, never a layout nothing else expects.
    const std::string wh = get("world_hash");
    if (wh.size() != 16 || wh.find_first_not_of("0123456789abcdef") != std::string::npos)
      throw Error("tile store " + path + ": metadata 'world_hash' is '" + wh + "', not 16 hex digits");
    m.worldHash = std::stoull(wh, nullptr, 16);
    m.worldName = get("world_name");
    m.N = metaInt(path, "N", get("N"), kMinTileN, kMaxTileN);
    m.pad = metaInt(path, "pad", get("pad"), kMinTilePad, kMaxTilePad);
    const std::string pr = get("projection"), tw = get("twist");
    if (pr != toString(Projection::Gnomonic) && pr != toString(Projection::EquiAngular))
      throw Error("tile store " + path + ": metadata 'projection' is '" + pr + "'");
    if (tw != toString(TwistMode::Zero) && tw != toString(TwistMode::FiniteDifference))
      throw Error("tile store " + path + ": metadata 'twist' is '" + tw + "'");
    m.projection = pr == toString(Projection::Gnomonic) ? Projection::Gnomonic : Projection::EquiAngular;
    m.twist = tw == toString(TwistMode::Zero) ? TwistMode::Zero : TwistMode::FiniteDifference;
    m.maxLevel = metaInt(path, "max_level", get("max_level"), 0, kMaxTileLevel);
    m.creator = get("creator");
    meta_ = m;
    if (expect) {
      if (expect->worldHash != m.worldHash)
        throw Error("tile store " + path + ": made from another world: the store's world hash is " +
                    hashHex(m.worldHash) + " ('" + m.worldName + "'), this world's is " +
                    hashHex(expect->worldHash) + " ('" + expect->worldName +
                    "'); use a new store, or the world that made it");
      if (expect->N != m.N || expect->pad != m.pad || expect->projection != m.projection ||
          expect->twist != m.twist)
        throw Error("tile store " + path + ": tile layout differs (store N=" + std::to_string(m.N) +
                    " pad=" + std::to_string(m.pad) + ", world N=" + std::to_string(expect->N) +
                    " pad=" + std::to_string(expect->pad) + ")");
      if (!impl_->readOnly && expect->maxLevel > m.maxLevel) {
        meta_.maxLevel = expect->maxLevel;
        writeMeta();
      }
    }
  }
  impl_->prepare(impl_->get, "SELECT raw_size, checksum, data FROM tiles WHERE key = ?");
  impl_->prepare(impl_->has, "SELECT 1 FROM tiles WHERE key = ?");
  if (!impl_->readOnly)
    impl_->prepare(impl_->ins,
                   "INSERT OR REPLACE INTO tiles (key, face, level, x, y, raw_size, checksum, data)"
                   " VALUES (?, ?, ?, ?, ?, ?, ?, ?)");
}

TileStore::~TileStore() = default;

void TileStore::writeMeta(bool begin) {
  if (isSet()) {
    for (auto& part : parts_) {
      part->meta_.maxLevel = std::max(part->meta_.maxLevel, meta_.maxLevel);
      part->writeMeta(begin);
    }
    return;
  }
  std::lock_guard<std::mutex> lk(impl_->mu);
  const std::pair<const char*, std::string> rows[] = {
      {"format_version", std::to_string(meta_.formatVersion)},
      {"world_hash", hashHex(meta_.worldHash)},
      {"world_name", meta_.worldName},
      {"N", std::to_string(meta_.N)},
      {"pad", std::to_string(meta_.pad)},
      {"projection", toString(meta_.projection)},
      {"twist", toString(meta_.twist)},
      {"max_level", std::to_string(meta_.maxLevel)},
      {"creator", meta_.creator},
  };
  Stmt s;
  impl_->prepare(s, "INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)");
  if (begin) impl_->exec("BEGIN IMMEDIATE", "starting the metadata transaction");
  for (const auto& [k, v] : rows) {
    sqlite3_reset(s.s);
    sqlite3_bind_text(s.s, 1, k, -1, SQLITE_STATIC);
    sqlite3_bind_text(s.s, 2, v.c_str(), -1, SQLITE_TRANSIENT);
    const int rc = sqlite3_step(s.s);
    if (rc != SQLITE_DONE) {
      impl_->failAndRollBack("writing the metadata", rc);
    }
  }
  const int rc = sqlite3_exec(impl_->db, "COMMIT", nullptr, nullptr, nullptr);
  if (rc != SQLITE_OK) {
    impl_->failAndRollBack("committing the metadata", rc);
  }
}

bool TileStore::contains(const TileKey& key) const {
  if (isSet()) return owner(key.pack()).contains(key);
  std::lock_guard<std::mutex> lk(impl_->mu);
  sqlite3_stmt* s = impl_->has.s;
  sqlite3_reset(s);
  sqlite3_bind_int64(s, 1, static_cast<sqlite3_int64>(key.pack()));
  const int rc = sqlite3_step(s);
  sqlite3_reset(s);
  if (rc == SQLITE_ROW) return true;
  if (rc == SQLITE_DONE) return false;
  impl_->fail("looking up tile " + key.toString(), rc);
}

std::size_t TileStore::count() const {
  if (isSet()) return keys().size();
  std::lock_guard<std::mutex> lk(impl_->mu);
  Stmt s;
  impl_->prepare(s, "SELECT COUNT(*) FROM tiles");
  const int rc = sqlite3_step(s.s);
  if (rc != SQLITE_ROW) impl_->fail("counting tiles", rc);
  return static_cast<std::size_t>(sqlite3_column_int64(s.s, 0));
}

std::vector<std::uint64_t> TileStore::keys() const {
  if (isSet()) {
    // A part's rows outside its runs (copies of another part's tiles) are not the set's.
    std::vector<std::uint64_t> out;
    for (std::size_t p = 0; p < parts_.size(); ++p)
      for (const std::uint64_t k : parts_[p]->keys())
        if (runPart_[runOf(k)] == p) out.push_back(k);
    std::sort(out.begin(), out.end());
    return out;
  }
  std::lock_guard<std::mutex> lk(impl_->mu);
  Stmt s;
  impl_->prepare(s, "SELECT key FROM tiles");
  std::vector<std::uint64_t> out;
  int rc;
  while ((rc = sqlite3_step(s.s)) == SQLITE_ROW)
    out.push_back(static_cast<std::uint64_t>(sqlite3_column_int64(s.s, 0)));
  if (rc != SQLITE_DONE) impl_->fail("listing tiles", rc);
  std::sort(out.begin(), out.end());
  return out;
}

std::optional<TileStore::RawTile> TileStore::getRaw(const TileKey& key) const {
  if (isSet()) return owner(key.pack()).getRaw(key);
  std::lock_guard<std::mutex> lk(impl_->mu);
  sqlite3_stmt* s = impl_->get.s;
  sqlite3_reset(s);
  sqlite3_bind_int64(s, 1, static_cast<sqlite3_int64>(key.pack()));
  const int rc = sqlite3_step(s);
  if (rc == SQLITE_DONE) {
    sqlite3_reset(s);
    return std::nullopt;
  }
  if (rc != SQLITE_ROW) {
    sqlite3_reset(s);
    impl_->fail("reading tile " + key.toString(), rc);
  }
  RawTile r;
  r.key = key.pack();
  r.rawSize = static_cast<std::uint32_t>(sqlite3_column_int64(s, 0));
  r.checksum = static_cast<std::uint64_t>(sqlite3_column_int64(s, 1));
  const auto* p = static_cast<const std::uint8_t*>(sqlite3_column_blob(s, 2));
  const int n = sqlite3_column_bytes(s, 2);
  r.blob.assign(p, p + n);
  sqlite3_reset(s);
  return r;
}

std::uint64_t TileStore::checksumSeed(std::uint64_t key) const {
  const std::uint64_t words[2] = {key, meta_.worldHash};
  return xxh64(words, sizeof words, 0);
}

HermiteTile TileStore::unpack(const RawTile& raw, bool texels) const {
  const TileKey key = TileKey::unpack(raw.key);
  auto bad = [&](const std::string& why) {
    return TileCorruptError("tile store " + path_ + ": tile " + key.toString() +
                                " is corrupted (" + why + "); it is not used. Delete the row or "
                                "rebake: `worldgen bake` resumes and fills it in",
                            key);
  };
  // Sized before anything is allocated: every row of this store holds one tile of its layout.
  const std::size_t side = std::size_t(meta_.N + 2 * meta_.pad);
  const std::size_t expected = kHeaderBytes + side * side * 16;
  if (raw.rawSize != expected)
    throw bad("its size " + std::to_string(raw.rawSize) + " is not the store's tile size " + std::to_string(expected));
  if (raw.blob.size() > ZSTD_compressBound(expected)) throw bad("the compressed blob is larger than a tile can be");
  const unsigned long long frame = ZSTD_getFrameContentSize(raw.blob.data(), raw.blob.size());
  if (frame == ZSTD_CONTENTSIZE_ERROR || frame == ZSTD_CONTENTSIZE_UNKNOWN || frame != raw.rawSize)
    throw bad("the compressed blob is damaged");
  // Scratch per thread: merges and verifies check every row without allocating for it.
  thread_local std::vector<std::uint8_t> shuffled, bytes;
  shuffled.resize(raw.rawSize);
  bytes.resize(raw.rawSize);
  const std::size_t got = ZSTD_decompress(shuffled.data(), shuffled.size(), raw.blob.data(), raw.blob.size());
  if (ZSTD_isError(got) || got != raw.rawSize)
    throw bad(std::string("decompression failed: ") + (ZSTD_isError(got) ? ZSTD_getErrorName(got) : "short"));
  shuffle(shuffled.data(), bytes.data(), bytes.size(), false);
  const std::uint64_t sum =
      xxh64(raw.blob.data(), raw.blob.size(), xxh64(bytes.data(), bytes.size(), checksumSeed(raw.key)));
  if (sum != raw.checksum)
    throw bad("checksum mismatch: stored " + hashHex(raw.checksum) + ", computed " + hashHex(sum));
  HermiteTile t;
  try {
    t = decodeRecord(bytes.data(), bytes.size(), key, texels);
  } catch (const TileCorruptError& e) {
    throw bad(e.what());
  }
  if (t.N != meta_.N || t.pad != meta_.pad || t.projection != meta_.projection || t.twist != meta_.twist)
    throw bad("its layout (N=" + std::to_string(t.N) + ", pad " + std::to_string(t.pad) +
              ") is not the store's (N=" + std::to_string(meta_.N) + ", pad " + std::to_string(meta_.pad) + ")");
  return t;
}

std::optional<HermiteTile> TileStore::get(const TileKey& key) const {
  auto raw = getRaw(key);
  if (!raw) return std::nullopt;
  return unpack(*raw);  // outside the lock
}

TileStore::CheckedRow TileStore::check(RawTile raw) const {
  (void)unpack(raw, false);  // frame, checksum, layout
  return CheckedRow(std::move(raw), meta_.worldHash);
}

TileStore::CheckedRow TileStore::pack(const HermiteTile& t) const {
  if (t.N != meta_.N || t.pad != meta_.pad || t.projection != meta_.projection || t.twist != meta_.twist)
    throw Error("tile store " + path_ + ": tile " + t.key.toString() +
                " has another layout than the store (N=" + std::to_string(t.N) + ", store N=" +
                std::to_string(meta_.N) + ")");
  const auto bytes = encode(t);
  std::vector<std::uint8_t> shuffled(bytes.size());
  shuffle(bytes.data(), shuffled.data(), bytes.size(), true);
  RawTile r;
  r.key = t.key.pack();
  r.rawSize = static_cast<std::uint32_t>(bytes.size());
  const std::uint64_t content = xxh64(bytes.data(), bytes.size(), checksumSeed(r.key));
  r.blob.resize(ZSTD_compressBound(shuffled.size()));
  const std::size_t n = ZSTD_compress(r.blob.data(), r.blob.size(), shuffled.data(), shuffled.size(), kZstdLevel);
  if (ZSTD_isError(n)) throw Error(std::string("zstd: ") + ZSTD_getErrorName(n));
  r.blob.resize(n);
  r.checksum = xxh64(r.blob.data(), r.blob.size(), content);
  return CheckedRow(std::move(r), meta_.worldHash);
}

void TileStore::putRaw(const std::vector<RawTile>& tiles) {
  std::vector<CheckedRow> rows;
  rows.reserve(tiles.size());
  for (const auto& r : tiles) rows.push_back(check(r));  // never write a bad blob
  put(rows);
}

void TileStore::put(const std::vector<HermiteTile>& tiles) {
  std::vector<CheckedRow> rows;
  rows.reserve(tiles.size());
  for (const auto& t : tiles) rows.push_back(pack(t));
  put(rows);
}

void TileStore::put(const std::vector<CheckedRow>& rows) {
  if (isSet()) {
    // Each row to the part that owns its key: one transaction per part.
    std::vector<std::vector<CheckedRow>> per(parts_.size());
    for (const auto& row : rows) per[runPart_[runOf(row.raw_.key)]].push_back(row);
    for (std::size_t p = 0; p < parts_.size(); ++p)
      if (!per[p].empty()) parts_[p]->put(per[p]);
    return;
  }
  if (impl_->readOnly) throw Error("tile store " + path_ + ": opened read-only");
  for (const auto& row : rows)
    if (row.worldHash_ != meta_.worldHash)
      throw Error("tile store " + path_ + ": tile " + TileKey::unpack(row.raw_.key).toString() +
                  " was checksummed for world hash " + hashHex(row.worldHash_) + ", this store's is " +
                  hashHex(meta_.worldHash));
  std::lock_guard<std::mutex> lk(impl_->mu);
  int rc = sqlite3_exec(impl_->db, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr);
  if (rc != SQLITE_OK) impl_->fail("starting a transaction", rc);
  sqlite3_stmt* s = impl_->ins.s;
  for (const auto& row : rows) {
    const RawTile& r = row.raw_;
    const TileKey k = TileKey::unpack(r.key);
    sqlite3_reset(s);
    sqlite3_bind_int64(s, 1, static_cast<sqlite3_int64>(r.key));
    sqlite3_bind_int(s, 2, k.face);
    sqlite3_bind_int(s, 3, k.level);
    sqlite3_bind_int64(s, 4, k.x);
    sqlite3_bind_int64(s, 5, k.y);
    sqlite3_bind_int64(s, 6, r.rawSize);
    sqlite3_bind_int64(s, 7, static_cast<sqlite3_int64>(r.checksum));
    sqlite3_bind_blob(s, 8, r.blob.data(), static_cast<int>(r.blob.size()), SQLITE_STATIC);
    rc = sqlite3_step(s);
    sqlite3_reset(s);
    if (rc != SQLITE_DONE) {
      impl_->failAndRollBack("writing " + std::to_string(rows.size()) + " tiles (tile " + k.toString() +
                      ") failed, the batch was rolled back and the store keeps what was committed "
                      "before",
                  rc);
    }
  }
  rc = sqlite3_exec(impl_->db, "COMMIT", nullptr, nullptr, nullptr);
  if (rc != SQLITE_OK) {
    impl_->failAndRollBack("committing " + std::to_string(rows.size()) +
                    " tiles failed, the batch was rolled back and the store keeps what was "
                    "committed before",
                rc);
  }
}

std::vector<TileStore::RawTile> TileStore::rawAfter(std::optional<std::uint64_t> after,
                                                    std::size_t limit) const {
  if (!isSet()) return rawRange(after, std::nullopt, limit);
  // The runs in key order, each read from its part up to the next run's start.
  std::vector<RawTile> out;
  if (after && std::int64_t(*after) == INT64_MAX) return out;
  std::size_t r = after ? runOf(std::uint64_t(std::int64_t(*after) + 1)) : 0;
  std::optional<std::uint64_t> from = after;
  for (; r < runStart_.size() && out.size() < limit; ++r) {
    const std::optional<std::int64_t> end =
        r + 1 < runStart_.size() ? std::optional<std::int64_t>(runStart_[r + 1]) : std::nullopt;
    auto rows = parts_[runPart_[r]]->rawRange(from, end, limit - out.size());
    for (auto& row : rows) out.push_back(std::move(row));
    if (end) from = std::uint64_t(*end - 1);  // the next run starts at *end
  }
  return out;
}

std::vector<TileStore::RawTile> TileStore::rawRange(std::optional<std::uint64_t> after,
                                                    std::optional<std::int64_t> before, std::size_t limit) const {
  std::lock_guard<std::mutex> lk(impl_->mu);
  static const char* const sql[4] = {
      "SELECT key, raw_size, checksum, data FROM tiles ORDER BY key LIMIT ?2",
      "SELECT key, raw_size, checksum, data FROM tiles WHERE key > ?1 ORDER BY key LIMIT ?2",
      "SELECT key, raw_size, checksum, data FROM tiles WHERE key < ?3 ORDER BY key LIMIT ?2",
      "SELECT key, raw_size, checksum, data FROM tiles WHERE key > ?1 AND key < ?3 ORDER BY key LIMIT ?2"};
  // Prepared once per variant: a scan of a store set runs one query per run of keys.
  Stmt& s = impl_->range[(after ? 1 : 0) + (before ? 2 : 0)];
  if (!s.s) impl_->prepare(s, sql[(after ? 1 : 0) + (before ? 2 : 0)]);
  sqlite3_reset(s.s);
  struct Reset {
    sqlite3_stmt* st;
    ~Reset() { sqlite3_reset(st); }
  } reset{s.s};
  if (after) sqlite3_bind_int64(s.s, 1, static_cast<sqlite3_int64>(*after));
  if (before) sqlite3_bind_int64(s.s, 3, static_cast<sqlite3_int64>(*before));
  sqlite3_bind_int64(s.s, 2, static_cast<sqlite3_int64>(std::min<std::size_t>(limit, INT64_MAX)));
  std::vector<RawTile> out;
  int rc;
  while ((rc = sqlite3_step(s.s)) == SQLITE_ROW) {
    RawTile r;
    r.key = static_cast<std::uint64_t>(sqlite3_column_int64(s.s, 0));
    r.rawSize = static_cast<std::uint32_t>(sqlite3_column_int64(s.s, 1));
    r.checksum = static_cast<std::uint64_t>(sqlite3_column_int64(s.s, 2));
    const auto* p = static_cast<const std::uint8_t*>(sqlite3_column_blob(s.s, 3));
    r.blob.assign(p, p + sqlite3_column_bytes(s.s, 3));
    out.push_back(std::move(r));
  }
  if (rc != SQLITE_DONE) impl_->fail("reading tiles", rc);
  return out;
}

void TileStore::compact() {
  if (isSet()) {
    for (auto& part : parts_) part->compact();
    return;
  }
  if (impl_->readOnly) throw Error("tile store " + path_ + ": opened read-only");
  std::lock_guard<std::mutex> lk(impl_->mu);
  const int rc = sqlite3_exec(impl_->db, "VACUUM", nullptr, nullptr, nullptr);
  if (rc != SQLITE_OK) impl_->fail("compacting (VACUUM) failed; the store is unchanged", rc);
}

double TileStore::slack() const {
  if (isSet()) {  // the parts' slack weighted by their files' sizes
    double wasted = 0, total = 0;
    for (const auto& part : parts_) {
      std::error_code ec;
      const double bytes = double(std::filesystem::file_size(part->path(), ec));
      if (ec) continue;
      wasted += part->slack() * bytes;
      total += bytes;
    }
    return total > 0 ? wasted / total : 0.0;
  }
  std::lock_guard<std::mutex> lk(impl_->mu);
  auto one = [&](const char* sql) {
    Stmt s;
    impl_->prepare(s, sql);
    const int rc = sqlite3_step(s.s);
    if (rc != SQLITE_ROW) impl_->fail(std::string("reading ") + sql, rc);
    return sqlite3_column_double(s.s, 0);
  };
  const double file = one("PRAGMA page_count") * one("PRAGMA page_size");
  const double used = one("SELECT COALESCE(SUM(length(data)), 0) FROM tiles");
  return file > 0 ? std::max(0.0, 1.0 - used / file) : 0.0;
}

TileStore::CheckResult TileStore::verify() const {
  CheckResult res;
  res.perLevel.assign(std::size_t(meta_.maxLevel) + 1, 0);
  std::optional<std::uint64_t> last;
  for (;;) {
    const std::vector<RawTile> rows = rawAfter(last, 1024);
    if (rows.empty()) break;
    last = rows.back().key;
    // Checked on every core, reported in row order.
    std::vector<std::string> why(rows.size());
    std::vector<char> badKey(rows.size(), 0);
    tbb::parallel_for(std::size_t(0), rows.size(), [&](std::size_t i) {
      try {
        (void)TileKey::unpack(rows[i].key);
      } catch (const Error& e) {
        badKey[i] = 1;
        why[i] = "tile store " + path_ + ": row key " + hashHex(rows[i].key) + " is not a tile key (" + e.what() + ")";
        return;
      }
      try {
        (void)unpack(rows[i], false);
      } catch (const TileCorruptError& e) {
        why[i] = e.what();
      }
    });
    for (std::size_t i = 0; i < rows.size(); ++i) {
      ++res.checked;
      if (badKey[i]) {
        res.badRows.push_back(why[i]);
        continue;
      }
      const TileKey key = TileKey::unpack(rows[i].key);
      if (key.level <= meta_.maxLevel) ++res.perLevel[std::size_t(key.level)];
      if (!why[i].empty()) res.bad.emplace_back(key, why[i]);
    }
  }
  // Reported in the key order of keys() (ascending as unsigned), as before.
  std::sort(res.bad.begin(), res.bad.end(),
            [](const auto& a, const auto& b) { return a.first.pack() < b.first.pack(); });
  return res;
}

std::size_t TileStore::mergeFrom(const TileStore& other, std::size_t batch) {
  return mergeFrom(std::vector<const TileStore*>{&other}, batch).front();
}

std::vector<std::size_t> TileStore::mergeFrom(const std::vector<const TileStore*>& inputs, std::size_t batch) {
  for (const TileStore* in : inputs) {
    const TileStoreMeta& o = in->meta();
    if (o.formatVersion != meta_.formatVersion || o.worldHash != meta_.worldHash)
      throw Error("merge: " + in->path() + " has world hash " + hashHex(o.worldHash) + " (format " +
                  std::to_string(o.formatVersion) + "), " + path_ + " has " + hashHex(meta_.worldHash) +
                  " (format " + std::to_string(meta_.formatVersion) + "): shards of different worlds");
  }
  batch = std::max<std::size_t>(batch, 1);
  const std::vector<std::uint64_t> mine = keys();  // ascending as unsigned
  std::vector<std::size_t> copiedPer(inputs.size(), 0);
  int maxLevel = meta_.maxLevel;
  for (const TileStore* in : inputs) maxLevel = std::max(maxLevel, in->meta().maxLevel);

  // The inputs are read together in key order (a k-way merge of sequential scans), so the rows
  // arrive at this store in key order for any number of inputs, however their keys interleave.
  struct Cursor {
    const TileStore* store;
    std::vector<RawTile> rows;
    std::size_t pos = 0;
    std::optional<std::uint64_t> last;
    bool done = false;
  };
  const std::size_t perInput = std::max<std::size_t>(4, batch / std::max<std::size_t>(inputs.size(), 1));
  std::vector<Cursor> cur;
  for (const TileStore* in : inputs) cur.push_back(Cursor{in, {}, 0, std::nullopt, false});
  auto head = [&](Cursor& c) -> RawTile* {
    if (c.pos == c.rows.size() && !c.done) {
      c.rows = c.store->rawAfter(c.last, perInput);
      c.pos = 0;
      if (c.rows.empty()) c.done = true;
      else c.last = c.rows.back().key;
    }
    return c.pos < c.rows.size() ? &c.rows[c.pos] : nullptr;
  };
  std::optional<std::uint64_t> lastEmitted;  // the last key of the previous batch
  // The write of one batch (one transaction) overlaps the read and the check of the next.
  std::future<void> writing;
  for (;;) {
    std::vector<RawTile> rows;
    std::vector<std::size_t> from;
    while (rows.size() < batch) {
      std::size_t best = cur.size();
      for (std::size_t i = 0; i < cur.size(); ++i) {
        const RawTile* h = head(cur[i]);
        if (h && (best == cur.size() ||
                  std::int64_t(h->key) < std::int64_t(cur[best].rows[cur[best].pos].key)))  // the stores' order
          best = i;
      }
      if (best == cur.size()) break;
      rows.push_back(std::move(cur[best].rows[cur[best].pos++]));
      from.push_back(best);
    }
    if (rows.empty()) break;
    // Present: already here, or the same key as the row before it (two inputs holding one tile).
    std::vector<char> present(rows.size(), 0);
    for (std::size_t i = 0; i < rows.size(); ++i) {
      const bool dup = i > 0 ? rows[i].key == rows[i - 1].key : (lastEmitted && rows[i].key == *lastEmitted);
      present[i] = dup || std::binary_search(mine.begin(), mine.end(), rows[i].key);
    }
    lastEmitted = rows.back().key;
    std::vector<std::optional<CheckedRow>> checked(rows.size());
    // Checked on every core; a damaged input row is reported as its input's (check names the file).
    tbb::parallel_for(std::size_t(0), rows.size(), [&](std::size_t i) {
      (void)TileKey::unpack(rows[i].key);  // a row that is no tile key throws, naming the key
      const TileStore& other = *cur[from[i]].store;
      if (present[i]) (void)other.unpack(rows[i], false);
      else checked[i] = other.check(rows[i]);
    });
    if (writing.valid()) writing.get();  // rethrows a failed write; what it held is readable now
    for (std::size_t i = 0; i < rows.size(); ++i) {
      if (!present[i]) continue;
      const TileKey key = TileKey::unpack(rows[i].key);
      const TileStore& other = *cur[from[i]].store;
      // The copy it must equal: the row before it in this batch, or the one in this store.
      std::optional<RawTile> here;
      const TileStore* hereStore = this;
      if (i > 0 && rows[i - 1].key == rows[i].key) {
        here = rows[i - 1];
        hereStore = cur[from[i - 1]].store;
      } else {
        here = getRaw(key);
      }
      // Equal checksums mean equal blobs; otherwise (another zstd version) compare the content.
      if (here && here->checksum != rows[i].checksum &&
          !identicalTiles(hereStore->unpack(*here), other.unpack(rows[i])))
        throw Error("merge: tile " + key.toString() + " differs between " +
                    (hereStore == this ? path_ : hereStore->path()) + " and " + other.path());
    }
    std::vector<CheckedRow> out;
    for (std::size_t i = 0; i < rows.size(); ++i)
      if (checked[i]) {
        ++copiedPer[from[i]];
        out.push_back(std::move(*checked[i]));
      }
    if (!out.empty()) writing = std::async(std::launch::async, [this, rowsOut = std::move(out)] { put(rowsOut); });
  }
  if (writing.valid()) writing.get();
  if (maxLevel > meta_.maxLevel) {
    meta_.maxLevel = maxLevel;
    writeMeta();
  }
  return copiedPer;
}

// ---------------------------------------------------------------------------------------------
// Store sets. The index is a text file, every line checked when it is read:
//   regolith tile store set 1
//   world_hash <16 hex digits>
//   parts <P>
//   part part-0000                      (P lines)
//   runs <R>
//   <part index> <first key>            (R lines; keys as 16 hex digits of the packed key, in
//                                         ascending signed order, the first 8000000000000000)
//   checksum <XXH64 of every byte before this line, 16 hex digits>
namespace {
struct SetIndex {
  std::uint64_t worldHash = 0;
  std::vector<std::string> parts;
  std::vector<std::int64_t> start;
  std::vector<std::uint32_t> part;
};

constexpr const char* kSetMagic = "regolith tile store set 1";
constexpr std::size_t kMaxSetParts = 1u << 20;

bool isPartName(const std::string& name) {
  constexpr std::string_view prefix = "part-";
  if (name.size() <= prefix.size() || name.size() > prefix.size() + 7 || name.compare(0, prefix.size(), prefix) != 0)
    return false;
  return std::all_of(name.begin() + std::ptrdiff_t(prefix.size()), name.end(), [](char c) { return c >= '0' && c <= '9'; });
}

std::string formatIndex(const SetIndex& ix) {
  std::ostringstream os;
  os << kSetMagic << "\nworld_hash " << hashHex(ix.worldHash) << "\nparts " << ix.parts.size() << "\n";
  for (const auto& p : ix.parts) os << "part " << p << "\n";
  os << "runs " << ix.start.size() << "\n";
  for (std::size_t r = 0; r < ix.start.size(); ++r) os << ix.part[r] << " " << hashHex(std::uint64_t(ix.start[r])) << "\n";
  std::string body = os.str();
  return body + "checksum " + hashHex(xxh64(body.data(), body.size())) + "\n";
}

SetIndex parseIndex(const std::string& text, const std::string& where) {
  auto bad = [&](const std::string& why) {
    return Error("tile store set " + where + ": its index is damaged (" + why +
                 "); rewrite it with `worldgen index` (the parts are not changed)");
  };
  const std::size_t cs = text.rfind("checksum ");
  if (cs == std::string::npos || (cs > 0 && text[cs - 1] != '\n')) throw bad("no checksum line");
  const std::string sum = text.substr(cs + 9);
  if (sum != hashHex(xxh64(text.data(), cs)) + "\n") throw bad("checksum mismatch");
  std::istringstream in(text.substr(0, cs));
  std::string line;
  auto next = [&](const char* what) {
    if (!std::getline(in, line)) throw bad(std::string("it ends before ") + what);
    return line;
  };
  auto hex = [&](const std::string& v, const char* what) {
    if (v.size() != 16 || v.find_first_not_of("0123456789abcdef") != std::string::npos)
      throw bad(std::string(what) + " '" + v + "' is not 16 hex digits");
    return std::uint64_t(std::stoull(v, nullptr, 16));
  };
  auto count = [&](const std::string& l, const std::string& key, std::size_t hi) {
    if (l.compare(0, key.size() + 1, key + " ") != 0) throw bad("expected '" + key + " <n>', got '" + l + "'");
    const std::string v = l.substr(key.size() + 1);
    if (v.empty() || v.size() > 10 || v.find_first_not_of("0123456789") != std::string::npos) throw bad(key + " '" + v + "'");
    const std::size_t n = std::stoull(v);
    if (n < 1 || n > hi) throw bad(key + " " + v + " is outside [1, " + std::to_string(hi) + "]");
    return n;
  };
  SetIndex ix;
  if (next("its first line") != kSetMagic) throw bad("not a store set index: first line '" + line + "'");
  next("world_hash");
  if (line.compare(0, 11, "world_hash ") != 0) throw bad("expected world_hash, got '" + line + "'");
  ix.worldHash = hex(line.substr(11), "world_hash");
  const std::size_t P = count(next("parts"), "parts", kMaxSetParts);
  for (std::size_t i = 0; i < P; ++i) {
    next("a part line");
    if (line.compare(0, 5, "part ") != 0 || !isPartName(line.substr(5))) throw bad("part line '" + line + "'");
    ix.parts.push_back(line.substr(5));
  }
  const std::size_t R = count(next("runs"), "runs", text.size());
  ix.start.reserve(R);
  ix.part.reserve(R);
  for (std::size_t r = 0; r < R; ++r) {
    next("a run line");
    const std::size_t sp = line.find(' ');
    const std::string pi = line.substr(0, sp);
    if (sp == std::string::npos || pi.empty() || pi.size() > 7 || pi.find_first_not_of("0123456789") != std::string::npos ||
        std::stoul(pi) >= P)
      throw bad("run line '" + line + "'");
    const auto key = std::int64_t(hex(line.substr(sp + 1), "run key"));
    if (r == 0 ? key != INT64_MIN : key <= ix.start.back()) throw bad("run keys out of order at '" + line + "'");
    ix.part.push_back(std::uint32_t(std::stoul(pi)));
    ix.start.push_back(key);
  }
  if (std::getline(in, line)) throw bad("unexpected line '" + line + "'");
  return ix;
}

// A part of a set holds the tiles of world hash `hash` in the layout of `layout`, else Error
// naming the set, the part and what it is compared with (`other`: "part-0000 holds", or "the
// index says").
void requireSameTiles(const std::string& set, const std::string& part, const TileStoreMeta& m,
                      const std::string& other, std::uint64_t hash, const TileStoreMeta& layout) {
  if (m.worldHash != hash || m.N != layout.N || m.pad != layout.pad || m.projection != layout.projection ||
      m.twist != layout.twist)
    throw Error("tile store set " + set + ": " + part + " holds world hash " + hashHex(m.worldHash) + " (N=" +
                std::to_string(m.N) + "), " + other + " " + hashHex(hash) + " (N=" + std::to_string(layout.N) +
                "): parts of different worlds");
}

std::string readSmallFile(const std::string& path, const std::string& where) {
  std::error_code ec;
  const auto size = std::filesystem::file_size(path, ec);
  if (ec) throw Error("tile store set " + where + ": cannot read " + path + ": " + ec.message());
  if (size > (std::uintmax_t(1) << 31)) throw Error("tile store set " + where + ": index " + path + " is larger than 2 GiB");
  std::ifstream f(path, std::ios::binary);
  std::string text((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  if (!f.good() && !f.eof()) throw Error("tile store set " + where + ": cannot read " + path);
  return text;
}
}  // namespace

std::string TileStore::setPartPath(const std::string& dir, int i) {
  char name[24];
  std::snprintf(name, sizeof name, "part-%04d", i);
  return (std::filesystem::path(dir) / name).string();
}

std::size_t TileStore::runOf(std::uint64_t key) const {
  const auto it = std::upper_bound(runStart_.begin(), runStart_.end(), std::int64_t(key));
  return std::size_t(it - runStart_.begin()) - 1;  // runStart_[0] is INT64_MIN
}

void TileStore::openSet(StoreMode mode, const TileStoreMeta* expect) {
  const std::string indexPath = (std::filesystem::path(path_) / kSetIndexName).string();
  std::error_code ec;
  if (!std::filesystem::exists(indexPath, ec))
    throw Error("tile store set " + path_ + ": no index in the folder: the bake that makes it has not finished "
                "(rerun it), or index its part-NNNN stores with `worldgen index " + path_ + "`");
  const SetIndex ix = parseIndex(readSmallFile(indexPath, path_), path_);
  for (const auto& name : ix.parts) {
    const std::string p = (std::filesystem::path(path_) / name).string();
    if (!std::filesystem::is_regular_file(p, ec))
      throw Error("tile store set " + path_ + ": its index names part " + name + ", which is missing");
    parts_.push_back(std::make_unique<TileStore>(p, mode == StoreMode::ReadOnly ? StoreMode::ReadOnly : StoreMode::Resume,
                                                 expect));
    requireSameTiles(path_, name, parts_.back()->meta(), "the index says", ix.worldHash, parts_.front()->meta());
  }
  runStart_ = ix.start;
  runPart_ = ix.part;
  meta_ = parts_.front()->meta();
  for (const auto& part : parts_) meta_.maxLevel = std::max(meta_.maxLevel, part->meta().maxLevel);
  impl_->readOnly = mode == StoreMode::ReadOnly;
}

std::vector<std::string> TileStore::setPartFiles(const std::string& dir) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw Error("tile store set " + dir + ": not a folder");
  std::vector<std::pair<long, std::string>> found;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    const std::string name = e.path().filename().string();
    if (isPartName(name) && e.is_regular_file(ec)) found.emplace_back(std::stol(name.substr(5)), e.path().string());
  }
  if (ec) throw Error("tile store set " + dir + ": cannot list the folder: " + ec.message());
  std::sort(found.begin(), found.end());
  std::vector<std::string> paths;
  for (auto& f : found) paths.push_back(std::move(f.second));
  return paths;
}

TileStore::SetSummary TileStore::indexSet(const std::string& dir,
                                          const std::map<std::string, std::vector<std::uint64_t>>* known) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const std::vector<std::string> found = setPartFiles(dir);
  if (found.empty()) throw Error("tile store set " + dir + ": no part-NNNN stores in the folder");
  if (found.size() > kMaxSetParts) throw Error("tile store set " + dir + ": more than 2^20 parts");
  SetIndex ix;
  std::vector<std::unique_ptr<TileStore>> parts;
  for (const auto& path : found) {
    parts.push_back(std::make_unique<TileStore>(path, StoreMode::ReadOnly));
    const std::string name = fs::path(path).filename().string();
    requireSameTiles(dir, name, parts.back()->meta(), fs::path(found.front()).filename().string() + " holds",
                     parts.front()->meta().worldHash, parts.front()->meta());
    ix.parts.push_back(name);
  }
  ix.worldHash = parts.front()->meta().worldHash;
  // Every key with the part that holds it, in signed key order (the stores' order).
  std::vector<std::pair<std::int64_t, std::uint32_t>> all;
  for (std::uint32_t p = 0; p < parts.size(); ++p) {
    const auto it = known ? known->find(ix.parts[p]) : decltype(known->end()){};
    if (known && it != known->end()) {
      for (const std::uint64_t k : it->second) all.emplace_back(std::int64_t(k), p);
    } else {
      for (const std::uint64_t k : parts[p]->keys()) all.emplace_back(std::int64_t(k), p);
    }
  }
  std::sort(all.begin(), all.end());
  SetSummary sum;
  sum.parts = parts.size();
  ix.start.push_back(INT64_MIN);
  ix.part.push_back(all.empty() ? 0 : all.front().second);
  for (std::size_t i = 0; i < all.size(); ++i) {
    if (i > 0 && all[i].first == all[i - 1].first) {  // a copy: the first part keeps the tile
      const TileKey key = TileKey::unpack(std::uint64_t(all[i].first));
      const TileStore& a = *parts[all[i - 1].second];
      const TileStore& b = *parts[all[i].second];
      const auto ra = a.getRaw(key), rb = b.getRaw(key);
      if (!ra || !rb || (ra->checksum != rb->checksum && !identicalTiles(a.unpack(*ra), b.unpack(*rb))))
        throw Error("tile store set " + dir + ": tile " + key.toString() + " differs between " + a.path() + " and " +
                    b.path());
      ++sum.duplicates;
      all[i].second = all[i - 1].second;
      continue;
    }
    ++sum.tiles;
    if (all[i].second != ix.part.back()) {
      ix.start.push_back(all[i].first);
      ix.part.push_back(all[i].second);
    }
  }
  sum.runs = ix.start.size();
  // Written under a temporary name, read back and compared, then renamed over the old index.
  const std::string text = formatIndex(ix);
  const std::string final = (fs::path(dir) / kSetIndexName).string();
  const std::string tmp = final + ".tmp-" + std::to_string(::getpid());
  {
    std::FILE* f = std::fopen(tmp.c_str(), "wb");
    if (!f) throw Error("tile store set " + dir + ": cannot write " + tmp + ": " + std::strerror(errno));
    const bool ok = std::fwrite(text.data(), 1, text.size(), f) == text.size() && std::fflush(f) == 0 &&
                    ::fsync(::fileno(f)) == 0;
    const int err = errno;
    if (std::fclose(f) != 0 || !ok) {
      fs::remove(tmp, ec);
      throw Error("tile store set " + dir + ": writing its index failed: " + std::strerror(err) +
                  "; the old index, if any, is unchanged");
    }
  }
  const SetIndex back = parseIndex(readSmallFile(tmp, dir), dir);
  if (back.start != ix.start || back.part != ix.part || back.parts != ix.parts || back.worldHash != ix.worldHash) {
    fs::remove(tmp, ec);
    throw Error("tile store set " + dir + ": its index read back differs from what was written");
  }
  fs::rename(tmp, final, ec);
  if (ec) {
    fs::remove(tmp, ec);
    throw Error("tile store set " + dir + ": cannot rename its index into place: " + ec.message());
  }
  return sum;
}

}  // namespace regolith::terrain
