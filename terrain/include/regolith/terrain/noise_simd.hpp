#pragma once
// SIMD batch noise (Google Highway, runtime dispatch to the best target the CPU supports).
// Same hash, gradient table, lattice split and octave schedule as the scalar reference
// (noise.hpp, fbm.hpp): the split into int64 cell + offset is done in double lanes, the offset
// arithmetic in float lanes. Results differ from the double scalar reference by float rounding
// only (tests/tolerances.hpp: kSimdVsScalar). Deterministic for a given target, whatever the
// thread count or batch split.
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "regolith/terrain/fbm.hpp"
#include "regolith/terrain/noise.hpp"

namespace regolith::terrain::simd {

struct Target {
  std::int64_t id;   // Highway target bit
  std::string name;  // e.g. "AVX3", "AVX2", "SSE4", "EMU128"/"SCALAR"
};

// Targets compiled in and supported by this CPU, best first.
std::vector<Target> supportedTargets();
// Restrict dispatch to one target (benchmarks, tests); id 0 restores the default.
void forceTarget(std::int64_t id);
// Name of the target the next call dispatches to.
std::string activeTargetName();

// One noise octave at lattice coordinates (px, py, pz) (double, any magnitude up to
// kMaxLatticeCoordinate). gx/gy/gz may all be null (value only); grad is d/dp.
void noiseBatch(NoiseBasis basis, std::uint32_t seed, const double* px, const double* py,
                const double* pz, std::size_t n, float* value, float* gx, float* gy, float* gz);

// fBm per fbm.hpp at points x (units of radius). gx/gy/gz may be null; grad is d/dx.
void fbmBatch(const FbmSpec& spec, const double* x, const double* y, const double* z,
              std::size_t n, float* value, float* gx, float* gy, float* gz);

// Eroded (slope-damped) fBm per layers.hpp (makeEroded) with erosion e, unit amplitude, at points
// x: the value and its gradient d/dx, through each octave's Hessian (docs/math.md section 10).
// value, gx, gy and gz are all required.
void erodedBatch(const FbmSpec& spec, double erosion, const double* x, const double* y,
                 const double* z, std::size_t n, float* value, float* gx, float* gy, float* gz);

// The creased kinds per layers.hpp (makeBillow, makeRidged) with unit amplitude, at points x: the
// value and its gradient d/dx (docs/math.md section 10). `crest` rounds |n| at its crease
// (sqrt(n^2 + crest^2) - crest). value, gx, gy and gz are all required.
void billowBatch(const FbmSpec& spec, double crest, const double* x, const double* y, const double* z,
                 std::size_t n, float* value, float* gx, float* gy, float* gz);
void ridgedBatch(const FbmSpec& spec, double crest, double offset, double ridgeGain, const double* x,
                 const double* y, const double* z, std::size_t n, float* value, float* gx, float* gy,
                 float* gz);

}  // namespace regolith::terrain::simd
