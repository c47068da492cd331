// Queries of tiles nobody has baked evaluate only their cell (Body::bakeCell): the same nodes, the
// same reference height and the same blend as the whole tile, so the answer is the tile's, bit for
// bit. And batches grouped by tile (Body::surfaceBatch) agree with single queries exactly.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <random>
#include <string>

#include "regolith/terrain/body.hpp"
#include "regolith/terrain/samplers.hpp"
#include "regolith/terrain/world.hpp"

using namespace regolith::terrain;

namespace {

const std::string kWorlds = std::string(REGOLITH_SOURCE_DIR) + "/worlds";

class CellQuery : public ::testing::TestWithParam<const char*> {};

TEST_P(CellQuery, CellIsTheTileBitForBit) {
  const Body body(loadWorld(kWorlds + "/" + GetParam() + ".toml"));
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  for (const int level : {3, 9}) {
    for (int k = 0; k < 3; ++k) {
      const TileKey key = TileKey::make(int(rng() % 6), level, std::uint32_t(rng() % (1u << level)),
                                        std::uint32_t(rng() % (1u << level)));
      const HermiteTile t = body.bakeTile(key);
      for (int q = 0; q < 40; ++q) {
        // Interior points, and the far edges and corners (the last cell's x = 1).
        glm::dvec2 st(u(rng), u(rng));
        if (q == 0) st = {1.0, 1.0};
        if (q == 1) st = {0.0, 1.0};
        if (q == 2) st = {1.0, u(rng)};
        const TileCell c = body.bakeCell(key, st);
        // The cell's texels are the tile's, bit for bit (the lanes of a batch never interact, and
        // the reference height is the function at the tile's centre).
        ASSERT_EQ(c.nodes.heightRef, t.heightRef);
        for (int j = 0; j < 3; ++j)
          for (int i = 0; i < 3; ++i) {
            const auto& a = c.nodes.at(i, j);
            const auto& b = t.at(c.i0 + i, c.j0 + j);
            ASSERT_EQ(a.x, b.x) << GetParam() << " " << key.toString() << " node " << i << "," << j;
            ASSERT_EQ(a.y, b.y);
            ASSERT_EQ(a.z, b.z);
            ASSERT_EQ(a.w, b.w);
          }
        const SurfaceSample whole = sampleSurface(t, SampleMethod::Hermite, st, body.referenceRadius());
        const SurfaceSample cell = sampleSurfaceCell(c, st, body.referenceRadius());
        ASSERT_EQ(cell.height, whole.height) << GetParam() << " " << key.toString();
        ASSERT_EQ(cell.gradS, whole.gradS) << GetParam() << " " << key.toString();
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(ShippedWorlds, CellQuery, ::testing::Values("default", "earth", "mars", "moon", "rubble"));

// Body::detailBound(L) bounds what band limiting leaves out at level L (the streamer widens tile
// radius ranges by it): the full tile function minus the level's, at 4,000 random directions per
// level. What is left out is the dropped detail minus the mean a tile keeps in its place, so the
// bound counts that mean on both sides.
class DetailBound : public ::testing::TestWithParam<const char*> {};

TEST_P(DetailBound, BoundsWhatBandLimitingLeavesOut) {
  const Body body(loadWorld(kWorlds + "/" + GetParam() + ".toml"));
  std::mt19937_64 rng(12);
  std::normal_distribution<double> nd;
  for (const int level : {2, 6, 10, 14}) {
    double worst = 0;
    for (int i = 0; i < 4000; ++i) {
      const glm::dvec3 w = glm::normalize(glm::dvec3(nd(rng), nd(rng), nd(rng)));
      worst = std::max(worst, std::abs(body.tileFunction().eval(w).value - body.tileFunction(level).eval(w).value));
    }
    std::printf("%s level %d: largest |full - limited| %.4g m, bound %.4g m\n", GetParam(), level, worst,
                body.detailBound(level));
    EXPECT_LE(worst, body.detailBound(level)) << GetParam() << " level " << level;
  }
}

INSTANTIATE_TEST_SUITE_P(ShippedWorlds, DetailBound, ::testing::Values("default", "earth", "mars", "moon", "rubble"));

TEST(Queries, SingleQueriesBakeNoTiles) {
  const Body body(loadWorld(kWorlds + "/earth.toml"));
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> lat(-90, 90), lon(-180, 180);
  for (int i = 0; i < 200; ++i) (void)body.surfaceAtLatLon(lat(rng), lon(rng), Source{});
  EXPECT_EQ(body.cachedBytes(), 0u) << "a default query baked (and cached) a whole tile";
}

TEST(Queries, IsCachedSaysWhetherTileWouldBake) {
  // Options with a budget of about one tile: a second tile evicts the first.
  BodyOptions opt;
  const Body probe(loadWorld(kWorlds + "/moon.toml"));
  const TileKey a{2, 1, 1, 0}, b{2, 1, 0, 1};
  opt.tileCacheBytes = probe.tile(a)->bytes();
  const Body body(loadWorld(kWorlds + "/moon.toml"), opt);
  EXPECT_FALSE(body.isCached(a));
  (void)body.tile(a);
  EXPECT_TRUE(body.isCached(a));
  EXPECT_FALSE(body.isCached(b));
  (void)body.tile(b);
  EXPECT_TRUE(body.isCached(b));
  EXPECT_FALSE(body.isCached(a)) << "evicted within the byte budget";
}

TEST(Queries, GroupedBatchMatchesSingleQueries) {
  const Body body(loadWorld(kWorlds + "/default.toml"));
  std::mt19937_64 rng(5);
  std::normal_distribution<double> nd;
  // Half the queries spread over the sphere (cells), half packed in one level-4 tile (whole).
  std::vector<glm::dvec3> dirs;
  for (int i = 0; i < 300; ++i) dirs.push_back({nd(rng), nd(rng), nd(rng)});
  const glm::dvec3 c = glm::normalize(glm::dvec3(1, 0.2, 0.1));
  for (int i = 0; i < 3000; ++i) dirs.push_back(c + 1e-3 * glm::dvec3(nd(rng), nd(rng), nd(rng)));
  const Source src = Source::tiles(4);
  std::vector<SurfacePoint> batch(dirs.size());
  body.surfaceBatch(dirs.data(), dirs.size(), src, batch.data());
  EXPECT_GT(body.cachedBytes(), 0u) << "the packed tile was not baked whole";
  const Body fresh(loadWorld(kWorlds + "/default.toml"));  // nothing cached: every query a cell
  for (std::size_t i = 0; i < dirs.size(); i += 7) {
    const SurfacePoint one = fresh.surfaceAt(dirs[i], src);
    ASSERT_EQ(batch[i].heightMeters, one.heightMeters) << i;
    ASSERT_EQ(batch[i].normal, one.normal) << i;
  }
}

}  // namespace
