#pragma once
// CPU reconstruction from one tile type, every method the engine compares
// (docs/architecture.md). Each returns the height (metres) and its derivatives with respect to the tile's
// (s, t): analytic for Hermite (from the same 4 texel reads), central finite differences of the
// sampler itself for the others (step kFdStepTexels texels; 4 extra reconstructions).
//
// Texel reads per value: nearest 1, bilinear 4, bicubic (Catmull-Rom) 16, fast bicubic (the
// cubic B-spline folded into 4 bilinear taps; 16 texels read without filtering hardware; it
// smooths rather than interpolates), Hermite 4 (vec4).
#include <cstdint>

#include <glm/vec2.hpp>
#include <glm/vec3.hpp>
#include <glm/vec2.hpp>

#include "regolith/terrain/hermite_tile.hpp"

namespace regolith::terrain {

enum class SampleMethod : std::uint8_t { Nearest, Bilinear, Bicubic, FastBicubic, Hermite };
const char* toString(SampleMethod m);
// Minimum padding a method needs for (s, t) in [0, 1] including its finite-difference stencil.
int requiredPad(SampleMethod m);

// Finite-difference step of the baseline gradients, in texels: half a texel keeps the stencil
// inside the padding and resolves the reconstructed surface's own slope.
inline constexpr double kFdStepTexels = 0.5;

struct TileSample {
  double height = 0;  // metres (absolute)
  double hs = 0;      // dh/ds, metres per unit s
  double ht = 0;      // dh/dt
};

// (s, t) in [0, 1]^2 (clamped into the tile). withGradient = false skips the finite differences.
template <class Real>
TileSample sampleTile(const BasicHermiteTile<Real>& tile, SampleMethod method, glm::dvec2 st,
                      bool withGradient = true);

struct SurfaceSample {
  double height = 0;        // metres above the reference sphere
  glm::dvec3 direction{0};  // unit w
  glm::dvec3 gradS{0};      // grad_S h, metres per radian
  glm::dvec3 normal{0};     // unit outward normal of r = R + h
};

// Height, sphere gradient and radial normal at tile-local (s, t) over a sphere of radius R.
template <class Real>
SurfaceSample sampleSurface(const BasicHermiteTile<Real>& tile, SampleMethod method,
                            glm::dvec2 st, double radiusMeters);

// The cell of a Hermite query at tile-local (s, t) in [0, 1]^2: (i0, j0) as the whole tile's
// Hermite sampler picks it (the last cell at the far edges).
glm::ivec2 cellOf(int tileN, glm::dvec2 st);
// The Hermite 2x2 over a baked cell (hermite_tile.hpp), at the whole tile's (s, t): the same
// blend as sampleTile(tile, Hermite, st) on the whole tile's texels.
TileSample sampleTileCell(const TileCell& cell, glm::dvec2 st);
SurfaceSample sampleSurfaceCell(const TileCell& cell, glm::dvec2 st, double radiusMeters);

}  // namespace regolith::terrain
