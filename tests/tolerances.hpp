#pragma once
// Named tolerances for the tests, each with where the number comes from. No bare literals in
// tests: add an entry here with its reason.
namespace regolith::tol {

// Projection round trips in double: docs/math.md section 1 measured 3.3e-16; allow a few ulps of
// accumulated error (atan/tan in the equi-angular path).
inline constexpr double kProjectionRoundTrip = 1e-14;

// Jacobians against central differences with step kJacobianStep: truncation error ~ h^2 |w'''|
// ~ 1e-12 plus rounding eps/h ~ 2e-10 (docs/math.md: 1.8e-10 observed for h = 1e-6).
inline constexpr double kJacobianStep = 1e-6;
inline constexpr double kJacobianFd = 1e-8;

// Analytic gradient vs double central difference: relative error (to the local gradient scale).
// Step h = 1e-6 (in x units, i.e. 6 m on Earth but 1e-6 of a lattice cell at k = 1): truncation
// ~ h^2 |f'''| / 6 and rounding ~ eps |f| / h ~ 2e-10 relative to a unit-sized value.
inline constexpr double kGradientFdRel = 1e-5;

// Hermite reproduction of a bicubic polynomial in double: rounding of a few dozen flops on O(1)
// data (docs/math.md section 6 measured 2.2e-14).
inline constexpr double kBicubicReproduction = 1e-12;

// Fitted log-log convergence slopes must be within +-0.3 of the theoretical order.
inline constexpr double kConvergenceSlope = 0.3;

// Noise at lattice coordinate 1e9 against a long-double exact-offset reference: 1e-5.
inline constexpr double kLatticePrecision = 1e-5;

// SIMD (float offsets, FMA) against the double scalar reference, in units of the noise range:
// One octave was measured at 2.2e-6 against the double reference; allow 8x for fBm sums and float gradients.
inline constexpr double kSimdVsScalar = 2e-5;
// Billow and ridged take |n| rounded at its crease, sqrt(n^2 + c^2) - c with c = 0.01 (layers:
// kCrestEps). Its slope n / sqrt(n^2 + c^2) changes by up to 1 / c per unit of n, so at a crease an
// octave's float value error (2.2e-6 of the noise range, above) reaches the gradient multiplied by
// up to 1 / c = 100: 2.2e-4 of the gradient scale. (Measured at most 1.7e-5 on AVX2/AVX3 and 3.4e-5
// on SSE4, whose kernels have no FMA.) Their values keep kSimdVsScalar.
inline constexpr double kSimdVsScalarCreasedGrad = 2.2e-6 / 0.01;

// Cube sphere and tiles (test_cube_sphere.cpp, test_tile_key.cpp).

// grad_S h from (h_U, h_V) against k P_T grad H, relative to |grad H|: docs/math.md section 4
// measured 5.7e-15; allow ~20x for the equi-angular tan/atan and the chain-rule dot products.
inline constexpr double kSphereGradientRel = 1e-13;

// |grad_S h . w| relative to |grad_S h|: docs/math.md section 4 measured 1.4e-16 (tangency is an
// identity of the closed form); a few ulps.
inline constexpr double kTangencyRel = 1e-15;

// Unit-vector results (|w| = 1, normal directions, angle-free comparisons of unit vectors):
// one sqrt and a handful of flops, a few ulps of 1.
inline constexpr double kUnitLength = 1e-15;

// Normal against tangents built from analytic x_U = r_U w + r w_U: n . x_U relative to |x_U|;
// docs/math.md section 5 measured 3.6e-15 rad; allow for the radius-sized cancellation in r_U w + r w_U.
inline constexpr double kNormalTangentRel = 1e-13;

// Same direction from both sides of a shared tile edge (CPU directions are formed in double):
// each side rounds U once (<= 1.1e-16) and w once more; 1e-12 leaves ~4 orders of margin while
// still catching any wrong sign, swap or offset (those give errors >= 2^-28 at level 28).
inline constexpr double kSharedEdgeDirection = 1e-12;

// Tile-local (s, t) <-> (U, V) round trip, in U units: U = U0 + s 2^(1-L) rounds once at
// ulp(|U| <= 2)/2 = 2.2e-16 and the inverse subtraction once more; 1e-15 covers both.
inline constexpr double kTileCoordRoundTripU = 1e-15;

// Neighbour maps composed with their inverse on edge points: two integer-coefficient affine maps
// on values in [0, 1], one rounding each (<= 1.1e-16 each).
inline constexpr double kTileMapRoundTrip = 1e-15;

// A face-crossing TileNeighbour map, probed at distance eps (tile units) outside the shared edge:
// the across-edge coordinate is right to second order, |error| <= C eps^2 with this C. Gnomonic:
// the neighbour's across coordinate is 1/(1 + delta) with delta = 2 eps / 2^L in U, so the error
// is 2 eps^2 / 2^L in tile units (worst, 2 eps^2, at level 0); equi-angular: exact (an angle
// about the shared edge). 2.5 = that 2 plus margin for the O(eps^3) term.
inline constexpr double kAcrossEdgeSecondOrder = 2.5;

}  // namespace regolith::tol
