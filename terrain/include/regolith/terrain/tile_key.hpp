#pragma once
// Tile keys: (face, level, x, y) packed in 64 bits. At level L a face holds 2^L x 2^L tiles.
// Layout (bit 63 = most significant): [63..61] face (3 bits), [60..56] level (5 bits),
// [55..28] x (28 bits), [27..0] y (28 bits). Levels 0..kMaxTileLevel (= 28).
// Tile-local parameters (s, t) in [0, 1]^2 map to projection coordinates
//   U = -1 + 2 (x + s) / 2^L,   V = -1 + 2 (y + t) / 2^L     (formed in double).
#include <array>
#include <cstdint>
#include <string>

#include <glm/vec2.hpp>

#include "regolith/terrain/cube_sphere.hpp"

namespace regolith::terrain {

inline constexpr int kMaxTileLevel = 28;

struct TileKey {
  int face = 0;
  int level = 0;
  std::uint32_t x = 0;
  std::uint32_t y = 0;

  // Throws regolith::Error naming the field and allowed range when out of range.
  static TileKey make(int face, int level, std::uint32_t x, std::uint32_t y);
  std::uint64_t pack() const;
  static TileKey unpack(std::uint64_t bits);  // throws on an invalid packing

  TileKey parent() const;               // level must be > 0
  TileKey child(int quadrant) const;    // quadrant 0..3 = (x bit, y bit); level < kMaxTileLevel
  std::string toString() const;         // "f2/L5/x3/y7"

  // Projection coordinates of tile-local (s, t); (s, t) may be outside [0, 1] (padding).
  glm::dvec2 projectionCoord(const glm::dvec2& st) const;
  // Tile-local (s, t) of projection coordinates (U, V) on this tile's face.
  glm::dvec2 tileCoord(const glm::dvec2& UV) const;

  friend bool operator==(const TileKey&, const TileKey&) = default;
};

// The tile at a level that contains direction d (face by faceFromDirection).
TileKey tileContaining(Projection p, const glm::dvec3& d, int level);

// Edge index: 0 = s-min (s = 0), 1 = s-max (s = 1), 2 = t-min, 3 = t-max.
enum class TileEdge : std::uint8_t { SMin = 0, SMax = 1, TMin = 2, TMax = 3 };

// How the neighbour's (s', t') relate to this tile's (s, t) near the shared edge:
//   (s', t') = offset + axes * (s, t), where axes is a signed permutation matrix (entries -1, 0, 1;
//   column-major: axes[0] = image of the s axis, axes[1] = image of the t axis).
// Within a face this is exact everywhere. Across a face edge it is exact on the shared edge itself
// (the along-edge coordinate agrees up to sign/swap) and a first-order description across it.
struct TileNeighbour {
  TileKey key;
  std::array<std::array<int, 2>, 2> axes{};  // axes[col][row]
  glm::dvec2 offset{0.0};
  bool crossesFace = false;
  glm::dvec2 map(const glm::dvec2& st) const;
};

// Same-level neighbour across an edge (always exists on the cube sphere).
TileNeighbour neighbour(Projection p, const TileKey& key, TileEdge edge);

// The tiles (same level, other than key) that share the tile's corner (s, t) = (cs, ct) with
// cs, ct in {0, 1}. Three at an ordinary vertex, two at a cube corner.
struct CornerNeighbours {
  int count = 0;
  std::array<TileKey, 3> keys{};
};
CornerNeighbours cornerNeighbours(Projection p, const TileKey& key, int cs, int ct);

}  // namespace regolith::terrain
