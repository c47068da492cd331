// The streaming quadtree's CPU side: band limiting, selection, production and the cache, and the
// level blend's continuity (terrain/streaming.hpp).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <numbers>
#include <random>

#include <glm/geometric.hpp>

#include "regolith/terrain/body.hpp"
#include "regolith/terrain/layers.hpp"
#include "regolith/terrain/streaming.hpp"
#include "regolith/terrain/world.hpp"

using namespace regolith::terrain;

namespace {

// A 1000 km moon with detail down to metres (16 octaves from 400 km: the finest is 6 m), so
// every level of the quadtree leaves out something; small tiles keep the tests fast.
const char* kWorld = R"(
name = "streaming test"
[shape]
type = "sphere"
radius = 1.0e6
[[layers]]
name = "terrain"
type = "fbm"
octaves = 16
wavelength = 4.0e5
amplitude = 3000.0
seed = 5
[tiles]
N = 33
max_level = 20
)";

const Body& body() {
  static const Body b(parseWorld(kWorld));
  return b;
}

// A camera `alt` metres above the ground at (lat, lon) looking along heading with pitch (degrees).
View viewAt(const Body& b, double lat, double lon, double alt, double heading, double pitch,
            int w = 320, int h = 180) {
  alt += b.surfaceAtLatLon(lat, lon, Source::direct()).heightMeters;
  const glm::dmat3 enu = b.enuFrame(lat, lon);
  const double k = std::numbers::pi / 180.0;
  const glm::dvec3 horiz = std::sin(heading * k) * enu[0] + std::cos(heading * k) * enu[1];
  View v;
  v.position = b.geodeticToBody(lat, lon, alt);
  v.forward = glm::normalize(std::cos(pitch * k) * horiz + std::sin(pitch * k) * enu[2]);
  v.up = glm::normalize(-std::sin(pitch * k) * horiz + std::cos(pitch * k) * enu[2]);
  v.width = w;
  v.height = h;
  return v;
}

int deepestContaining(const Selection& s, const glm::dvec3& w) {
  int best = -1;
  for (int L = 0; L <= kMaxTileLevel; ++L) {
    const TileKey k = tileContaining(Projection::EquiAngular, w, L);
    bool found = false;
    for (const auto& t : s.tiles)
      if (t == k) found = true;
    if (!found) break;
    best = L;
  }
  return best;
}

}  // namespace

TEST(BandLimit, KeepsTheOctavesItsTexelsHoldAndFadesTheLastIn) {
  LayerContext ctx{1.0e6};
  NoiseParams p;
  p.octaves = 12;
  p.wavelengthMeters = 1.0e5;  // k0 = 10: cells 1/10, 1/20, 1/40, ...
  const NodePtr full = makeFbm(ctx, p);
  auto withOctaves = [&](int m) {
    NoiseParams q = p;
    q.octaves = m;
    return makeFbm(ctx, q);
  };
  const NodePtr three = withOctaves(3), four = withOctaves(4);
  // Texel 1/120 with the fBm margin of one texel per cell keeps k = 10, 20, 40, 80; the last has
  // 120/80 = 1.5 texels per cell, half way from entering (1) to full weight (2).
  ASSERT_EQ(kBandMargin.fbm, 1.0);
  const NodePtr cut = bandLimit(full, 1.0 / 120.0);
  std::mt19937 rng(3);
  std::normal_distribution<double> nd;
  for (int i = 0; i < 200; ++i) {
    const glm::dvec3 w = glm::normalize(glm::dvec3(nd(rng), nd(rng), nd(rng)));
    const HeightSample c = cut->eval(w), a = three->eval(w), f = four->eval(w);
    // One weight on the value and on the gradient: the gradient is still the function's.
    // Tolerance: double rounding of sums of O(100 m) terms.
    EXPECT_NEAR(c.value, a.value + 0.5 * (f.value - a.value), 1e-9);
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(c.grad[k], a.grad[k] + 0.5 * (f.grad[k] - a.grad[k]), 1e-6);
  }
  // Continuity in the texel size: just before and just after octave 5 (cell 1/160) enters, the
  // function is the same to the fade's first-order change.
  const glm::dvec3 w0 = glm::normalize(glm::dvec3(0.2, 0.7, -0.4));
  const double before = bandLimit(full, 1.0 / 159.999)->eval(w0).value;
  const double after = bandLimit(full, 1.0 / 160.001)->eval(w0).value;
  EXPECT_NEAR(before, after, 1e-3 * p.amplitudeMeters);
  EXPECT_EQ(bandLimit(full, 1.0 / 160.001)->spec().fbm[0].octaves, 5);
  EXPECT_EQ(bandLimit(full, 1.0 / 159.999)->spec().fbm[0].octaves, 4);
  // Nothing above the cutoff: the node itself comes back.
  EXPECT_EQ(bandLimit(full, 1e-9).get(), full.get());
  // Nothing is forced in: a tile coarser than the first octave's cell holds nothing of the layer.
  EXPECT_EQ(bandLimit(full, 0.2)->eval(glm::dvec3(1, 0, 0)).value, 0.0);
  EXPECT_EQ(bandLimit(full, 0.2)->eval(w0).grad, glm::dvec3(0.0));
  // Composites and craters follow; a crater class is kept while its diameter spans the margin.
  CraterParams c;
  c.maxRadiusMeters = 1.0e4;
  c.classes = 6;  // diameters 20 km .. 625 m: in x units 0.02 .. 6.25e-4
  const NodePtr craters = makeCraters(ctx, c);
  const NodePtr sum = makeSum({full, craters});
  EXPECT_NE(bandLimit(sum, 1.0 / 100.0).get(), sum.get());
  EXPECT_EQ(bandLimit(sum, 1e-9).get(), sum.get());
  EXPECT_EQ(bandLimit(craters, 0.02 / kBandMargin.craters * 1.01)->spec().kind, NodeSpec::Kind::Constant);
  // The kept class, plus the mean of the classes left out (docs/math.md 12).
  const NodePtr one = bandLimit(craters, 0.02 / kBandMargin.craters * 0.99);
  ASSERT_EQ(one->spec().kind, NodeSpec::Kind::Sum);
  EXPECT_EQ(one->children()[0]->spec().craters.classes, 1);
  EXPECT_EQ(one->children()[1]->spec().kind, NodeSpec::Kind::Constant);
}

TEST(BandLimit, EachLevelDropsWhatItsTexelsCannotHold) {
  const Body& b = body();
  // Level 0 of N = 17 has ~ 144 km texels: the octaves below ~ 290 km wavelength are gone, so
  // level 0 and the full function differ; level 20 (~ 0.14 m texels) keeps all 16 octaves.
  const glm::dvec3 w = glm::normalize(glm::dvec3(0.3, -0.5, 0.8));
  EXPECT_NE(b.tileFunction(0).eval(w).value, b.tileFunction().eval(w).value);
  EXPECT_EQ(b.tileFunction(20).eval(w).value, b.tileFunction().eval(w).value);
  // The tiles come from the band-limited function: the same key baked full differs.
  const TileKey k = tileContaining(Projection::EquiAngular, w, 3);
  const HermiteTile lim = b.bakeTile(k), full = b.bakeTile(k, false);
  EXPECT_NE(std::memcmp(lim.texels.data(), full.texels.data(), lim.bytes()), 0);
}

TEST(Selection, CoarseFarAwayFineNearTheCamera) {
  const Body& b = body();
  LodSettings s;
  // From 10 000 km the whole body spans ~ 20 pixels of 180: a handful of coarse tiles.
  const Selection far = selectTiles(b, viewAt(b, 10, 20, 1.0e7, 0, -90), s);
  std::printf("far: %zu tiles, deepest %d\n", far.tiles.size(), far.deepest);
  EXPECT_LE(far.deepest, 2);
  EXPECT_LE(far.tiles.size(), 30u);
  // From 20 m above the ground looking at the horizon: deep tiles under the camera, within the
  // cap (through a streamer, whose resident tiles bound the heights of their children).
  StreamSettings ss;
  ss.wait = true;
  TileStreamer st(b, ss);
  const Selection near = st.update(viewAt(b, 10, 20, 20.0, 0, -10));
  std::printf("near: %zu tiles (%zu leaves, %zu culled), deepest %d, coarsened by %.1f levels\n",
              near.tiles.size(), near.leaves, near.culled, near.deepest, near.coarsened);
  EXPECT_GE(near.deepest, 14);
  EXPECT_LE(near.tiles.size(), s.maxTiles);
  EXPECT_GE(deepestContaining(near, b.directionAt(10, 20)), 14);
  // The far side of the body is behind the horizon: only level-0 tiles there.
  const glm::dvec3 antipode = -b.directionAt(10, 20);
  EXPECT_EQ(deepestContaining(near, antipode), 0);
  // Deterministic.
  TileStreamer st2(b, ss);
  EXPECT_EQ(st2.update(viewAt(b, 10, 20, 20.0, 0, -10)).tiles, near.tiles);
}

TEST(Selection, EveryVisiblePointHasTheLevelItsFootprintNeeds) {
  const Body& b = body();
  StreamSettings ss;
  ss.wait = true;
  const LodSettings& s = ss.lod;
  TileStreamer st(b, ss);
  const View v = viewAt(b, -30, 100, 2000.0, 45, -20);
  const Selection sel = st.update(v);
  std::printf("selection from 2 km: %zu tiles (%zu leaves, %zu culled), deepest %d\n",
              sel.tiles.size(), sel.leaves, sel.culled, sel.deepest);
  ASSERT_FALSE(sel.truncated);
  const double R = b.referenceRadius();
  const glm::dvec3 fw = v.forward, right = glm::normalize(glm::cross(fw, v.up));
  const glm::dvec3 up = glm::cross(right, fw);
  const double ty = std::tan(0.5 * v.fovYDeg * std::numbers::pi / 180.0);
  const double tx = ty * v.width / v.height;
  int checked = 0;
  for (int j = 0; j < 18; ++j)
    for (int i = 0; i < 32; ++i) {
      const double x = ((i + 0.5) / 32 * 2 - 1) * tx, y = ((j + 0.5) / 18 * 2 - 1) * ty;
      const glm::dvec3 d = glm::normalize(fw + x * right - y * up);
      const double bq = glm::dot(v.position, d), c = glm::dot(v.position, v.position) - R * R;
      if (bq * bq - c < 0) continue;  // sky
      const double t = -bq - std::sqrt(bq * bq - c);
      if (t <= 0) continue;
      const glm::dvec3 p = v.position + t * d;
      const double lambda = lodAtDistance(sel.bias, t);
      const int need = std::clamp(int(std::ceil(lambda - s.blendStart)), 0, b.desc().maxLevel);
      EXPECT_GE(deepestContaining(sel, glm::normalize(p)), need) << "pixel " << i << "," << j;
      ++checked;
    }
  EXPECT_GT(checked, 300);
}

TEST(Streamer, StaysWithinItsBudgetOverALongPath) {
  const Body& b = body();
  StreamSettings s;
  s.lod.maxTiles = 400;
  s.maxInFlight = 16;
  const std::size_t tileBytes = 37 * 37 * 16;
  s.cpuBudgetBytes = tileBytes * (s.lod.maxTiles + s.maxInFlight) + tileBytes / 2;
  s.wait = true;
  TileStreamer st(b, s);
  // 150 frames flying 300 m above the ground along a parallel, 2 km per frame.
  for (int f = 0; f < 150; ++f) {
    const double lon = 0.0115 * f * 180.0 / std::numbers::pi * 2000.0 / 1.0e6 / 0.0115;
    st.update(viewAt(b, 5, lon, 300.0, 90, -15));
    const StreamStats ss = st.stats();
    ASSERT_LE(ss.cpuBytes, s.cpuBudgetBytes) << "frame " << f;
    ASSERT_EQ(ss.missing, 0u) << "frame " << f;
  }
  const StreamStats ss = st.stats();
  std::printf("path: produced %zu, evicted %zu, hit rate %.3f, %.1f KiB of %.1f KiB, %.2f ms/tile\n",
              ss.produced, ss.evicted, ss.hitRate, ss.cpuBytes / 1024.0,
              ss.cpuBudgetBytes / 1024.0, ss.produceMsMean);
  EXPECT_GT(ss.evicted, 0u);  // the path outgrew the budget, so eviction really ran
  EXPECT_GT(ss.hitRate, 0.5);
}

TEST(Streamer, BackgroundProductionConvergesWithoutBlocking) {
  const Body& b = body();
  StreamSettings s;
  s.maxInFlight = 8;
  TileStreamer st(b, s);
  const View v = viewAt(b, 40, -60, 500.0, 10, -20);
  st.update(v);
  EXPECT_LE(st.stats().pending, 8u);
  for (int i = 0; i < 200 && st.stats().missing > 0; ++i) {
    st.waitIdle();
    st.update(v);
    ASSERT_LE(st.stats().pending, 8u);
  }
  EXPECT_EQ(st.stats().missing, 0u);
  // Tiles made in the background equal those of a deterministic (waiting) run, and two waiting
  // runs select the same tiles.
  StreamSettings w = s;
  w.wait = true;
  TileStreamer st2(b, w), st3(b, w);
  st2.update(v);
  st3.update(v);
  ASSERT_EQ(st2.selection().tiles, st3.selection().tiles);
  std::size_t common = 0;
  for (const auto& k : st2.selection().tiles) {
    auto a = st.find(k), c = st2.find(k);
    ASSERT_TRUE(c);
    if (!a) continue;
    ++common;
    ASSERT_EQ(std::memcmp(a->texels.data(), c->texels.data(), a->bytes()), 0);
  }
  EXPECT_GT(common, st2.selection().tiles.size() / 2);
}

// A worker that finishes a tile goes on with the children the last selection wants, without
// waiting for the next update(): one update() and the production it starts reach several
// levels, and everything produced is a tile of that selection.
TEST(Streamer, AFinishedTileGoesOnWithItsWantedChildren) {
  const Body& b = body();
  StreamSettings s;
  s.maxInFlight = 8;
  TileStreamer st(b, s);
  st.update(viewAt(b, 40, -60, 500.0, 10, -20));
  st.waitIdle();
  int deepest = -1;
  std::size_t found = 0;
  for (const auto& k : st.selection().tiles)
    if (st.find(k)) {
      ++found;
      deepest = std::max(deepest, k.level);
    }
  std::printf("one update: %zu of %zu selected tiles produced, deepest level %d\n", found,
              st.selection().tiles.size(), deepest);
  EXPECT_GE(deepest, 3);
  EXPECT_EQ(st.stats().produced, found);
}

// Height along the ground from below the camera outwards, through several level boundaries
// (located by bisection to 0.1 mm). With the blend the surface is continuous there; with the
// deepest tile alone (no blend) it steps by the octaves the coarser level leaves out.
TEST(Continuity, NoStepWhereLevelsMeet) {
  const Body& b = body();
  StreamSettings s;
  s.wait = true;
  TileStreamer st(b, s);
  const View v = viewAt(b, 12, 34, 30.0, 0, -5);
  const Selection& sel = st.update(v);
  std::printf("selection: %zu tiles, deepest %d%s\n", sel.tiles.size(), sel.deepest,
              sel.truncated ? " (capped)" : "");
  ResidentSurface blended(b, sel.bias, s.lod.blendStart);
  ResidentSurface deepest(b, 1e9, s.lod.blendStart);  // lambda always huge: the deepest tile
  for (const auto& k : sel.tiles) {
    blended.add(st.find(k));
    deepest.add(st.find(k));
  }
  const glm::dvec3 w0 = b.directionAt(12, 34);
  const glm::dvec3 north = b.enuFrame(12, 34)[1];
  const double R = b.referenceRadius();
  auto at = [&](double dist) {
    const double a = dist / R;
    return glm::normalize(std::cos(a) * w0 + std::sin(a) * north);
  };
  auto camDist = [&](const glm::dvec3& p) { return glm::length(v.position - R * p); };
  double jumpBlend = 0, jumpHard = 0, slopeMax = 0;
  int boundaries = 0;
  const double e = 5e-5;  // metres either side of a boundary
  double prev = 1.0;
  int prevLevel = deepest.sample(at(prev), camDist(at(prev))).level;
  for (int i = 1; i <= 20000; ++i) {
    const double d = 1.0 + 30000.0 * i / 20000.0;
    const int lv = deepest.sample(at(d), camDist(at(d))).level;
    slopeMax = std::max(slopeMax, glm::length(blended.sample(at(d), camDist(at(d))).gradS) / R);
    if (lv != prevLevel) {
      double lo = prev, hi = d;
      for (int k = 0; k < 40 && hi - lo > 1e-4; ++k) {
        const double m = 0.5 * (lo + hi);
        (deepest.sample(at(m), camDist(at(m))).level == prevLevel ? lo : hi) = m;
      }
      const double c = 0.5 * (lo + hi);
      const glm::dvec3 p0 = at(c - e), p1 = at(c + e);
      const BlendedSample q0 = blended.sample(p0, camDist(p0)), q1 = blended.sample(p1, camDist(p1));
      if (std::getenv("REGOLITH_DEBUG"))
        std::printf("boundary at %.3f m: levels %d|%d weights %.3f|%.3f lambda %.3f jump %.3g\n", c,
                    q0.level, q1.level, q0.weight, q1.weight, lodAtDistance(sel.bias, camDist(p0)),
                    std::abs(q1.height - q0.height));
      jumpBlend = std::max(jumpBlend, std::abs(q1.height - q0.height));
      jumpHard = std::max(jumpHard, std::abs(deepest.sample(p1, camDist(p1)).height -
                                             deepest.sample(p0, camDist(p0)).height));
      ++boundaries;
    }
    prev = d;
    prevLevel = lv;
  }
  std::printf("level boundaries crossed: %d; largest step across one (%.1f mm apart): blended "
              "%.3g m, deepest tile only %.3g m; steepest slope %.3f\n",
              boundaries, 2e3 * e, jumpBlend, jumpHard, slopeMax);
  EXPECT_GE(boundaries, 4);
  // Continuous: across a boundary the blended surface moves no more than its steepest slope
  // allows over the gap (x 2 for float rounding of the tile values, + 10 um), while the hard
  // switch steps by what the coarser level leaves out.
  EXPECT_LE(jumpBlend, 2.0 * slopeMax * 2 * e + 1e-5);
  EXPECT_GT(jumpHard, 20.0 * jumpBlend);
}
