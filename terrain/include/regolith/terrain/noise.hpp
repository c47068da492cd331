#pragma once
// Gradient noise with exact analytic gradients (and Hessians, for the exact gradient of eroded
// fBm), evaluated at 3-D lattice coordinates p (p = k x, k = radius / wavelength).
//
// Precision: p is formed in double, then split into a 64-bit integer cell C = floor(p) and a
// local offset F = p - C in [0, 1] (exact in double by Sterbenz' lemma) before any arithmetic on
// the offset. The scalar reference evaluates the offset in double; the SIMD batch path
// (noise_simd.hpp) in float. Noise is deterministic: a pure function of (seed, p).
//
// Hash: 32-bit, FastNoise-style prime products of the low words of the cell, mixed with the high
// words (so the full int64 cell matters), then one multiply; the gradient index is the top 4 bits.
// The SIMD path uses the identical hash, so scalar and SIMD differ only by float rounding.
#include <cstdint>

#include <glm/mat3x3.hpp>
#include <glm/vec3.hpp>

namespace regolith::terrain {

enum class NoiseBasis : std::uint8_t { Perlin = 0, Simplex = 1 };
const char* toString(NoiseBasis b);

// Lattice coordinates beyond this magnitude are refused by the layers (the double ulp of p would
// exceed 1e-6 cells): 2^33 = 8.6e9.
inline constexpr double kMaxLatticeCoordinate = 8589934592.0;

struct LatticePoint {
  std::int64_t cell[3];
  double frac[3];  // in [0, 1] (closed: 1 is possible for tiny negative p, see docs/math.md 9)
};
LatticePoint splitLattice(const glm::dvec3& p);

// Hash constants shared with the SIMD path.
namespace hashc {
inline constexpr std::uint32_t kPrimeX = 501125321u;
inline constexpr std::uint32_t kPrimeY = 1136930381u;
inline constexpr std::uint32_t kPrimeZ = 1720413743u;
inline constexpr std::uint32_t kHiX = 0x9E3779B1u;
inline constexpr std::uint32_t kHiY = 0x85EBCA77u;
inline constexpr std::uint32_t kHiZ = 0xC2B2AE3Du;
inline constexpr std::uint32_t kMix = 0x27d4eb2du;
}  // namespace hashc

inline std::uint32_t latticeHash(std::uint32_t seed, std::int64_t x, std::int64_t y,
                                 std::int64_t z) {
  const auto ux = static_cast<std::uint64_t>(x), uy = static_cast<std::uint64_t>(y),
             uz = static_cast<std::uint64_t>(z);
  std::uint32_t h = seed ^ (static_cast<std::uint32_t>(ux) * hashc::kPrimeX) ^
                    (static_cast<std::uint32_t>(uy) * hashc::kPrimeY) ^
                    (static_cast<std::uint32_t>(uz) * hashc::kPrimeZ) ^
                    (static_cast<std::uint32_t>(ux >> 32) * hashc::kHiX) ^
                    (static_cast<std::uint32_t>(uy >> 32) * hashc::kHiY) ^
                    (static_cast<std::uint32_t>(uz >> 32) * hashc::kHiZ);
  return h * hashc::kMix;
}

// Gradient table (Perlin's improved-noise 12 edge vectors + 4 repeats), indexed by hash >> 28.
inline constexpr float kGradX[16] = {1, -1, 1, -1, 1, -1, 1, -1, 0, 0, 0, 0, 1, -1, 0, 0};
inline constexpr float kGradY[16] = {1, 1, -1, -1, 0, 0, 0, 0, 1, -1, 1, -1, 1, 1, -1, -1};
inline constexpr float kGradZ[16] = {0, 0, 0, 0, 1, 1, -1, -1, 1, 1, -1, -1, 0, 0, 1, -1};

// Simplex: kernel radius^2 and output scale (so the range is about [-1, 1]).
inline constexpr double kSimplexR2 = 0.5;
inline constexpr double kSimplexScale = 70.0;

struct NoiseSample {
  double value = 0;
  glm::dvec3 grad{0.0};  // d value / d p (per lattice unit)
};
struct NoiseHessianSample {
  double value = 0;
  glm::dvec3 grad{0.0};
  glm::dmat3 hess{0.0};  // symmetric, d2 value / dp_i dp_j
};

// Perlin gradient noise, quintic fade (C2), range about [-1, 1].
double perlin(std::uint32_t seed, const glm::dvec3& p);
NoiseSample perlinGrad(std::uint32_t seed, const glm::dvec3& p);
NoiseHessianSample perlinHess(std::uint32_t seed, const glm::dvec3& p);
// The same, from an already split point (used by the long-double precision tests).
NoiseHessianSample perlinHess(std::uint32_t seed, const LatticePoint& lp);

// 3-D simplex noise (radius^2 0.5 kernel, which is C2 and has no discontinuities).
double simplex(std::uint32_t seed, const glm::dvec3& p);
NoiseSample simplexGrad(std::uint32_t seed, const glm::dvec3& p);
NoiseHessianSample simplexHess(std::uint32_t seed, const glm::dvec3& p);

// Dispatch on basis.
NoiseSample noiseGrad(NoiseBasis b, std::uint32_t seed, const glm::dvec3& p);
NoiseHessianSample noiseHess(NoiseBasis b, std::uint32_t seed, const glm::dvec3& p);

}  // namespace regolith::terrain
