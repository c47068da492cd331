// Tile keys: packing, validation, parent/child, tile-local coordinates, edge and corner
// neighbours across cube-face edges.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <glm/geometric.hpp>
#include <random>
#include <set>
#include <string>
#include <vector>

#include "regolith/terrain/cube_sphere.hpp"
#include "regolith/terrain/error.hpp"
#include "regolith/terrain/tile_key.hpp"
#include "tolerances.hpp"

namespace {

using regolith::terrain::CornerNeighbours;
using regolith::terrain::cornerNeighbours;
using regolith::terrain::directionFromFace;
using regolith::terrain::kMaxTileLevel;
using regolith::terrain::neighbour;
using regolith::terrain::Projection;
using regolith::terrain::TileEdge;
using regolith::terrain::TileKey;
using regolith::terrain::TileNeighbour;
namespace tol = regolith::tol;

constexpr std::array<Projection, 2> kProjections = {Projection::Gnomonic, Projection::EquiAngular};
constexpr std::array<TileEdge, 4> kEdges = {TileEdge::SMin, TileEdge::SMax, TileEdge::TMin,
                                            TileEdge::TMax};
// Along-edge sample positions in tile units (ends, interior, non-dyadic).
constexpr std::array<double, 7> kAlong = {0.0, 0.125, 1.0 / 3.0, 0.5, 0.7, 0.875, 1.0};
// Distance outside a tile edge, in tile units, for the "which tile is next door" probe.
constexpr double kJustOutside = 1e-3;

std::uint32_t maxIndex(int level) {
  return (std::uint32_t{1} << level) - 1u;
}

double dist(const glm::dvec3& a, const glm::dvec3& b) {
  const glm::dvec3 d = glm::abs(a - b);
  return std::max({d.x, d.y, d.z});
}

glm::dvec3 dirAt(Projection p, const TileKey& k, const glm::dvec2& st) {
  return directionFromFace(p, k.face, k.projectionCoord(st));
}

template <class Fn>
void expectError(Fn&& fn, const std::string& needle) {
  try {
    fn();
    ADD_FAILURE() << "no throw, expected: " << needle;
  } catch (const regolith::Error& e) {
    EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
  }
}

TEST(TileKey, PackUnpackRoundTripAtEveryLevel) {
  std::mt19937_64 rng(17);
  for (int level = 0; level <= kMaxTileLevel; ++level) {
    const std::uint32_t hi = maxIndex(level);
    std::uniform_int_distribution<std::uint32_t> idx(0, hi);
    std::vector<std::array<std::uint32_t, 2>> xy = {{0, 0}, {hi, hi}, {0, hi}, {hi, 0}};
    for (int i = 0; i < 50; ++i) xy.push_back({idx(rng), idx(rng)});
    for (int face = 0; face < 6; ++face) {
      for (const auto& [x, y] : xy) {
        const TileKey k = TileKey::make(face, level, x, y);
        const std::uint64_t bits = k.pack();
        EXPECT_EQ(TileKey::unpack(bits), k) << k.toString();
        // Documented layout: [63..61] face, [60..56] level, [55..28] x, [27..0] y.
        EXPECT_EQ(bits >> 61, static_cast<std::uint64_t>(face));
        EXPECT_EQ((bits >> 56) & 0x1F, static_cast<std::uint64_t>(level));
        EXPECT_EQ((bits >> 28) & 0xFFFFFFF, x);
        EXPECT_EQ(bits & 0xFFFFFFF, y);
      }
    }
  }
  // One fully specified packing.
  EXPECT_EQ(TileKey::make(5, 28, maxIndex(28), maxIndex(28)).pack(), 0xBCFFFFFFFFFFFFFFull);
  EXPECT_EQ(TileKey::make(1, 0, 0, 0).pack(), std::uint64_t{1} << 61);
}

TEST(TileKey, InvalidKeysThrowNamingFieldAndRange) {
  expectError([] { (void)TileKey::make(6, 0, 0, 0); }, "tile face must be in [0, 5], got 6");
  expectError([] { (void)TileKey::make(-1, 0, 0, 0); }, "tile face must be in [0, 5], got -1");
  expectError([] { (void)TileKey::make(0, 29, 0, 0); }, "tile level must be in [0, 28], got 29");
  expectError([] { (void)TileKey::make(0, -1, 0, 0); }, "tile level must be in [0, 28], got -1");
  expectError([] { (void)TileKey::make(0, 5, 32, 0); }, "tile x must be in [0, 31], got 32");
  expectError([] { (void)TileKey::make(0, 5, 0, 40); }, "tile y must be in [0, 31], got 40");
  expectError([] { (void)TileKey::make(0, 0, 1, 0); }, "tile x must be in [0, 0], got 1");
  expectError([] { (void)TileKey::make(0, 28, 1u << 28, 0); }, "tile x must be in [0, 268435455]");
  // Packed keys: face 7, level 31, x beyond 2^level.
  expectError([] { (void)TileKey::unpack(std::uint64_t{7} << 61); },
              "tile face must be in [0, 5], got 7");
  expectError([] { (void)TileKey::unpack(std::uint64_t{31} << 56); },
              "tile level must be in [0, 28], got 31");
  expectError([] { (void)TileKey::unpack((std::uint64_t{3} << 56) | (std::uint64_t{8} << 28)); },
              "tile x must be in [0, 7], got 8");
  expectError([] { (void)TileKey::unpack((std::uint64_t{3} << 56) | 9u); },
              "tile y must be in [0, 7], got 9");
  expectError([] { (void)TileKey::unpack(std::uint64_t{7} << 61); }, "invalid packed tile key");
  // A hand-built invalid key is rejected by pack() and by the neighbour queries.
  const TileKey bad{2, 3, 8, 0};
  expectError([&] { (void)bad.pack(); }, "tile x must be in [0, 7], got 8");
  expectError([&] { (void)neighbour(Projection::Gnomonic, bad, TileEdge::SMin); }, "tile x");
  expectError(
      [] {
        (void)regolith::terrain::tileContaining(Projection::Gnomonic, glm::dvec3(1.0, 0.0, 0.0),
                                                29);
      },
      "tile level must be in [0, 28], got 29");
  expectError([] { (void)cornerNeighbours(Projection::Gnomonic, TileKey{}, 2, 0); },
              "corner cs must be in [0, 1], got 2");
}

TEST(TileKey, ParentChildConsistency) {
  std::mt19937_64 rng(23);
  for (int level = 0; level < kMaxTileLevel; ++level) {
    std::uniform_int_distribution<std::uint32_t> idx(0, maxIndex(level));
    for (int i = 0; i < 20; ++i) {
      const TileKey k = TileKey::make(static_cast<int>(rng() % 6), level, idx(rng), idx(rng));
      for (int q = 0; q < 4; ++q) {
        const TileKey c = k.child(q);
        EXPECT_EQ(c.level, level + 1);
        EXPECT_EQ(c.face, k.face);
        EXPECT_EQ(c.x, 2 * k.x + static_cast<std::uint32_t>(q & 1));
        EXPECT_EQ(c.y, 2 * k.y + static_cast<std::uint32_t>(q >> 1));
        EXPECT_EQ(c.parent(), k);
        // The child's (s, t) square is the parent's quadrant: corners agree exactly.
        const glm::dvec2 q0(0.5 * (q & 1), 0.5 * (q >> 1));
        EXPECT_EQ(c.projectionCoord({0.0, 0.0}), k.projectionCoord(q0));
        EXPECT_EQ(c.projectionCoord({1.0, 1.0}), k.projectionCoord(q0 + glm::dvec2(0.5)));
      }
    }
  }
  expectError([] { (void)TileKey::make(0, 0, 0, 0).parent(); },
              "tile level (parent) must be in [1, 28], got 0");
  expectError([] { (void)TileKey::make(0, 28, 0, 0).child(0); },
              "tile level (child) must be in [0, 27], got 28");
  expectError([] { (void)TileKey::make(0, 3, 0, 0).child(4); },
              "child quadrant must be in [0, 3], got 4");
}

TEST(TileKey, ToString) {
  EXPECT_EQ(TileKey::make(2, 5, 3, 7).toString(), "f2/L5/x3/y7");
  EXPECT_EQ(TileKey::make(5, 28, maxIndex(28), 0).toString(), "f5/L28/x268435455/y0");
}

TEST(TileKey, ProjectionAndTileCoordinates) {
  std::mt19937_64 rng(31);
  std::uniform_real_distribution<double> st(-0.25, 1.25);  // includes padding
  for (int level = 0; level <= kMaxTileLevel; ++level) {
    const std::uint32_t hi = maxIndex(level);
    // Face corners are exact.
    EXPECT_EQ(TileKey::make(0, level, 0, 0).projectionCoord({0.0, 0.0}), glm::dvec2(-1.0));
    EXPECT_EQ(TileKey::make(0, level, hi, hi).projectionCoord({1.0, 1.0}), glm::dvec2(1.0));
    std::uniform_int_distribution<std::uint32_t> idx(0, hi);
    const double scale = std::ldexp(1.0, level - 1);  // ds/dU
    for (int i = 0; i < 50; ++i) {
      const TileKey k = TileKey::make(0, level, idx(rng), idx(rng));
      const glm::dvec2 a(st(rng), st(rng));
      const glm::dvec2 UV = k.projectionCoord(a);
      // U = -1 + 2 (x + s) / 2^L.
      EXPECT_NEAR(UV.x, -1.0 + 2.0 * (k.x + a.x) / std::ldexp(1.0, level),
                  tol::kTileCoordRoundTripU);
      const glm::dvec2 back = k.tileCoord(UV);
      EXPECT_NEAR(back.x, a.x, tol::kTileCoordRoundTripU * scale) << k.toString();
      EXPECT_NEAR(back.y, a.y, tol::kTileCoordRoundTripU * scale) << k.toString();
    }
  }
}

TEST(TileKey, TileContainingHoldsTheDirection) {
  std::mt19937_64 rng(37);
  std::normal_distribution<double> g(0.0, 1.0);
  for (Projection p : kProjections) {
    for (int i = 0; i < 500; ++i) {
      const glm::dvec3 d(g(rng), g(rng), g(rng));
      for (int level = 0; level <= kMaxTileLevel; ++level) {
        const TileKey k = regolith::terrain::tileContaining(p, d, level);
        const glm::dvec2 st = k.tileCoord(regolith::terrain::projectOntoFace(p, k.face, d));
        EXPECT_GE(st.x, 0.0);
        EXPECT_LE(st.x, 1.0);
        EXPECT_GE(st.y, 0.0);
        EXPECT_LE(st.y, 1.0);
        if (level > 0) {
          EXPECT_EQ(k.parent(), regolith::terrain::tileContaining(p, d, level - 1));
        }
      }
    }
  }
}

// Tiles whose edges are checked: every tile at levels 0, 1 and 3; every face-edge tile at
// level 10; at level 24 (2^26 face-edge tiles) the face-corner tiles, the tiles around each
// face-edge midpoint and random face-edge tiles; random interior tiles at several levels.
std::vector<TileKey> neighbourTestTiles() {
  std::mt19937_64 rng(41);
  std::vector<TileKey> out;
  for (int level : {0, 1, 3}) {
    const std::uint32_t n = maxIndex(level) + 1;
    for (int f = 0; f < 6; ++f)
      for (std::uint32_t x = 0; x < n; ++x)
        for (std::uint32_t y = 0; y < n; ++y) out.push_back(TileKey::make(f, level, x, y));
  }
  auto addFaceEdge = [&](int f, int level, std::uint32_t i) {
    const std::uint32_t hi = maxIndex(level);
    for (const auto& [x, y] :
         std::array<std::array<std::uint32_t, 2>, 4>{{{i, 0}, {i, hi}, {0, i}, {hi, i}}}) {
      out.push_back(TileKey::make(f, level, x, y));
    }
  };
  for (int f = 0; f < 6; ++f) {
    for (std::uint32_t i = 0; i <= maxIndex(10); ++i) addFaceEdge(f, 10, i);
    const std::uint32_t hi24 = maxIndex(24);
    std::uniform_int_distribution<std::uint32_t> idx24(0, hi24);
    for (std::uint32_t i : {0u, 1u, hi24 / 2, hi24 / 2 + 1, hi24 - 1, hi24}) addFaceEdge(f, 24, i);
    for (int j = 0; j < 64; ++j) addFaceEdge(f, 24, idx24(rng));
    for (int level : {2, 5, 17, 24, 28}) {
      std::uniform_int_distribution<std::uint32_t> idx(0, maxIndex(level));
      for (int j = 0; j < 20; ++j) out.push_back(TileKey::make(f, level, idx(rng), idx(rng)));
    }
  }
  return out;
}

// The point with along-edge coordinate `along` on an edge, in tile-local (s, t).
glm::dvec2 edgePoint(TileEdge e, double along, double across) {
  switch (e) {
    case TileEdge::SMin:
      return {-across, along};
    case TileEdge::SMax:
      return {1.0 + across, along};
    case TileEdge::TMin:
      return {along, -across};
    case TileEdge::TMax:
      return {along, 1.0 + across};
  }
  return {};
}

// Which edge of the neighbour is the shared one, read off the mapping.
TileEdge sharedEdgeOnNeighbour(const TileNeighbour& nb, TileEdge e) {
  const int across = (e == TileEdge::SMin || e == TileEdge::SMax) ? 0 : 1;
  const auto& col = nb.axes[static_cast<std::size_t>(across)];
  const int j = col[0] != 0 ? 0 : 1;
  const double value = nb.map(edgePoint(e, 0.5, 0.0))[j];
  if (j == 0) return value > 0.5 ? TileEdge::SMax : TileEdge::SMin;
  return value > 0.5 ? TileEdge::TMax : TileEdge::TMin;
}

bool isSignedPermutation(const std::array<std::array<int, 2>, 2>& a) {
  const bool diag =
      a[0][1] == 0 && a[1][0] == 0 && std::abs(a[0][0]) == 1 && std::abs(a[1][1]) == 1;
  const bool anti =
      a[0][0] == 0 && a[1][1] == 0 && std::abs(a[0][1]) == 1 && std::abs(a[1][0]) == 1;
  return diag || anti;
}

TEST(TileNeighbours, SharedEdgesAgreeAndNeighbourOfNeighbourReturns) {
  const std::vector<TileKey> tiles = neighbourTestTiles();
  std::size_t crossings = 0;
  for (Projection p : kProjections) {
    for (const TileKey& k : tiles) {
      for (TileEdge e : kEdges) {
        const TileNeighbour nb = neighbour(p, k, e);
        ASSERT_EQ(nb.key.level, k.level);
        ASSERT_NE(nb.key, k);
        ASSERT_EQ(nb.crossesFace, nb.key.face != k.face) << k.toString();
        ASSERT_TRUE(isSignedPermutation(nb.axes)) << k.toString();
        if (nb.crossesFace) ++crossings;
        // The neighbour is the same for both projections (the cube's topology).
        const TileNeighbour other = neighbour(kProjections[1 - static_cast<int>(p)], k, e);
        ASSERT_EQ(other.key, nb.key);
        ASSERT_EQ(other.axes, nb.axes);
        ASSERT_EQ(other.offset, nb.offset);

        // Points on the shared edge: same direction from both tiles; the image lies on an edge
        // of the neighbour.
        const TileEdge back = sharedEdgeOnNeighbour(nb, e);
        for (double a : kAlong) {
          const glm::dvec2 st = edgePoint(e, a, 0.0);
          const glm::dvec2 st2 = nb.map(st);
          ASSERT_LT(dist(dirAt(p, k, st), dirAt(p, nb.key, st2)), tol::kSharedEdgeDirection)
              << k.toString() << " edge " << static_cast<int>(e) << " along " << a << " -> "
              << nb.key.toString();
          ASSERT_GE(std::min(st2.x, st2.y), 0.0);
          ASSERT_LE(std::max(st2.x, st2.y), 1.0);
        }
        // Just outside the edge is inside the neighbour tile.
        const glm::dvec3 outside = dirAt(p, k, edgePoint(e, 0.5, kJustOutside));
        ASSERT_EQ(regolith::terrain::tileContaining(p, outside, k.level), nb.key)
            << k.toString() << " edge " << static_cast<int>(e);

        // Back across the same edge: the original tile and the inverse mapping.
        const TileNeighbour nb2 = neighbour(p, nb.key, back);
        ASSERT_EQ(nb2.key, k) << k.toString() << " -> " << nb.key.toString();
        for (double a : kAlong) {
          const glm::dvec2 st = edgePoint(e, a, 0.0);
          const glm::dvec2 rt = nb2.map(nb.map(st));
          ASSERT_NEAR(rt.x, st.x, tol::kTileMapRoundTrip);
          ASSERT_NEAR(rt.y, st.y, tol::kTileMapRoundTrip);
        }
        // As affine maps the two compose to the identity exactly (integer entries).
        const glm::dvec2 o = nb2.map(nb.offset);
        ASSERT_EQ(o, glm::dvec2(0.0));
        for (int col = 0; col < 2; ++col) {
          for (int row = 0; row < 2; ++row) {
            int prod = 0;
            for (int m = 0; m < 2; ++m) {
              prod += nb2.axes[static_cast<std::size_t>(m)][static_cast<std::size_t>(row)] *
                      nb.axes[static_cast<std::size_t>(col)][static_cast<std::size_t>(m)];
            }
            ASSERT_EQ(prod, col == row ? 1 : 0);
          }
        }
      }
    }
  }
  EXPECT_GT(crossings, 0u);
}

TEST(TileNeighbours, AcrossFaceMapIsFirstOrderAcrossTheEdge) {
  // Off the shared edge the map is a linearisation: the across-edge coordinate matches the true
  // neighbour-local coordinate to O(eps^2). (The along-edge one is only O(eps): the cube's
  // faces shear against each other, e.g. gnomonic v' = v / (1 + delta).)
  for (Projection p : kProjections) {
    for (int level : {0, 1, 3}) {
      const std::uint32_t n = maxIndex(level) + 1;
      for (int f = 0; f < 6; ++f) {
        for (std::uint32_t x = 0; x < n; ++x) {
          for (std::uint32_t y = 0; y < n; ++y) {
            const TileKey k = TileKey::make(f, level, x, y);
            for (TileEdge e : kEdges) {
              const TileNeighbour nb = neighbour(p, k, e);
              if (!nb.crossesFace) continue;
              const int across = (e == TileEdge::SMin || e == TileEdge::SMax) ? 0 : 1;
              const auto& col = nb.axes[static_cast<std::size_t>(across)];
              const int j = col[0] != 0 ? 0 : 1;  // the neighbour's across axis
              for (double a : kAlong) {
                for (double eps : {kJustOutside, 10.0 * kJustOutside}) {
                  const glm::dvec2 st = edgePoint(e, a, eps);
                  const glm::dvec2 exact = nb.key.tileCoord(
                      regolith::terrain::projectOntoFace(p, nb.key.face, dirAt(p, k, st)));
                  ASSERT_LE(std::abs(exact[j] - nb.map(st)[j]),
                            tol::kAcrossEdgeSecondOrder * eps * eps)
                      << toString(p) << " " << k.toString() << " edge " << static_cast<int>(e);
                }
              }
            }
          }
        }
      }
    }
  }
}

TEST(TileNeighbours, LevelZeroFacesTouchTheFourNonOppositeFaces) {
  for (Projection p : kProjections) {
    for (int f = 0; f < 6; ++f) {
      std::set<int> faces;
      for (TileEdge e : kEdges) {
        const TileNeighbour nb = neighbour(p, TileKey::make(f, 0, 0, 0), e);
        EXPECT_TRUE(nb.crossesFace);
        faces.insert(nb.key.face);
      }
      EXPECT_EQ(faces.size(), 4u);
      EXPECT_EQ(faces.count(f), 0u);
      EXPECT_EQ(faces.count(f ^ 1), 0u);  // the opposite face
    }
  }
}

TEST(TileNeighbours, WithinFaceIsAShift) {
  const TileKey k = TileKey::make(3, 4, 5, 6);
  const TileNeighbour n = neighbour(Projection::EquiAngular, k, TileEdge::SMin);
  EXPECT_EQ(n.key, TileKey::make(3, 4, 4, 6));
  EXPECT_FALSE(n.crossesFace);
  EXPECT_EQ(n.map({0.0, 0.25}), glm::dvec2(1.0, 0.25));
  EXPECT_EQ(neighbour(Projection::EquiAngular, k, TileEdge::TMax).key, TileKey::make(3, 4, 5, 7));
}

// Index of the corner of `k` whose direction is `w`, or -1 if none.
int matchingCorner(Projection p, const TileKey& k, const glm::dvec3& w) {
  for (int c = 0; c < 4; ++c) {
    if (dist(dirAt(p, k, glm::dvec2(c & 1, c >> 1)), w) < tol::kSharedEdgeDirection) return c;
  }
  return -1;
}

TEST(TileNeighbours, CornerNeighboursShareTheVertex) {
  std::vector<TileKey> tiles = neighbourTestTiles();
  std::size_t cubeCorners = 0;
  std::size_t ordinary = 0;
  for (Projection p : kProjections) {
    for (const TileKey& k : tiles) {
      const std::uint32_t hi = maxIndex(k.level);
      for (int c = 0; c < 4; ++c) {
        const int cs = c & 1;
        const int ct = c >> 1;
        const bool atCubeCorner =
            (cs == 1 ? k.x == hi : k.x == 0) && (ct == 1 ? k.y == hi : k.y == 0);
        const glm::dvec3 w = dirAt(p, k, glm::dvec2(cs, ct));
        if (atCubeCorner) {  // a cube corner: all three components have magnitude 1/sqrt(3)
          const glm::dvec3 a = glm::abs(w);
          ASSERT_NEAR(a.x, a.y, tol::kSharedEdgeDirection);
          ASSERT_NEAR(a.y, a.z, tol::kSharedEdgeDirection);
        }
        const CornerNeighbours cn = cornerNeighbours(p, k, cs, ct);
        ASSERT_EQ(cn.count, atCubeCorner ? 2 : 3) << k.toString() << " corner " << c;
        (atCubeCorner ? cubeCorners : ordinary) += 1;
        std::set<std::uint64_t> seen = {k.pack()};
        for (int i = 0; i < cn.count; ++i) {
          const TileKey& n = cn.keys[static_cast<std::size_t>(i)];
          ASSERT_EQ(n.level, k.level);
          ASSERT_TRUE(seen.insert(n.pack()).second) << "duplicate " << n.toString();
          const int nc = matchingCorner(p, n, w);
          ASSERT_GE(nc, 0) << k.toString() << " corner " << c << ": " << n.toString()
                           << " does not contain the vertex";
          // Seen from the neighbour, the same vertex has the same set of tiles.
          const CornerNeighbours back = cornerNeighbours(p, n, nc & 1, nc >> 1);
          ASSERT_EQ(back.count, cn.count);
          std::set<std::uint64_t> fromBack = {n.pack()};
          for (int j = 0; j < back.count; ++j)
            fromBack.insert(back.keys[static_cast<std::size_t>(j)].pack());
          std::set<std::uint64_t> fromHere = {k.pack()};
          for (int j = 0; j < cn.count; ++j)
            fromHere.insert(cn.keys[static_cast<std::size_t>(j)].pack());
          ASSERT_EQ(fromBack, fromHere) << k.toString() << " corner " << c;
        }
      }
    }
  }
  // Both kinds of vertex were exercised.
  EXPECT_GT(cubeCorners, 0u);
  EXPECT_GT(ordinary, 0u);
}

TEST(TileNeighbours, LevelZeroCornersAreCubeCorners) {
  for (int f = 0; f < 6; ++f) {
    for (int c = 0; c < 4; ++c) {
      const CornerNeighbours cn =
          cornerNeighbours(Projection::Gnomonic, TileKey::make(f, 0, 0, 0), c & 1, c >> 1);
      EXPECT_EQ(cn.count, 2);
      EXPECT_NE(cn.keys[0].face, cn.keys[1].face);
    }
  }
}

}  // namespace
