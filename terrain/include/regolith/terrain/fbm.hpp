#pragma once
// Fractal sums of gradient noise: the octave schedule shared by the scalar reference and the
// SIMD batch path, so the two compute the same function.
//
// Octave i (0-based) samples p_i = k_i x + o_i with k_i = k0 lacunarity^i (lattice units per unit
// of x), offset o_i = octaveOffset(seed, i) and seed_i = octaveSeed(seed, i); its weight is gain^i
// (times `fade` for the last octave).
// x is the evaluation point in units of the body radius (on the unit sphere for surface points).
#include <cstdint>

#include <glm/vec3.hpp>

#include "regolith/terrain/noise.hpp"

namespace regolith::terrain {

inline constexpr int kMaxOctaves = 32;

struct FbmSpec {
  NoiseBasis basis = NoiseBasis::Perlin;
  int octaves = 8;          // 1..kMaxOctaves
  double k0 = 1.0;          // lattice units per unit x for octave 0 (radius / wavelength)
  double lacunarity = 2.0;  // > 1
  double gain = 0.5;        // (0, 1]
  std::uint32_t seed = 0;
  // Weight of the last octave, in [0, 1]: band limiting fades an octave in as tiles become fine
  // enough for it (docs/streaming.md), and the same factor scales its value and its gradient.
  double fade = 1.0;
};

// Weight of octave i whose undamped weight is w = gain^i: the last octave carries the fade.
inline double octaveWeight(const FbmSpec& s, int i, double w) {
  return i == s.octaves - 1 ? w * s.fade : w;
}

inline std::uint32_t octaveSeed(std::uint32_t seed, int i) {
  return seed + 0x9E3779B9u * static_cast<std::uint32_t>(i + 1);
}

// Offset of octave i in lattice units, in [0, 64)^3: decorrelates octaves that would otherwise all
// vanish together at integer lattice points (lacunarity 2 maps lattice points onto lattice points).
inline glm::dvec3 octaveOffset(std::uint32_t seed, int i) {
  const std::uint32_t s = octaveSeed(seed, i);
  const std::uint32_t a = latticeHash(s, 1, 2, 3), b = latticeHash(s, 4, 5, 6),
                      c = latticeHash(s, 7, 8, 9);
  constexpr double kScale = 64.0 / 4294967296.0;
  return {a * kScale, b * kScale, c * kScale};
}

// Scalar reference (double): value = sum_i gain^i N_i(p_i); grad = d value / d x.
NoiseSample fbmScalar(const FbmSpec& spec, const glm::dvec3& x);

}  // namespace regolith::terrain
