// The tile store (tile_store.hpp, docs/bake.md): XXH64 against the reference library's values,
// bake -> store -> read equal to body.bakeTile bit for bit (also through Body::attachStore), a
// flipped byte reported by its key, another world or format version refused with both values, a
// full disk (a file size limit in a child process) failing with a clear error and leaving the
// store readable, shards merged equal to one store, store sets read as one store, concurrent
// readers.
#include <signal.h>
#include <sqlite3.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <thread>

#include <gtest/gtest.h>

#include "regolith/terrain/body.hpp"
#include "regolith/terrain/tile_store.hpp"

using namespace regolith;
using namespace regolith::terrain;
namespace fs = std::filesystem;

namespace {

// A small world (N = 9) written to a file, so the world hash sees its [tiles] table.
std::string worldText(int seed, const std::string& extraTiles = "", const std::string& extraTop = "") {
  return extraTop + R"(
name = "store test"
body = "moon"
[shape]
type = "sphere"
radius = 2.0e5
[[layers]]
name = "hills"
type = "fbm"
octaves = 5
wavelength = 4.0e4
amplitude = 800.0
seed = )" + std::to_string(seed) + R"(
[tiles]
N = 9
max_level = 6
)" + extraTiles;
}

struct TempDir {
  fs::path p;
  TempDir() {
    p = fs::temp_directory_path() /
        ("regolith_store_" + std::to_string(::getpid()) + "_" +
         ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(p);
    fs::create_directories(p);
  }
  ~TempDir() { fs::remove_all(p); }
  std::string file(const std::string& n) const { return (p / n).string(); }
};

std::unique_ptr<Body> makeBody(const TempDir& d, const std::string& name, const std::string& text) {
  const std::string path = d.file(name);
  std::ofstream(path) << text;
  BodyOptions o;
  o.threads = 1;
  return std::make_unique<Body>(loadWorld(path), o);
}

std::vector<TileKey> keysToLevel(int L) {
  std::vector<TileKey> v;
  for (int l = 0; l <= L; ++l)
    for (int f = 0; f < 6; ++f)
      for (std::uint32_t y = 0; y < (1u << l); ++y)
        for (std::uint32_t x = 0; x < (1u << l); ++x) v.push_back(TileKey::make(f, l, x, y));
  return v;
}

std::vector<HermiteTile> bakeAll(const Body& b, const std::vector<TileKey>& keys) {
  std::vector<HermiteTile> t;
  for (const auto& k : keys) t.push_back(b.bakeTile(k));
  return t;
}

// The small world's body, its keys and tiles to level 2 and their store metadata, with one.db in
// `d` holding them all: what the merge and store set tests compare with.
struct Level2 {
  std::unique_ptr<Body> body;
  std::vector<TileKey> keys;
  std::vector<HermiteTile> tiles;
  TileStoreMeta meta;
};
Level2 level2Store(const TempDir& d) {
  Level2 w;
  w.body = makeBody(d, "w.toml", worldText(1));
  w.keys = keysToLevel(2);
  w.tiles = bakeAll(*w.body, w.keys);
  w.meta = TileStoreMeta::forBody(*w.body, 2, "test");
  TileStore one(d.file("one.db"), StoreMode::Create, &w.meta);
  one.put(w.tiles);
  return w;
}

bool bitEqual(const HermiteTile& a, const HermiteTile& b) {
  return a.key == b.key && a.N == b.N && a.pad == b.pad && a.projection == b.projection &&
         a.twist == b.twist && std::memcmp(&a.heightRef, &b.heightRef, 8) == 0 &&
         std::memcmp(&a.minHeight, &b.minHeight, 8) == 0 &&
         std::memcmp(&a.maxHeight, &b.maxHeight, 8) == 0 &&
         std::memcmp(&a.maxSlopeRad, &b.maxSlopeRad, 8) == 0 && a.texels.size() == b.texels.size() &&
         std::memcmp(a.texels.data(), b.texels.data(), a.bytes()) == 0;
}

// Runs SQL on a store file directly (the corruption tests edit rows behind the store's back).
void sql(const std::string& path, const std::string& q) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  char* err = nullptr;
  const int rc = sqlite3_exec(db, q.c_str(), nullptr, nullptr, &err);
  const std::string msg = err ? err : "";
  sqlite3_free(err);
  sqlite3_close(db);
  ASSERT_EQ(rc, SQLITE_OK) << msg;
}

// Flips one byte of a column of one row (read, modify, write back).
void flipByte(const std::string& path, const TileKey& k, std::size_t offset) {
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path.c_str(), &db), SQLITE_OK);
  sqlite3_stmt* s = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(db, "SELECT data FROM tiles WHERE key = ?", -1, &s, nullptr), SQLITE_OK);
  sqlite3_bind_int64(s, 1, static_cast<sqlite3_int64>(k.pack()));
  ASSERT_EQ(sqlite3_step(s), SQLITE_ROW);
  const auto* p = static_cast<const unsigned char*>(sqlite3_column_blob(s, 0));
  std::vector<unsigned char> blob(p, p + sqlite3_column_bytes(s, 0));
  sqlite3_finalize(s);
  ASSERT_LT(offset, blob.size());
  blob[offset] ^= 0x10;
  ASSERT_EQ(sqlite3_prepare_v2(db, "UPDATE tiles SET data = ? WHERE key = ?", -1, &s, nullptr), SQLITE_OK);
  sqlite3_bind_blob(s, 1, blob.data(), int(blob.size()), SQLITE_TRANSIENT);
  sqlite3_bind_int64(s, 2, static_cast<sqlite3_int64>(k.pack()));
  ASSERT_EQ(sqlite3_step(s), SQLITE_DONE);
  sqlite3_finalize(s);
  sqlite3_close(db);
}

}  // namespace

TEST(TileStore, Xxh64MatchesTheReferenceLibrary) {
  // Values from libxxhash 0.8.1 (XXH64).
  EXPECT_EQ(xxh64("", 0), 0xef46db3751d8e999ULL);
  EXPECT_EQ(xxh64("a", 1), 0xd24ec4f1a98c6e5bULL);
  EXPECT_EQ(xxh64("abc", 3), 0x44bc2cf5ad770999ULL);
  EXPECT_EQ(xxh64("0123456789abcdef0123456789abcdef!", 33), 0x8afff4daac4e677eULL);
  EXPECT_EQ(xxh64("regolith", 8, 7), 0x6505f06a137a91dULL);
  unsigned char b[200];
  for (int i = 0; i < 200; ++i) b[i] = static_cast<unsigned char>(i);
  EXPECT_EQ(xxh64(b, 200), 0x50dc1079b99e879cULL);
  EXPECT_EQ(xxh64(b, 200, 0x9e3779b97f4a7c15ULL), 0xff84ab19a535cbaULL);
  EXPECT_EQ(xxh64(b, 37, 1), 0x31fe76eb4ff1cf74ULL);
}

TEST(TileStore, RoundTripEqualsBakeBitForBit) {
  TempDir d;
  auto body = makeBody(d, "w.toml", worldText(1));
  const auto keys = keysToLevel(2);  // 126 tiles
  const auto tiles = bakeAll(*body, keys);
  const auto meta = TileStoreMeta::forBody(*body, 2, "test");
  {
    TileStore s(d.file("s.db"), StoreMode::Create, &meta);
    s.put(std::vector<HermiteTile>(tiles.begin(), tiles.begin() + 50));
    s.put(std::vector<HermiteTile>(tiles.begin() + 50, tiles.end()));
    EXPECT_EQ(s.count(), keys.size());
  }
  EXPECT_THROW(TileStore(d.file("s.db"), StoreMode::Create, &meta), Error);  // exists
  auto s = std::make_shared<const TileStore>(d.file("s.db"), StoreMode::ReadOnly);
  EXPECT_EQ(s->meta().worldHash, worldHash(*body));
  EXPECT_EQ(s->meta().N, 9);
  EXPECT_EQ(s->meta().maxLevel, 2);
  EXPECT_EQ(s->meta().creator, "test");
  for (std::size_t i = 0; i < keys.size(); ++i) {
    const auto t = s->get(keys[i]);
    ASSERT_TRUE(t) << keys[i].toString();
    EXPECT_TRUE(bitEqual(*t, tiles[i])) << keys[i].toString();
  }
  EXPECT_FALSE(s->get(TileKey::make(0, 3, 0, 0)));
  EXPECT_FALSE(s->contains(TileKey::make(0, 3, 0, 0)));
  EXPECT_TRUE(s->verify().bad.empty());

  // Streaming through the body: stored keys come from the store, others are baked.
  body->attachStore(s);
  for (std::size_t i = 0; i < keys.size(); i += 7) EXPECT_TRUE(bitEqual(*body->tile(keys[i]), tiles[i]));
  const TileKey deep = TileKey::make(3, 4, 5, 6);
  EXPECT_TRUE(bitEqual(*body->tile(deep), body->bakeTile(deep)));
  // A store of another world cannot be attached.
  auto other = makeBody(d, "o.toml", worldText(2));
  EXPECT_THROW(other->attachStore(s), Error);
}

TEST(TileStore, StreamedTileIsTheStoredOneNotARebake) {
  // The store hook must really read: a store tile written under a key is what tile() returns,
  // even where it differs from a fresh bake (here: another key's tile relabelled).
  TempDir d;
  auto body = makeBody(d, "w.toml", worldText(1));
  const auto meta = TileStoreMeta::forBody(*body, 1, "test");
  HermiteTile t = body->bakeTile(TileKey::make(1, 1, 0, 0));
  t.key = TileKey::make(0, 1, 1, 1);
  {
    TileStore s(d.file("s.db"), StoreMode::Create, &meta);
    s.put({t});
  }
  body->attachStore(std::make_shared<const TileStore>(d.file("s.db"), StoreMode::ReadOnly));
  EXPECT_TRUE(bitEqual(*body->tile(t.key), t));
  EXPECT_FALSE(bitEqual(*body->tile(t.key), body->bakeTile(t.key)));
}

TEST(TileStore, FlippedByteIsReportedByKey) {
  TempDir d;
  auto body = makeBody(d, "w.toml", worldText(1));
  const auto keys = keysToLevel(1);
  const auto meta = TileStoreMeta::forBody(*body, 1, "test");
  {
    TileStore s(d.file("s.db"), StoreMode::Create, &meta);
    s.put(bakeAll(*body, keys));
  }
  const TileKey bad1 = keys[7], bad2 = keys[20], bad3 = keys[25];
  flipByte(d.file("s.db"), bad1, 200);  // inside the compressed texels
  flipByte(d.file("s.db"), bad2, 3);    // the zstd frame header
  sql(d.file("s.db"), "UPDATE tiles SET checksum = checksum + 1 WHERE key = " +
                          std::to_string(static_cast<std::int64_t>(bad3.pack())));
  TileStore s(d.file("s.db"), StoreMode::ReadOnly);
  for (const TileKey& k : {bad1, bad2, bad3}) {
    try {
      (void)s.get(k);
      ADD_FAILURE() << "corruption of " << k.toString() << " not detected";
    } catch (const TileCorruptError& e) {
      EXPECT_EQ(e.key(), k);
      EXPECT_NE(std::string(e.what()).find(k.toString()), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("corrupted"), std::string::npos) << e.what();
    }
  }
  EXPECT_TRUE(s.get(keys[0]).has_value());  // the others are fine
  const auto r = s.verify();
  EXPECT_EQ(r.checked, keys.size());
  ASSERT_EQ(r.bad.size(), 3u);
  std::vector<std::uint64_t> got;
  for (const auto& b : r.bad) got.push_back(b.first.pack());
  std::sort(got.begin(), got.end());
  std::vector<std::uint64_t> want = {bad1.pack(), bad2.pack(), bad3.pack()};
  std::sort(want.begin(), want.end());
  EXPECT_EQ(got, want);
  // Streaming never hands out the damaged tile.
  auto shared = std::make_shared<const TileStore>(d.file("s.db"), StoreMode::ReadOnly);
  body->attachStore(shared);
  EXPECT_THROW((void)body->tile(bad1), TileCorruptError);
}

TEST(TileStore, EveryByteFlipOfOneTileIsDetected) {
  TempDir d;
  auto body = makeBody(d, "w.toml", worldText(1));
  const auto meta = TileStoreMeta::forBody(*body, 0, "test");
  const TileKey k = TileKey::make(2, 0, 0, 0);
  TileStore s(d.file("s.db"), StoreMode::Create, &meta);
  s.put({body->bakeTile(k)});
  const auto raw = *s.getRaw(k);
  int detected = 0;
  for (std::size_t i = 0; i < raw.blob.size(); ++i) {
    auto r = raw;
    r.blob[i] ^= 0x01;
    try {
      s.putRaw({r});  // putRaw verifies before writing
    } catch (const TileCorruptError&) {
      ++detected;
    }
  }
  EXPECT_EQ(detected, int(raw.blob.size()));
  EXPECT_TRUE(s.verify().bad.empty());  // nothing bad was written
}

TEST(TileStore, AnotherWorldOrFormatIsRefused) {
  TempDir d;
  auto a = makeBody(d, "a.toml", worldText(1));
  auto b = makeBody(d, "b.toml", worldText(2));
  const auto ma = TileStoreMeta::forBody(*a, 1, "test"), mb = TileStoreMeta::forBody(*b, 1, "test");
  ASSERT_NE(ma.worldHash, mb.worldHash);
  {
    TileStore s(d.file("s.db"), StoreMode::Create, &ma);
    s.put({a->bakeTile(TileKey::make(0, 0, 0, 0))});
  }
  try {
    TileStore s(d.file("s.db"), StoreMode::Resume, &mb);
    ADD_FAILURE() << "another world's store was opened";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(hashHex(ma.worldHash)), std::string::npos) << m;
    EXPECT_NE(m.find(hashHex(mb.worldHash)), std::string::npos) << m;
    EXPECT_NE(m.find("another world"), std::string::npos) << m;
  }
  EXPECT_NO_THROW(TileStore(d.file("s.db"), StoreMode::Resume, &ma));
  sql(d.file("s.db"), "UPDATE meta SET value = '99' WHERE key = 'format_version'");
  for (StoreMode mode : {StoreMode::ReadOnly, StoreMode::Resume}) {
    try {
      TileStore s(d.file("s.db"), mode, &ma);
      ADD_FAILURE() << "format version 99 was opened";
    } catch (const Error& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find("format version 99"), std::string::npos) << m;
      EXPECT_NE(m.find("version " + std::to_string(kTileStoreFormatVersion)), std::string::npos) << m;
    }
  }
  std::ofstream(d.file("junk.db")) << "not a database at all, just some text that is long enough";
  EXPECT_THROW(TileStore(d.file("junk.db"), StoreMode::ReadOnly), Error);
  EXPECT_THROW(TileStore(d.file("absent.db"), StoreMode::ReadOnly), Error);
}

TEST(TileStore, WorldHashCoversTileSettingsOnly) {
  TempDir d;
  const auto h = [&](const std::string& text) { return worldHash(*makeBody(d, "h.toml", text)); };
  const std::uint64_t base = h(worldText(1));
  EXPECT_EQ(base, h(worldText(1)));
  EXPECT_EQ(base, h(worldText(1, "", "# a comment changes nothing\n")));
  EXPECT_EQ(base, h(worldText(1) + "[render]\nsun = [0.0, 1.0, 0.0]\n"));  // not tile content
  EXPECT_NE(base, h(worldText(2)));                                      // the height graph
  EXPECT_NE(base, h(worldText(1, "twist = \"zero\"\n")));                // a [tiles] setting
  EXPECT_NE(base, h(worldText(1, "padding = 3\n")));
  std::string text = worldText(1);
  text.replace(text.find("radius = 2.0e5"), 14, "radius = 2.5e5");
  EXPECT_NE(base, h(text));  // the shape
  // max_level says how deep to bake, not what a tile holds.
  std::string deeper = worldText(1);
  deeper.replace(deeper.find("max_level = 6"), 13, "max_level = 9");
  EXPECT_EQ(base, h(deeper));
}

TEST(TileStore, WorldHashSeesTileKeysByTheirText) {
  // [tiles] keys enter the hash through the world file's text, so a setting this code does not
  // name (band limiting) still changes it. Skipped when this build's world format lacks the key.
  TempDir d;
  std::unique_ptr<Body> off;
  try {
    off = makeBody(d, "off.toml", worldText(1, "band_limit = false\n"));
  } catch (const Error&) {
    GTEST_SKIP() << "no [tiles] band_limit in this world format";
  }
  EXPECT_NE(worldHash(*off), worldHash(*makeBody(d, "on.toml", worldText(1))));
}

TEST(TileStore, FullDiskFailsClearlyAndLeavesTheStoreReadable) {
  TempDir d;
  auto body = makeBody(d, "w.toml", worldText(1));
  const auto meta = TileStoreMeta::forBody(*body, 3, "test");
  const auto first = keysToLevel(1);
  std::vector<TileKey> more;
  for (const auto& k : keysToLevel(3))
    if (k.level >= 2) more.push_back(k);
  const auto firstTiles = bakeAll(*body, first);
  const auto moreTiles = bakeAll(*body, more);  // baked before fork(): the child runs no TBB
  const std::string path = d.file("s.db");
  {
    TileStore s(path, StoreMode::Create, &meta);
    s.put(firstTiles);
  }
  const auto before = fs::file_size(path);
  int pipefd[2];
  ASSERT_EQ(::pipe(pipefd), 0);
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    ::close(pipefd[0]);
    ::signal(SIGXFSZ, SIG_IGN);  // writes past the limit fail with EFBIG instead of killing us
    rlimit rl{};
    rl.rlim_cur = rl.rlim_max = before + 32 * 1024;  // about a dozen more tiles fit
    ::setrlimit(RLIMIT_FSIZE, &rl);
    int code = 3;  // 3: no error at all
    std::string msg;
    try {
      TileStore s(path, StoreMode::Resume, &meta);
      s.put(moreTiles);  // one transaction of ~1.3 MB
    } catch (const Error& e) {
      msg = e.what();
      code = 0;
    } catch (...) {
      code = 4;
    }
    (void)!::write(pipefd[1], msg.data(), msg.size());
    ::close(pipefd[1]);
    ::_exit(code);
  }
  ::close(pipefd[1]);
  std::string msg;
  char buf[512];
  for (ssize_t n; (n = ::read(pipefd[0], buf, sizeof buf)) > 0;) msg.append(buf, std::size_t(n));
  ::close(pipefd[0]);
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  ASSERT_TRUE(WIFEXITED(status)) << "child died of a signal";
  ASSERT_EQ(WEXITSTATUS(status), 0) << "the write past the file size limit did not fail";
  EXPECT_TRUE(msg.find("SQLITE_FULL") != std::string::npos || msg.find("SQLITE_IOERR") != std::string::npos)
      << msg;
  EXPECT_NE(msg.find("rolled back"), std::string::npos) << msg;
  std::printf("full-disk error as reported: %s\n", msg.c_str());
  EXPECT_NE(msg.find(path), std::string::npos) << msg;
  // The store holds exactly what committed before, and reads fine (a hot journal, if any, is
  // rolled back by the next writer; a reader sees the committed state).
  {
    TileStore s(path, StoreMode::Resume, &meta);
    EXPECT_EQ(s.count(), first.size());
    EXPECT_TRUE(s.verify().bad.empty());
    for (std::size_t i = 0; i < first.size(); ++i) EXPECT_TRUE(bitEqual(*s.get(first[i]), firstTiles[i]));
    // Without the limit the same batch goes in.
    s.put(moreTiles);
    EXPECT_EQ(s.count(), first.size() + more.size());
  }
  TileStore r(path, StoreMode::ReadOnly);
  EXPECT_TRUE(r.verify().bad.empty());
}

TEST(TileStore, ShardsMergedEqualOneStore) {
  TempDir d;
  const Level2 w = level2Store(d);
  const auto& [body, keys, tiles, meta] = w;
  const int n = 3;
  for (int i = 0; i < n; ++i) {
    TileStore s(d.file("shard" + std::to_string(i) + ".db"), StoreMode::Create, &meta);
    std::vector<HermiteTile> mine;
    for (std::size_t k = 0; k < keys.size(); ++k)
      if (int(k % n) == i) mine.push_back(tiles[k]);
    s.put(mine);
  }
  {
    TileStore out(d.file("merged.db"), StoreMode::Create, &meta);
    for (int i = 0; i < n; ++i) {
      TileStore s(d.file("shard" + std::to_string(i) + ".db"), StoreMode::ReadOnly);
      EXPECT_GT(out.mergeFrom(s, 10), 0u);
    }
    TileStore again(d.file("shard0.db"), StoreMode::ReadOnly);
    EXPECT_EQ(out.mergeFrom(again), 0u);  // idempotent
  }
  TileStore one(d.file("one.db"), StoreMode::ReadOnly), merged(d.file("merged.db"), StoreMode::ReadOnly);
  ASSERT_EQ(one.keys(), merged.keys());
  for (std::uint64_t k : one.keys()) {
    const auto a = one.getRaw(TileKey::unpack(k)), b = merged.getRaw(TileKey::unpack(k));
    EXPECT_EQ(a->checksum, b->checksum);
    EXPECT_EQ(a->blob, b->blob);  // compression is deterministic too
    EXPECT_TRUE(bitEqual(*merged.get(TileKey::unpack(k)), *one.get(TileKey::unpack(k))));
  }
  // Shards of another world do not merge.
  auto other = makeBody(d, "o.toml", worldText(5));
  const auto mo = TileStoreMeta::forBody(*other, 2, "test");
  {
    TileStore s(d.file("other.db"), StoreMode::Create, &mo);
    s.put({other->bakeTile(keys[0])});
  }
  TileStore out(d.file("merged.db"), StoreMode::Resume, &meta);
  TileStore o(d.file("other.db"), StoreMode::ReadOnly);
  EXPECT_THROW(out.mergeFrom(o), Error);
}

// Several inputs at once (a k-way merge in key order): overlapping inputs give each tile once,
// the per-input counts add up, and two inputs that disagree on a tile are refused by name.
TEST(TileStore, OverlappingInputsMergeInOnePass) {
  TempDir d;
  const Level2 w = level2Store(d);
  const auto& [body, keys, tiles, meta] = w;
  {
    // a: the first two thirds, b: the last two thirds (the middle third is in both).
    TileStore a(d.file("a.db"), StoreMode::Create, &meta), b(d.file("b.db"), StoreMode::Create, &meta);
    a.put(std::vector<HermiteTile>(tiles.begin(), tiles.begin() + std::ptrdiff_t(2 * tiles.size() / 3)));
    b.put(std::vector<HermiteTile>(tiles.begin() + std::ptrdiff_t(tiles.size() / 3), tiles.end()));
  }
  TileStore a(d.file("a.db"), StoreMode::ReadOnly), b(d.file("b.db"), StoreMode::ReadOnly);
  {
    TileStore out(d.file("merged.db"), StoreMode::Create, &meta);
    const auto per = out.mergeFrom({&a, &b}, 7);  // batches smaller than either input
    ASSERT_EQ(per.size(), 2u);
    EXPECT_EQ(per[0], a.count());
    EXPECT_EQ(per[0] + per[1], tiles.size());
    EXPECT_EQ(out.mergeFrom({&b, &a}), (std::vector<std::size_t>{0, 0}));  // idempotent
  }
  TileStore one(d.file("one.db"), StoreMode::ReadOnly), merged(d.file("merged.db"), StoreMode::ReadOnly);
  ASSERT_EQ(one.keys(), merged.keys());
  for (std::uint64_t k : one.keys()) EXPECT_EQ(one.getRaw(TileKey::unpack(k))->blob, merged.getRaw(TileKey::unpack(k))->blob);
  // A tile that differs between two inputs (another bake of its key) is refused, naming both.
  HermiteTile changed = tiles[tiles.size() / 2];
  changed.texels[0][0] += 1.0f;
  {
    TileStore c(d.file("c.db"), StoreMode::Create, &meta);
    c.put({changed});
  }
  TileStore c(d.file("c.db"), StoreMode::ReadOnly);
  TileStore fresh(d.file("fresh.db"), StoreMode::Create, &meta);
  try {
    fresh.mergeFrom({&a, &c});
    FAIL() << "differing inputs merged";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("differs between"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("c.db"), std::string::npos) << e.what();
  }
}

// A store set (a folder of part stores and an index) reads as one store: the same keys, rows and
// tiles as one file holding them, in the same order, however the keys interleave between parts;
// copies of a tile in two parts count once, a copy that differs is refused, writes go to the part
// that owns the key, and a damaged, missing or stale index is refused with a clear error.
TEST(TileStore, StoreSetReadsAsOneStore) {
  TempDir d;
  const Level2 w = level2Store(d);
  const auto& [body, keys, tiles, meta] = w;
  const std::string set = d.file("set");
  fs::create_directories(set);
  // Three parts: runs of 5 keys dealt round robin (in bake order), and part 2 also holds a copy
  // of one of part 0's tiles.
  for (int i = 0; i < 3; ++i) {
    TileStore s(TileStore::setPartPath(set, i), StoreMode::Create, &meta);
    std::vector<HermiteTile> mine;
    for (std::size_t k = 0; k < keys.size(); ++k)
      if (int(k / 5 % 3) == i) mine.push_back(tiles[k]);
    if (i == 2) mine.push_back(tiles[0]);
    s.put(mine);
  }
  try {
    TileStore early(set, StoreMode::ReadOnly);
    FAIL() << "a set without an index opened";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("no index"), std::string::npos) << e.what();
  }
  const TileStore::SetSummary sum = TileStore::indexSet(set);
  EXPECT_EQ(sum.parts, 3u);
  EXPECT_EQ(sum.tiles, tiles.size());
  EXPECT_EQ(sum.duplicates, 1u);
  EXPECT_GT(sum.runs, 3u);
  {
    TileStore one(d.file("one.db"), StoreMode::ReadOnly), s(set, StoreMode::ReadOnly);
    EXPECT_TRUE(s.isSet());
    EXPECT_EQ(s.partCount(), 3u);
    EXPECT_EQ(s.meta().worldHash, meta.worldHash);
    ASSERT_EQ(s.keys(), one.keys());
    EXPECT_EQ(s.count(), tiles.size());
    for (const auto& t : tiles) {
      ASSERT_TRUE(s.contains(t.key));
      EXPECT_TRUE(bitEqual(*s.get(t.key), t));
    }
    EXPECT_FALSE(s.contains(TileKey::make(0, 3, 0, 0)));
    EXPECT_FALSE(s.get(TileKey::make(0, 3, 0, 0)).has_value());
    // A sequential scan in pages of 4 rows: every row once, in the single file's order.
    std::vector<std::uint64_t> a, b;
    for (std::optional<std::uint64_t> last;;) {
      const auto rows = s.rawAfter(last, 4);
      if (rows.empty()) break;
      for (const auto& r : rows) a.push_back(r.key);
      last = rows.back().key;
    }
    for (const auto& r : one.rawAfter(std::nullopt, 1u << 20)) b.push_back(r.key);
    EXPECT_EQ(a, b);
    const auto res = s.verify();
    EXPECT_EQ(res.checked, tiles.size());
    EXPECT_TRUE(res.bad.empty());
    // Merged into one file, the set equals the single store row for row.
    TileStore out(d.file("merged.db"), StoreMode::Create, &meta);
    EXPECT_EQ(out.mergeFrom(s), tiles.size());
    for (std::uint64_t k : one.keys()) EXPECT_EQ(out.getRaw(TileKey::unpack(k))->blob, one.getRaw(TileKey::unpack(k))->blob);
    EXPECT_THROW(s.put(std::vector<HermiteTile>{tiles[0]}), Error);  // read-only
  }
  // Writes through the set go to the part whose run holds the key, and the index stays valid.
  const TileKey extra = TileKey::make(3, 3, 5, 6);
  {
    TileStore s(set, StoreMode::Resume, &meta);
    s.put({body->bakeTile(extra)});
  }
  {
    TileStore s(set, StoreMode::ReadOnly);
    ASSERT_TRUE(s.contains(extra));
    EXPECT_TRUE(bitEqual(*s.get(extra), body->bakeTile(extra)));
    EXPECT_EQ(s.count(), tiles.size() + 1);
  }
  // A damaged index (one byte changed) is refused, naming the set; so is one naming a lost part.
  const std::string index = (fs::path(set) / TileStore::kSetIndexName).string();
  std::string text;
  {
    std::ifstream f(index);
    text.assign(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
  }
  std::string damaged = text;
  damaged[damaged.find("runs ") + 5] ^= 1;
  std::ofstream(index, std::ios::trunc) << damaged;
  try {
    TileStore s(set, StoreMode::ReadOnly);
    FAIL() << "a damaged index was read";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("index is damaged"), std::string::npos) << e.what();
  }
  std::ofstream(index, std::ios::trunc) << text;
  fs::rename(TileStore::setPartPath(set, 1), d.file("lost"));
  try {
    TileStore s(set, StoreMode::ReadOnly);
    FAIL() << "a set with a missing part opened";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("part-0001, which is missing"), std::string::npos) << e.what();
  }
  fs::rename(d.file("lost"), TileStore::setPartPath(set, 1));
  // A copy that differs from the tile it duplicates is refused by indexSet, naming both parts.
  HermiteTile changed = tiles[1];
  changed.texels[0][0] += 1.0f;
  {
    TileStore s(TileStore::setPartPath(set, 3), StoreMode::Create, &meta);
    s.put({changed});
  }
  try {
    (void)TileStore::indexSet(set);
    FAIL() << "differing copies indexed";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("differs between"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("part-0003"), std::string::npos) << e.what();
  }
  // A part of another world is refused.
  fs::remove(TileStore::setPartPath(set, 3));
  auto other = makeBody(d, "o.toml", worldText(5));
  const auto mo = TileStoreMeta::forBody(*other, 2, "test");
  {
    TileStore s(TileStore::setPartPath(set, 3), StoreMode::Create, &mo);
    s.put({other->bakeTile(keys[0])});
  }
  EXPECT_THROW((void)TileStore::indexSet(set), Error);
}

TEST(TileStore, ConcurrentReadersGetIdenticalTiles) {
  TempDir d;
  auto body = makeBody(d, "w.toml", worldText(1));
  const auto keys = keysToLevel(2);
  const auto tiles = bakeAll(*body, keys);
  const auto meta = TileStoreMeta::forBody(*body, 2, "test");
  TileStore s(d.file("s.db"), StoreMode::Create, &meta);
  s.put(tiles);
  std::atomic<int> wrong{0};
  std::vector<std::thread> th;
  for (int t = 0; t < 4; ++t)
    th.emplace_back([&, t] {
      for (int rep = 0; rep < 3; ++rep)
        for (std::size_t i = t; i < keys.size(); i += 2)
          if (!bitEqual(*s.get(keys[i]), tiles[i])) ++wrong;
    });
  for (auto& x : th) x.join();
  EXPECT_EQ(wrong.load(), 0);
}
