#pragma once
// Hermite heightfield tiles (docs/architecture.md, docs/math.md sections 2, 3, 6).
//
// Layout: N x N vertex-centred nodes per tile at s_i = i d, d = 1/(N-1), shared with the
// neighbour tiles (and, at face edges, the neighbour face), plus a padding ring of `pad` nodes on
// every side evaluated directly from the height function (never copied). Storage is row-major
// with rows along t: index (j + pad) * stride + (i + pad), stride = N + 2 pad, i along s.
// Each node holds (H, S, T, X) = (h - heightRef, d h_s, d h_t, d^2 h_st): metres relative to
// the tile's reference height, derivatives with respect to the tile's own (s, t) in [0, 1],
// scaled by the texel spacing so the Hermite blend needs no per-query scale.
// h_s, h_t come from the height graph's analytic gradient by the chain rule through the
// projection: h_s = 2^(1-L) dH/dx . w_U.
#include <cstdint>
#include <memory>
#include <vector>

#include <glm/vec4.hpp>

#include "regolith/terrain/cube_sphere.hpp"
#include "regolith/terrain/layers.hpp"
#include "regolith/terrain/tile_key.hpp"

namespace regolith::terrain {

// How the twist h_st is stored. FiniteDifference: the symmetrised difference of the neighbouring
// analytic gradients (docs/math.md 3(b), O(d^2) error, keeps value O(d^4) / gradient O(d^3)).
// Zero: X = 0 (free; value O(d^2), gradient O(d)).
enum class TwistMode : std::uint8_t { Zero = 0, FiniteDifference = 1 };
const char* toString(TwistMode m);

inline constexpr int kMinTileN = 2;
inline constexpr int kMaxTileN = 1025;
inline constexpr int kMinTilePad = 1;
inline constexpr int kMaxTilePad = 4;

struct TileBakeSettings {
  int N = 65;    // nodes per edge, kMinTileN..kMaxTileN
  int pad = 2;   // padding ring; bicubic + finite differences needs 2, Hermite 2x2 needs 1
  Projection projection = Projection::EquiAngular;
  TwistMode twist = TwistMode::FiniteDifference;
  int threads = 0;  // 0: use the TBB default arena; 1: bake on the calling thread
  void validate() const;  // throws regolith::Error naming the parameter and range
};

template <class Real>
struct BasicHermiteTile {
  using Texel = glm::vec<4, Real, glm::defaultp>;
  TileKey key;
  int N = 0;
  int pad = 0;
  Projection projection = Projection::EquiAngular;
  TwistMode twist = TwistMode::FiniteDifference;
  double heightRef = 0;   // metres; stored H are relative to this: the function at the centre
  double minHeight = 0;   // metres (absolute), over the stored nodes incl. padding
  double maxHeight = 0;
  double maxSlopeRad = 0; // max |grad_S h| / R over the nodes (tangent of the steepest slope)
  std::vector<Texel> texels;

  int stride() const { return N + 2 * pad; }
  double texelSpacing() const { return 1.0 / (N - 1); }
  // i, j in [-pad, N - 1 + pad].
  const Texel& at(int i, int j) const { return texels[(j + pad) * stride() + (i + pad)]; }
  std::size_t bytes() const { return texels.size() * sizeof(Texel); }
};
using HermiteTile = BasicHermiteTile<float>;
using HermiteTileD = BasicHermiteTile<double>;  // for accuracy studies (no storage rounding)

// Memory a tile bake reuses: the evaluation grid and each thread's batch buffers. A bake with a
// scratch allocates only the tile it returns; one without allocates and first-touches about
// 80 bytes per node every time (2.2 MB at N = 256), which page faults make the larger part of a
// bake on machines where a fault is slow. A scratch serves one bake at a time.
class TileBakeScratch {
 public:
  TileBakeScratch();
  ~TileBakeScratch();
  TileBakeScratch(const TileBakeScratch&) = delete;
  TileBakeScratch& operator=(const TileBakeScratch&) = delete;
  struct Impl;
  Impl& impl() { return *impl_; }

 private:
  std::unique_ptr<Impl> impl_;
};

// Bakes a tile from the height function. radiusMeters is the reference radius used only for the
// slope figure maxSlopeRad. Deterministic: identical bits for any thread count, with or without
// a scratch.
template <class Real>
BasicHermiteTile<Real> bakeTile(const HeightNode& f, const TileKey& key,
                                const TileBakeSettings& settings, double radiusMeters);
template <class Real>
BasicHermiteTile<Real> bakeTile(const HeightNode& f, const TileKey& key,
                                const TileBakeSettings& settings, double radiusMeters,
                                TileBakeScratch& scratch);

// One cell of a tile, baked on its own: the nodes (i0, j0) .. (i0 + 1, j0 + 1) of tile `key` with
// one ring of padding, in a tile of N = 2 (its `key` stays the whole tile's). Its nodes are the
// whole tile's nodes: the same directions, the same evaluation (lanes of a batch never interact)
// and the same reference height (the function at the tile's centre), so its texels are the
// tile's bits and a query gets the tile's answer exactly. What one Hermite query needs: 36 evaluations where a tile
// needs (N + 2 pad + 2)^2 (5041 at N = 65). Sample it with sampleTileCell (samplers.hpp).
struct TileCell {
  HermiteTile nodes;
  int i0 = 0, j0 = 0;  // the cell's first node in the whole tile
  int tileN = 0;       // the whole tile's N
};
TileCell bakeTileCell(const HeightNode& f, const TileKey& key, const TileBakeSettings& settings,
                      int i0, int j0, double radiusMeters, TileBakeScratch& scratch);

}  // namespace regolith::terrain
