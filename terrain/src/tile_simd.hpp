// SIMD kernels of the tile bake's geometry (tile_simd.cpp): the per-node directions before the
// height function is evaluated and the Hermite derivatives after. Private to regolith_terrain.
#pragma once

#include <cstddef>
#include <glm/vec3.hpp>

#include "regolith/terrain/cube_sphere.hpp"
#include "regolith/terrain/layers.hpp"

namespace regolith::terrain::simd {

// One grid row at gnomonic plane coordinate v, columns u[0..n): the unit directions
// w = P / rho (P = e_m + u e_s + v e_t, rho = |P|) and 1 / rho.
void tileRowDirections(const FaceFrame& f, const double* u, double v, std::size_t n, glm::dvec3* w,
                       double* invRho);

// The same row after evaluation: h, the scaled derivatives S = scale grad . w_U and
// T = scale grad . w_V (w_U = c(u) dw/du, w_V = c(v) dw/dv, faceTangentsFromPlane's formulas),
// and |P_T grad|^2 (the squared slope), from the samples and the directions' 1 / rho.
void tileRowDerivatives(const FaceFrame& f, const double* u, const double* cu, double v, double cv,
                        const double* invRho, double scale, const HeightSample* samples,
                        std::size_t n, double* h, double* S, double* T, double* slope);

}  // namespace regolith::terrain::simd
