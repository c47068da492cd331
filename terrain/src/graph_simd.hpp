// SIMD kernels of the height graph's glue (graph_simd.cpp). Private to regolith_terrain.
#pragma once

#include <cstddef>

#include "regolith/terrain/layers.hpp"

namespace regolith::terrain::simd {

// The mask's blend (layers/compose.cpp, MaskNode::combinePositive) for n points with weights
// u > 0: out = {c.value S, S c.grad + (c.value S') m.grad} with S = S7(u), S' = dScale (u (1 - u))^3
// below u = 1 and S = 1, S' = 0 from there on. The scalar expression's operations in its order
// and no contraction into FMAs, so every lane gives the scalar result bit for bit. out may be c.
void maskBlend(const HeightSample* c, const HeightSample* m, const double* u, std::size_t n,
               double dScale, HeightSample* out);

// A noise kernel's float results times its amplitude a, as HeightSample: out = a (v, g) when
// mode is Set, out = +0 + a (v, g) for FirstOfSum, out += a (v, g) for Add (a sum's first child
// and the others, SumNode). The scalar loops' operations, lane by lane.
enum class ScaleMode { Set, FirstOfSum, Add };
void scaledSamples(const float* v, const float* gx, const float* gy, const float* gz, std::size_t n,
                   double a, ScaleMode mode, HeightSample* out);

}  // namespace regolith::terrain::simd
