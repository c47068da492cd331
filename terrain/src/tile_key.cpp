// Tile keys, tile-local coordinates and same-level adjacency on the cube sphere.
// Layout and conventions: regolith/terrain/tile_key.hpp. Coordinates are formed in double.
#include "regolith/terrain/tile_key.hpp"

#include <algorithm>
#include <cassert>
#include <cmath>
#include <cstdio>

#include "regolith/terrain/error.hpp"

namespace regolith::terrain {
namespace {

constexpr int kFaceShift = 61;
constexpr int kLevelShift = 56;
constexpr int kXShift = 28;
constexpr std::uint64_t kLevelMask = 0x1F;       // 5 bits
constexpr std::uint64_t kIndexMask = 0xFFFFFFF;  // 28 bits

// Largest tile index at a level: 2^level - 1 (level in [0, kMaxTileLevel]).
std::uint32_t maxIndex(int level) {
  return (std::uint32_t{1} << level) - 1u;
}

// Throws regolith::Error unless key is a valid (face, level, x, y).
void validate(const TileKey& key) {
  (void)TileKey::make(key.face, key.level, key.x, key.y);
}

// Tile index along one axis of a face containing projection coordinate U, clamped to the face:
// floor((U + 1) 2^(level-1)) in [0, 2^level - 1].
std::uint32_t tileIndex(double U, int level) {
  const double i = std::floor(std::ldexp(U + 1.0, level - 1));
  const double hi = static_cast<double>(maxIndex(level));
  return static_cast<std::uint32_t>(std::clamp(i, 0.0, hi));
}

TileEdge edgeOf(int axis, bool atMax) {
  if (axis == 0) return atMax ? TileEdge::SMax : TileEdge::SMin;
  return atMax ? TileEdge::TMax : TileEdge::TMin;
}

// Neighbour across an edge of `key` that lies on a cube-face edge. Derived geometrically: the
// shared edge's midpoint picks the neighbour tile; its end points, projected onto the neighbour
// face, land on two of the neighbour's corners, which fixes the along-edge axis, sign and offset.
// The across-edge axis is oriented so that leaving `key` enters the neighbour.
TileNeighbour crossFaceNeighbour(Projection p, const TileKey& key, int acrossAxis, bool atMax) {
  const FaceFrame& f = faceFrame(key.face);
  const glm::dvec3 axisDir = acrossAxis == 0 ? f.s : f.t;
  const int nface = faceFromDirection(p, atMax ? axisDir : -axisDir).face;
  const int alongAxis = 1 - acrossAxis;
  const double c0 = atMax ? 1.0 : 0.0;  // this tile's across coordinate on the shared edge

  auto neighbourUV = [&](double along) {
    glm::dvec2 st(0.0);
    st[acrossAxis] = c0;
    st[alongAxis] = along;
    return projectOntoFace(p, nface, directionFromFace(p, key.face, key.projectionCoord(st)));
  };

  TileNeighbour nb;
  nb.crossesFace = true;
  const glm::dvec2 mid = neighbourUV(0.5);
  nb.key = TileKey{nface, key.level, tileIndex(mid.x, key.level), tileIndex(mid.y, key.level)};

  // Neighbour-local (s', t') of the edge end points: tile corners up to rounding.
  const glm::dvec2 raw0 = nb.key.tileCoord(neighbourUV(0.0));
  const glm::dvec2 raw1 = nb.key.tileCoord(neighbourUV(1.0));
  const glm::dvec2 a0 = glm::dvec2(std::round(raw0.x), std::round(raw0.y));
  const glm::dvec2 a1 = glm::dvec2(std::round(raw1.x), std::round(raw1.y));
  assert(std::abs(raw0.x - a0.x) < 1e-3 && std::abs(raw0.y - a0.y) < 1e-3);
  assert(std::abs(raw1.x - a1.x) < 1e-3 && std::abs(raw1.y - a1.y) < 1e-3);

  const int nbAlong = a0.x != a1.x ? 0 : 1;  // the neighbour axis that varies along the edge
  const int nbAcross = 1 - nbAlong;
  assert(a0[nbAcross] == a1[nbAcross] && std::abs(a1[nbAlong] - a0[nbAlong]) == 1.0);
  const int alongSign = a1[nbAlong] > a0[nbAlong] ? 1 : -1;
  const double e = a0[nbAcross];         // the neighbour's across coordinate on the edge (0 or 1)
  const int signOut = atMax ? 1 : -1;    // direction that leaves this tile
  const int signIn = e == 0.0 ? 1 : -1;  // direction that enters the neighbour
  const int acrossSign = signOut * signIn;

  nb.axes[static_cast<std::size_t>(alongAxis)][static_cast<std::size_t>(nbAlong)] = alongSign;
  nb.axes[static_cast<std::size_t>(acrossAxis)][static_cast<std::size_t>(nbAcross)] = acrossSign;
  nb.offset[nbAlong] = a0[nbAlong];
  nb.offset[nbAcross] = e - acrossSign * c0;
  return nb;
}

}  // namespace

TileKey TileKey::make(int face, int level, std::uint32_t x, std::uint32_t y) {
  requireRange("tile face", face, 0, 5);
  requireRange("tile level", level, 0, kMaxTileLevel);
  requireRange("tile x", x, std::uint32_t{0}, maxIndex(level));
  requireRange("tile y", y, std::uint32_t{0}, maxIndex(level));
  return TileKey{face, level, x, y};
}

std::uint64_t TileKey::pack() const {
  validate(*this);
  return (static_cast<std::uint64_t>(face) << kFaceShift) |
         (static_cast<std::uint64_t>(level) << kLevelShift) |
         (static_cast<std::uint64_t>(x) << kXShift) | static_cast<std::uint64_t>(y);
}

TileKey TileKey::unpack(std::uint64_t bits) {
  const int face = static_cast<int>(bits >> kFaceShift);
  const int level = static_cast<int>((bits >> kLevelShift) & kLevelMask);
  const auto x = static_cast<std::uint32_t>((bits >> kXShift) & kIndexMask);
  const auto y = static_cast<std::uint32_t>(bits & kIndexMask);
  try {
    return make(face, level, x, y);
  } catch (const Error& e) {
    char hex[32];
    std::snprintf(hex, sizeof hex, "0x%016llx", static_cast<unsigned long long>(bits));
    throw Error(std::string("invalid packed tile key ") + hex + ": " + e.what());
  }
}

TileKey TileKey::parent() const {
  validate(*this);
  requireRange("tile level (parent)", level, 1, kMaxTileLevel);
  return TileKey{face, level - 1, x >> 1, y >> 1};
}

TileKey TileKey::child(int quadrant) const {
  validate(*this);
  requireRange("child quadrant", quadrant, 0, 3);
  requireRange("tile level (child)", level, 0, kMaxTileLevel - 1);
  const auto qx = static_cast<std::uint32_t>(quadrant & 1);
  const auto qy = static_cast<std::uint32_t>(quadrant >> 1);
  return TileKey{face, level + 1, (x << 1) | qx, (y << 1) | qy};
}

std::string TileKey::toString() const {
  return "f" + std::to_string(face) + "/L" + std::to_string(level) + "/x" + std::to_string(x) +
         "/y" + std::to_string(y);
}

glm::dvec2 TileKey::projectionCoord(const glm::dvec2& st) const {
  // U0 = -1 + 2x/2^L is exact in double (x < 2^28); then one rounding for the s term.
  const double U0 = std::ldexp(static_cast<double>(x), 1 - level) - 1.0;
  const double V0 = std::ldexp(static_cast<double>(y), 1 - level) - 1.0;
  return {U0 + std::ldexp(st.x, 1 - level), V0 + std::ldexp(st.y, 1 - level)};
}

glm::dvec2 TileKey::tileCoord(const glm::dvec2& UV) const {
  const double U0 = std::ldexp(static_cast<double>(x), 1 - level) - 1.0;
  const double V0 = std::ldexp(static_cast<double>(y), 1 - level) - 1.0;
  return {std::ldexp(UV.x - U0, level - 1), std::ldexp(UV.y - V0, level - 1)};
}

glm::dvec2 TileNeighbour::map(const glm::dvec2& st) const {
  return {offset.x + axes[0][0] * st.x + axes[1][0] * st.y,
          offset.y + axes[0][1] * st.x + axes[1][1] * st.y};
}

TileKey tileContaining(Projection p, const glm::dvec3& d, int level) {
  requireRange("tile level", level, 0, kMaxTileLevel);
  const FaceCoord fc = faceFromDirection(p, d);
  return TileKey{fc.face, level, tileIndex(fc.uv.x, level), tileIndex(fc.uv.y, level)};
}

TileNeighbour neighbour(Projection p, const TileKey& key, TileEdge edge) {
  validate(key);
  const int acrossAxis = (edge == TileEdge::SMin || edge == TileEdge::SMax) ? 0 : 1;
  const bool atMax = edge == TileEdge::SMax || edge == TileEdge::TMax;
  const std::uint32_t index = acrossAxis == 0 ? key.x : key.y;
  const bool onFaceEdge = atMax ? index == maxIndex(key.level) : index == 0;
  if (onFaceEdge) return crossFaceNeighbour(p, key, acrossAxis, atMax);

  // Same face: shift the index by one; (s', t') = (s, t) -+ 1 along the across axis.
  TileNeighbour nb;
  nb.key = key;
  std::uint32_t& moved = acrossAxis == 0 ? nb.key.x : nb.key.y;
  moved = atMax ? moved + 1u : moved - 1u;
  nb.axes = {{{1, 0}, {0, 1}}};
  nb.offset[acrossAxis] = atMax ? -1.0 : 1.0;
  return nb;
}

CornerNeighbours cornerNeighbours(Projection p, const TileKey& key, int cs, int ct) {
  validate(key);
  requireRange("corner cs", cs, 0, 1);
  requireRange("corner ct", ct, 0, 1);
  const TileNeighbour acrossS = neighbour(p, key, edgeOf(0, cs == 1));
  const TileNeighbour acrossT = neighbour(p, key, edgeOf(1, ct == 1));
  CornerNeighbours out;
  out.keys[0] = acrossS.key;
  out.keys[1] = acrossT.key;

  const std::uint32_t hi = maxIndex(key.level);
  const bool cubeCorner =
      (cs == 1 ? key.x == hi : key.x == 0) && (ct == 1 ? key.y == hi : key.y == 0);
  if (cubeCorner) {  // three faces meet: the two edge neighbours are all
    out.count = 2;
    return out;
  }
  // Diagonal tile: from the s-neighbour, cross the edge that this tile's t edge maps to. The
  // corner lies on the shared edge, where the mapping is exact, so its image is a corner of it.
  const glm::dvec2 corner = acrossS.map(glm::dvec2(cs, ct));
  const int j = acrossS.axes[1][0] != 0 ? 0 : 1;  // neighbour axis carrying this tile's t
  out.keys[2] = neighbour(p, acrossS.key, edgeOf(j, corner[j] > 0.5)).key;
  out.count = 3;
  return out;
}

}  // namespace regolith::terrain
