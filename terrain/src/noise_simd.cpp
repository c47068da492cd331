// SIMD batch noise (noise_simd.hpp): Google Highway 1.0.3, static + dynamic dispatch.
//
// This file includes itself once per compiled target through hwy/foreach_target.h, so its own
// name must resolve on the include path ("noise_simd.cpp", terrain/src is a PRIVATE include
// directory of regolith_terrain). Everything between HWY_BEFORE_NAMESPACE and
// HWY_AFTER_NAMESPACE is compiled once per target; the HWY_ONCE part (public API) once.
//
// Per lane the function is exactly the scalar reference's (noise.cpp):
//  * lattice split in double lanes: C = floor(p) (an exact integer held in a double), the offset
//    F = p - C (exact, Sterbenz) demoted to float; for simplex the skewed split of simplexSplit()
//    with the same double operations;
//  * the int64 cell enters the hash as its low and high 32-bit words exactly as latticeHash();
//    the +1 corner is lo + 1 (wrapping) with the carry into the high word;
//  * gradient = table[hash >> 28] (TableLookupLanes over the 16-entry tables);
//  * everything after the split in float (quintic fade, trilinear blend / simplex kernels).
// Lanes never interact, and the tail goes through the same single copy of the loop body (on a
// padded stack buffer), so a point's result does not depend on n, on how a batch is split, or on
// the thread count (for a given target; different targets may differ by FMA rounding).
// Differences from the double reference: float rounding of the offset and of the kernel (about
// 1e-6 of the value range, tests/unit/test_noise_simd.cpp), and, where the compiler contracts the
// double (k x) + o or p + s into an FMA, an ulp of p (2e-6 cells at kMaxLatticeCoordinate; for
// simplex this can pick the neighbouring skewed cell within an ulp of a cell boundary, where the
// noise is continuous).
#include "regolith/terrain/noise_simd.hpp"

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>
#include <vector>

#include "regolith/terrain/fbm.hpp"
#include "regolith/terrain/noise.hpp"

#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "noise_simd.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

#ifndef REGOLITH_NOISE_SIMD_SHARED_ONCE
#define REGOLITH_NOISE_SIMD_SHARED_ONCE
namespace regolith::terrain::simd::detail {
// One fBm octave, precomputed in double exactly as fbmScalar() steps k and w.
struct OctaveParams {
  double k;            // lattice units per unit x
  double o[3];         // octaveOffset
  std::uint32_t seed;  // octaveSeed
  float w;             // gain^i
  float wk;            // gain^i * k (chain rule: d/dx = k d/dp)
  float kf;            // k in float (the eroded layer's Hessian sum)
};
}  // namespace regolith::terrain::simd::detail
#endif

HWY_BEFORE_NAMESPACE();
namespace regolith::terrain::simd {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

using DF = hn::ScalableTag<float>;       // one chunk of points
using DU = hn::RebindToUnsigned<DF>;     // hash lanes
using DI = hn::RebindToSigned<DF>;       // table indices
using DD = hn::Repartition<double, DF>;  // a part (half) of a chunk, in double
using VF = hn::Vec<DF>;
using VU = hn::Vec<DU>;
using VD = hn::Vec<DD>;
using MF = hn::Mask<DF>;

constexpr std::size_t kN = hn::MaxLanes(DF());       // points per chunk (x86: compile-time)
constexpr std::size_t kDLanes = hn::MaxLanes(DD());  // doubles per vector
constexpr std::size_t kParts = kN / kDLanes;         // double vectors per chunk: 2 (1 on SCALAR)
static_assert(kParts * kDLanes == kN && (kParts == 1 || kParts == 2), "unexpected lane counts");
// Sub-tables of kN entries covering the 16 gradients (1 where a vector holds all 16).
constexpr std::size_t kSub = kN >= 16 ? 1 : 16 / kN;
constexpr int Log2(std::size_t v) {
  return v <= 1 ? 0 : 1 + Log2(v / 2);
}
constexpr int kSubShift = Log2(kN);

// One axis of a chunk in double: lanes [0, kDLanes) in a, the rest in b (on SCALAR, kParts == 1,
// b is a copy of a and its results are ignored). Named members rather than arrays keep
// everything in registers.
struct DP {
  VD a, b;
};

// Demotes one axis of a chunk (double) to one vector of T (float or int32), lane order kept.
template <class DTo>
HWY_INLINE hn::Vec<DTo> DemoteJoin(const DP& v) {
  const DTo dto;
#if HWY_TARGET == HWY_SCALAR
  return hn::DemoteTo(dto, v.a);  // kParts == 1 (there is no Combine on SCALAR)
#else
  const hn::Rebind<hn::TFromD<DTo>, DD> dh;
  return hn::Combine(dto, hn::DemoteTo(dh, v.b), hn::DemoteTo(dh, v.a));
#endif
}

HWY_INLINE DP LoadDP(const double* p) {
  const DD dd;
  return {hn::LoadU(dd, p), hn::LoadU(dd, p + (kParts - 1) * kDLanes)};
}

// ------------------------------------------------------------------ gradient table
struct GradLut {
  VF x[kSub], y[kSub], z[kSub];
};

HWY_INLINE GradLut LoadGradLut() {
  const DF df;
  constexpr std::size_t kLen = kSub * kN;  // >= 16
  HWY_ALIGN float bx[kLen], by[kLen], bz[kLen];
  for (std::size_t i = 0; i < kLen; ++i) {
    bx[i] = kGradX[i % 16];
    by[i] = kGradY[i % 16];
    bz[i] = kGradZ[i % 16];
  }
  GradLut lut;
  for (std::size_t t = 0; t < kSub; ++t) {
    lut.x[t] = hn::Load(df, bx + t * kN);
    lut.y[t] = hn::Load(df, by + t * kN);
    lut.z[t] = hn::Load(df, bz + t * kN);
  }
  return lut;
}

struct G3 {
  VF x, y, z;
};

// Gradient for hash h: table[h >> 28].
HWY_INLINE G3 LookupGrad(const GradLut& lut, VU h) {
  const DF df;
  const DU du;
  const DI di;
  const VU idx = hn::ShiftRight<28>(h);
  if constexpr (kN == 1) {
    (void)lut;
    const std::uint32_t i = hn::GetLane(idx);
    return {hn::Set(df, kGradX[i]), hn::Set(df, kGradY[i]), hn::Set(df, kGradZ[i])};
  } else if constexpr (kSub == 1) {
    const auto ind = hn::IndicesFromVec(df, hn::BitCast(di, idx));
    return {hn::TableLookupLanes(lut.x[0], ind), hn::TableLookupLanes(lut.y[0], ind),
            hn::TableLookupLanes(lut.z[0], ind)};
  } else {
    const auto ind =
        hn::IndicesFromVec(df, hn::BitCast(di, hn::And(idx, hn::Set(du, std::uint32_t{kN - 1}))));
    G3 g{hn::TableLookupLanes(lut.x[0], ind), hn::TableLookupLanes(lut.y[0], ind),
         hn::TableLookupLanes(lut.z[0], ind)};
    if constexpr (kSub == 2) {
      // Upper half of the table: index bit 3, which is the sign bit of h.
      const MF m = hn::RebindMask(df, hn::Lt(hn::BitCast(di, h), hn::Zero(di)));
      g.x = hn::IfThenElse(m, hn::TableLookupLanes(lut.x[1], ind), g.x);
      g.y = hn::IfThenElse(m, hn::TableLookupLanes(lut.y[1], ind), g.y);
      g.z = hn::IfThenElse(m, hn::TableLookupLanes(lut.z[1], ind), g.z);
      return g;
    }
    const VU sel = hn::ShiftRight<kSubShift>(idx);
    for (std::size_t t = 1; t < kSub; ++t) {
      const MF m = hn::RebindMask(df, hn::Eq(sel, hn::Set(du, static_cast<std::uint32_t>(t))));
      g.x = hn::IfThenElse(m, hn::TableLookupLanes(lut.x[t], ind), g.x);
      g.y = hn::IfThenElse(m, hn::TableLookupLanes(lut.y[t], ind), g.y);
      g.z = hn::IfThenElse(m, hn::TableLookupLanes(lut.z[t], ind), g.z);
    }
    return g;
  }
}

// ------------------------------------------------------------------ lattice split
// Low / high 32-bit words of the integer-valued doubles c (one axis of a chunk). (Results are
// returned through references: GCC 12 moved some vectors of returned nested aggregates through
// general-purpose registers, which halved the AVX2 speed.)
HWY_INLINE void CellWords(const DP& c, VU& lo, VU& hi) {
  const DU du;
#if HWY_TARGET == HWY_AVX3 || HWY_TARGET == HWY_AVX3_DL
  // c is integral and |c| < 2^53: the int64 conversion is exact whatever the rounding mode.
  const hn::Vec512<std::int64_t> i0{_mm512_cvtpd_epi64(c.a.raw)};
  const hn::Vec512<std::int64_t> i1{_mm512_cvtpd_epi64(c.b.raw)};
  lo = hn::ConcatEven(du, hn::BitCast(du, i1), hn::BitCast(du, i0));
  hi = hn::ConcatOdd(du, hn::BitCast(du, i1), hn::BitCast(du, i0));
#elif HWY_TARGET == HWY_SCALAR
  // hi = floor(c 2^-32) and lo = c - hi 2^32 in [0, 2^32) are exact in double; lo - 2^31 fits
  // int32, and adding 2^31 back is an XOR of the top bit.
  const DD dd;
  const VD k2m32 = hn::Set(dd, 0x1p-32), k2p32 = hn::Set(dd, 0x1p32), k2p31 = hn::Set(dd, 0x1p31);
  const DP h{hn::Floor(hn::Mul(c.a, k2m32)), hn::Floor(hn::Mul(c.b, k2m32))};
  const DP l{hn::Sub(hn::NegMulAdd(h.a, k2p32, c.a), k2p31),
             hn::Sub(hn::NegMulAdd(h.b, k2p32, c.b), k2p31)};
  lo = hn::Xor(hn::BitCast(du, DemoteJoin<DI>(l)), hn::Set(du, 0x80000000u));
  hi = hn::BitCast(du, DemoteJoin<DI>(h));
#else
  // Magic-number conversion: for an integral |c| < 2^51, c + (2^52 + 2^51) is exact and its bit
  // pattern holds 2^51 + c in the mantissa field: the low word is lo(c), the high word is
  // 0x43300000 (sign, exponent 0x433) + 2^19 (the 2^51 bit) + hi(c), wrapping as int32.
  const DD dd;
  const VD magic = hn::Set(dd, 0x1.8p52);
  const VU wa = hn::BitCast(du, hn::Add(c.a, magic)), wb = hn::BitCast(du, hn::Add(c.b, magic));
  lo = hn::ConcatEven(du, wb, wa);
  hi = hn::Sub(hn::ConcatOdd(du, wb, wa), hn::Set(du, 0x43380000u));
#endif
}

// Cubic-lattice split of one axis: offset F = p - floor(p) (float) and the cell's words.
HWY_INLINE void SplitAxis(const DP& p, VF& f, VU& lo, VU& hi) {
#if HWY_TARGET == HWY_AVX3 || HWY_TARGET == HWY_AVX3_DL
  // F = p - floor(p) in one VREDUCEPD (round-down mode: exact for p >= 0; for -1/2 < p < 0 the
  // double result is rounded down instead of to nearest, which the float demotion hides except
  // within 1e-16 of a float rounding boundary); the cell as int64 by a round-down conversion.
  const DU du;
  const __m256 fa = _mm512_cvtpd_ps(_mm512_reduce_pd(p.a.raw, _MM_FROUND_TO_NEG_INF));
  const __m256 fb = _mm512_cvtpd_ps(_mm512_reduce_pd(p.b.raw, _MM_FROUND_TO_NEG_INF));
  const hn::Vec512<std::int64_t> i0{
      _mm512_cvt_roundpd_epi64(p.a.raw, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC)};
  const hn::Vec512<std::int64_t> i1{
      _mm512_cvt_roundpd_epi64(p.b.raw, _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC)};
  f = VF{_mm512_insertf32x8(_mm512_castps256_ps512(fa), fb, 1)};
  lo = hn::ConcatEven(du, hn::BitCast(du, i1), hn::BitCast(du, i0));
  hi = hn::ConcatOdd(du, hn::BitCast(du, i1), hn::BitCast(du, i0));
#else
  const DP c{hn::Floor(p.a), hn::Floor(p.b)};
  f = DemoteJoin<DF>(DP{hn::Sub(p.a, c.a), hn::Sub(p.b, c.b)});
  CellWords(c, lo, hi);
#endif
}

// Hash terms of one axis for the cell (t0) and the cell + 1 (t1):
// t = lo * prime ^ hi * hiMul; (lo + 1) * prime = lo * prime + prime, and the carry into the high
// word (lo == 2^32 - 1) adds hiMul to hi * hiMul.
struct AxisTerms {
  VU t0, t1;
};
HWY_INLINE AxisTerms AxisHash(VU lo, VU hi, std::uint32_t prime, std::uint32_t hiMul) {
  const DU du;
  const VU vp = hn::Set(du, prime), vh = hn::Set(du, hiMul);
  const VU pl = hn::Mul(lo, vp), ph = hn::Mul(hi, vh);
  const auto carry = hn::Eq(lo, hn::Set(du, 0xFFFFFFFFu));
  return {hn::Xor(pl, ph), hn::Xor(hn::Add(pl, vp), hn::IfThenElse(carry, hn::Add(ph, vh), ph))};
}

HWY_INLINE VF Dot(const G3& g, VF x, VF y, VF z) {
  return hn::MulAdd(g.z, z, hn::MulAdd(g.y, y, hn::Mul(g.x, x)));
}

// Quintic fade u = f^3 (f (6 f - 15) + 10).
HWY_INLINE VF Fade(VF f) {
  const DF df;
  const VF t =
      hn::MulAdd(f, hn::MulAdd(f, hn::Set(df, 6.0f), hn::Set(df, -15.0f)), hn::Set(df, 10.0f));
  return hn::Mul(hn::Mul(hn::Mul(f, f), f), t);
}
// Its derivative 30 f^2 (f - 1)^2, given fm1 = f - 1.
HWY_INLINE VF Fade1(VF f, VF fm1) {
  const DF df;
  return hn::Mul(hn::Mul(hn::Mul(f, f), hn::Set(df, 30.0f)), hn::Mul(fm1, fm1));
}

struct Out {
  VF v, gx, gy, gz;
};

// ------------------------------------------------------------------ Perlin
// The lattice split of a chunk (double work), kept apart from the float kernel so that the batch
// loop can overlap the split of chunk i + 1 with the kernel of chunk i.
struct Split {
  VF fx, fy, fz;                    // Perlin: offsets in the cell; simplex: d0
  VU lox, hix, loy, hiy, loz, hiz;  // cell words per axis
};

HWY_INLINE Split PerlinSplit(const DP& px, const DP& py, const DP& pz) {
  Split sp;
  SplitAxis(px, sp.fx, sp.lox, sp.hix);
  SplitAxis(py, sp.fy, sp.loy, sp.hiy);
  SplitAxis(pz, sp.fz, sp.loz, sp.hiz);
  return sp;
}

// The gradients at the eight corners of a chunk's cells, g_{xyz} for the corner (x, y, z).
struct Corners {
  G3 g000, g100, g010, g110, g001, g101, g011, g111;
};
HWY_INLINE Corners PerlinCorners(const GradLut& lut, VU seed, const Split& sp) {
  const DU du;
  const AxisTerms hx = AxisHash(sp.lox, sp.hix, hashc::kPrimeX, hashc::kHiX);
  const AxisTerms hy = AxisHash(sp.loy, sp.hiy, hashc::kPrimeY, hashc::kHiY);
  const AxisTerms hz = AxisHash(sp.loz, sp.hiz, hashc::kPrimeZ, hashc::kHiZ);
  const VU s0 = hn::Xor(seed, hx.t0), s1 = hn::Xor(seed, hx.t1);
  const VU a00 = hn::Xor(s0, hy.t0), a10 = hn::Xor(s1, hy.t0), a01 = hn::Xor(s0, hy.t1),
           a11 = hn::Xor(s1, hy.t1);
  const VU mix = hn::Set(du, hashc::kMix);
  return {LookupGrad(lut, hn::Mul(hn::Xor(a00, hz.t0), mix)),
          LookupGrad(lut, hn::Mul(hn::Xor(a10, hz.t0), mix)),
          LookupGrad(lut, hn::Mul(hn::Xor(a01, hz.t0), mix)),
          LookupGrad(lut, hn::Mul(hn::Xor(a11, hz.t0), mix)),
          LookupGrad(lut, hn::Mul(hn::Xor(a00, hz.t1), mix)),
          LookupGrad(lut, hn::Mul(hn::Xor(a10, hz.t1), mix)),
          LookupGrad(lut, hn::Mul(hn::Xor(a01, hz.t1), mix)),
          LookupGrad(lut, hn::Mul(hn::Xor(a11, hz.t1), mix))};
}

template <bool kGrad>
HWY_INLINE Out PerlinKernel(const GradLut& lut, VU seed, const Split& sp) {
  const DF df;
  const Corners c = PerlinCorners(lut, seed, sp);
  const G3 &g000 = c.g000, &g100 = c.g100, &g010 = c.g010, &g110 = c.g110, &g001 = c.g001,
           &g101 = c.g101, &g011 = c.g011, &g111 = c.g111;

  const VF one = hn::Set(df, 1.0f);
  const VF x0 = sp.fx, y0 = sp.fy, z0 = sp.fz;
  const VF x1 = hn::Sub(x0, one), y1 = hn::Sub(y0, one), z1 = hn::Sub(z0, one);
  const VF v000 = Dot(g000, x0, y0, z0), v100 = Dot(g100, x1, y0, z0);
  const VF v010 = Dot(g010, x0, y1, z0), v110 = Dot(g110, x1, y1, z0);
  const VF v001 = Dot(g001, x0, y0, z1), v101 = Dot(g101, x1, y0, z1);
  const VF v011 = Dot(g011, x0, y1, z1), v111 = Dot(g111, x1, y1, z1);
  const VF ux = Fade(x0), uy = Fade(y0), uz = Fade(z0);

  // Trilinear blend x, then y, then z: a = v0 + u (v1 - v0).
  const VF d00 = hn::Sub(v100, v000), d10 = hn::Sub(v110, v010), d01 = hn::Sub(v101, v001),
           d11 = hn::Sub(v111, v011);
  const VF a00v = hn::MulAdd(ux, d00, v000), a10v = hn::MulAdd(ux, d10, v010),
           a01v = hn::MulAdd(ux, d01, v001), a11v = hn::MulAdd(ux, d11, v011);
  const VF e0 = hn::Sub(a10v, a00v), e1 = hn::Sub(a11v, a01v);
  const VF b0 = hn::MulAdd(uy, e0, a00v), b1 = hn::MulAdd(uy, e1, a01v);
  const VF dz = hn::Sub(b1, b0);
  Out out;
  out.v = hn::MulAdd(uz, dz, b0);
  if constexpr (kGrad) {
    // grad of each blend: lerp of the gradients plus du (v1 - v0) along the blended axis;
    // the corner values' own gradients are the corner gradient vectors.
    const VF dux = Fade1(x0, x1), duy = Fade1(y0, y1), duz = Fade1(z0, z1);
    auto lerpG = [](VF u, VF g0, VF g1) { return hn::MulAdd(u, hn::Sub(g1, g0), g0); };
    // x stage (4 edges)
    const VF ax00 = hn::MulAdd(dux, d00, lerpG(ux, g000.x, g100.x));
    const VF ay00 = lerpG(ux, g000.y, g100.y), az00 = lerpG(ux, g000.z, g100.z);
    const VF ax10 = hn::MulAdd(dux, d10, lerpG(ux, g010.x, g110.x));
    const VF ay10 = lerpG(ux, g010.y, g110.y), az10 = lerpG(ux, g010.z, g110.z);
    const VF ax01 = hn::MulAdd(dux, d01, lerpG(ux, g001.x, g101.x));
    const VF ay01 = lerpG(ux, g001.y, g101.y), az01 = lerpG(ux, g001.z, g101.z);
    const VF ax11 = hn::MulAdd(dux, d11, lerpG(ux, g011.x, g111.x));
    const VF ay11 = lerpG(ux, g011.y, g111.y), az11 = lerpG(ux, g011.z, g111.z);
    // y stage (2 faces)
    const VF bx0 = lerpG(uy, ax00, ax10), bz0 = lerpG(uy, az00, az10);
    const VF by0 = hn::MulAdd(duy, e0, lerpG(uy, ay00, ay10));
    const VF bx1 = lerpG(uy, ax01, ax11), bz1 = lerpG(uy, az01, az11);
    const VF by1 = hn::MulAdd(duy, e1, lerpG(uy, ay01, ay11));
    // z stage
    out.gx = lerpG(uz, bx0, bx1);
    out.gy = lerpG(uz, by0, by1);
    out.gz = hn::MulAdd(duz, dz, lerpG(uz, bz0, bz1));
  }
  return out;
}

// ------------------------------------------------------------------ simplex
struct SimplexPart {
  VD cx, cy, cz;     // skewed cell, integral
  VD d0x, d0y, d0z;  // offset of the point from the cell's unskewed origin
};

// noise.cpp simplexSplit() with the same double operations: s = (x + y + z) / 3,
// I = floor(p + s), sum(I) = 6 q + r (0 <= r < 6), d0 = (p - (I - q)) + r / 6.
// q only enters d0 (the hash uses I), so the usual off-by-one fix of q is not needed:
// q0 = floor(sum (1/6)) is q or q - 1 (the rounded 1/6 is slightly low; |sum| < 2^50), and with
// r0 = sum - 6 q0 in {r, 6}, (p - (I - q0)) + r0 / 6 is bit for bit the reference's d0 (for r0 = 6
// both are the exact p - (I - q0) + 1).
HWY_INLINE SimplexPart SimplexSplitPart(VD px, VD py, VD pz) {
  const DD dd;
  SimplexPart h;
  const VD s = hn::Mul(hn::Add(hn::Add(px, py), pz), hn::Set(dd, 1.0 / 3.0));
  h.cx = hn::Floor(hn::Add(px, s));
  h.cy = hn::Floor(hn::Add(py, s));
  h.cz = hn::Floor(hn::Add(pz, s));
  const VD sum = hn::Add(hn::Add(h.cx, h.cy), h.cz);  // exact: |sum| < 2^53
  const VD q = hn::Floor(hn::Mul(sum, hn::Set(dd, 1.0 / 6.0)));
  const VD r = hn::NegMulAdd(q, hn::Set(dd, 6.0), sum);  // exact, in {0, ..., 6}
  // r / 6 exactly as the reference's double(r) / 6.0: r (1/6) is identical for r = 0..4 and 6,
  // one ulp low for r = 5.
  const VD r6 = hn::IfThenElse(hn::Eq(r, hn::Set(dd, 5.0)), hn::Set(dd, 5.0 / 6.0),
                               hn::Mul(r, hn::Set(dd, 1.0 / 6.0)));
  h.d0x = hn::Add(hn::Sub(px, hn::Sub(h.cx, q)), r6);
  h.d0y = hn::Add(hn::Sub(py, hn::Sub(h.cy, q)), r6);
  h.d0z = hn::Add(hn::Sub(pz, hn::Sub(h.cz, q)), r6);
  return h;
}

// One simplex corner: t = max(R^2 - |d|^2, 0); n += t^4 (g . d); grad += t^4 g - 8 t^3 (g . d) d.
template <bool kGrad>
HWY_INLINE void SimplexCorner(const GradLut& lut, VU h, VF dx, VF dy, VF dz, Out& o) {
  const DF df;
  const VF d2 = hn::MulAdd(dz, dz, hn::MulAdd(dy, dy, hn::Mul(dx, dx)));
  const VF t = hn::Max(hn::Sub(hn::Set(df, static_cast<float>(kSimplexR2)), d2), hn::Zero(df));
  const G3 g = LookupGrad(lut, h);
  const VF gd = Dot(g, dx, dy, dz);
  const VF t2 = hn::Mul(t, t);
  const VF t4 = hn::Mul(t2, t2);
  o.v = hn::MulAdd(t4, gd, o.v);
  if constexpr (kGrad) {
    const VF c = hn::Mul(hn::Mul(t2, t), hn::Mul(gd, hn::Set(df, -8.0f)));
    o.gx = hn::MulAdd(t4, g.x, hn::MulAdd(c, dx, o.gx));
    o.gy = hn::MulAdd(t4, g.y, hn::MulAdd(c, dy, o.gy));
    o.gz = hn::MulAdd(t4, g.z, hn::MulAdd(c, dz, o.gz));
  }
}

HWY_INLINE Split SimplexSplit(const DP& px, const DP& py, const DP& pz) {
  const SimplexPart sa = SimplexSplitPart(px.a, py.a, pz.a);
  const SimplexPart sb = SimplexSplitPart(px.b, py.b, pz.b);
  Split sp;
  sp.fx = DemoteJoin<DF>(DP{sa.d0x, sb.d0x});
  sp.fy = DemoteJoin<DF>(DP{sa.d0y, sb.d0y});
  sp.fz = DemoteJoin<DF>(DP{sa.d0z, sb.d0z});
  CellWords(DP{sa.cx, sb.cx}, sp.lox, sp.hix);
  CellWords(DP{sa.cy, sb.cy}, sp.loy, sp.hiy);
  CellWords(DP{sa.cz, sb.cz}, sp.loz, sp.hiz);
  return sp;
}

// The four corners of a chunk's simplices (noise.cpp simplexImpl, the same order and
// tie-breaking): calls corner(hash, d) for each, d the point's offset from the corner.
template <class CornerFn>
HWY_INLINE void SimplexCorners(VU seed, const Split& sp, CornerFn&& corner) {
  const DF df;
  const DU du;
  const VF d0x = sp.fx, d0y = sp.fy, d0z = sp.fz;
  const AxisTerms hx = AxisHash(sp.lox, sp.hix, hashc::kPrimeX, hashc::kHiX);
  const AxisTerms hy = AxisHash(sp.loy, sp.hiy, hashc::kPrimeY, hashc::kHiY);
  const AxisTerms hz = AxisHash(sp.loz, sp.hiz, hashc::kPrimeZ, hashc::kHiZ);
  const VU tx0 = hx.t0, tx1 = hx.t1, ty0 = hy.t0, ty1 = hy.t1, tz0 = hz.t0, tz1 = hz.t1;

  // Corner order: i1 / i2 per axis.
  const MF xy = hn::Ge(d0x, d0y), yz = hn::Ge(d0y, d0z), xz = hn::Ge(d0x, d0z);
  const MF i1x = hn::And(xy, xz), i1y = hn::AndNot(xy, yz), i1z = hn::Not(hn::Or(xz, yz));
  const MF i2x = hn::Or(xy, xz), i2y = hn::Or(hn::Not(xy), yz), i2z = hn::Not(hn::And(xz, yz));

  const VU mix = hn::Set(du, hashc::kMix);
  auto sel = [](MF m, VU t1, VU t0) { return hn::IfThenElse(hn::RebindMask(DU(), m), t1, t0); };
  const VU h0c = hn::Mul(hn::Xor(hn::Xor(seed, tx0), hn::Xor(ty0, tz0)), mix);
  const VU h1c = hn::Mul(
      hn::Xor(hn::Xor(seed, sel(i1x, tx1, tx0)), hn::Xor(sel(i1y, ty1, ty0), sel(i1z, tz1, tz0))),
      mix);
  const VU h2c = hn::Mul(
      hn::Xor(hn::Xor(seed, sel(i2x, tx1, tx0)), hn::Xor(sel(i2y, ty1, ty0), sel(i2z, tz1, tz0))),
      mix);
  const VU h3c = hn::Mul(hn::Xor(hn::Xor(seed, tx1), hn::Xor(ty1, tz1)), mix);

  const VF one = hn::Set(df, 1.0f);
  const VF g3 = hn::Set(df, static_cast<float>(1.0 / 6.0));
  const VF g3x2 = hn::Set(df, static_cast<float>(2.0 / 6.0));
  const VF g3x3 = hn::Set(df, 0.5f);
  corner(h0c, d0x, d0y, d0z);
  corner(h1c, hn::Add(hn::Sub(d0x, hn::IfThenElseZero(i1x, one)), g3),
         hn::Add(hn::Sub(d0y, hn::IfThenElseZero(i1y, one)), g3),
         hn::Add(hn::Sub(d0z, hn::IfThenElseZero(i1z, one)), g3));
  corner(h2c, hn::Add(hn::Sub(d0x, hn::IfThenElseZero(i2x, one)), g3x2),
         hn::Add(hn::Sub(d0y, hn::IfThenElseZero(i2y, one)), g3x2),
         hn::Add(hn::Sub(d0z, hn::IfThenElseZero(i2z, one)), g3x2));
  corner(h3c, hn::Add(hn::Sub(d0x, one), g3x3), hn::Add(hn::Sub(d0y, one), g3x3),
         hn::Add(hn::Sub(d0z, one), g3x3));
}

template <bool kGrad>
HWY_INLINE Out SimplexKernel(const GradLut& lut, VU seed, const Split& sp) {
  const DF df;
  Out o;
  o.v = hn::Zero(df);
  if constexpr (kGrad) o.gx = o.gy = o.gz = hn::Zero(df);
  SimplexCorners(seed, sp, [&](VU h, VF dx, VF dy, VF dz) { SimplexCorner<kGrad>(lut, h, dx, dy, dz, o); });
  const VF scale = hn::Set(df, static_cast<float>(kSimplexScale));
  o.v = hn::Mul(o.v, scale);
  if constexpr (kGrad) {
    o.gx = hn::Mul(o.gx, scale);
    o.gy = hn::Mul(o.gy, scale);
    o.gz = hn::Mul(o.gz, scale);
  }
  return o;
}

template <NoiseBasis kBasis>
HWY_INLINE Split NoiseSplit(const DP& px, const DP& py, const DP& pz) {
  if constexpr (kBasis == NoiseBasis::Perlin) {
    return PerlinSplit(px, py, pz);
  } else {
    return SimplexSplit(px, py, pz);
  }
}

template <NoiseBasis kBasis, bool kGrad>
HWY_INLINE Out NoiseKernelF(const GradLut& lut, VU seed, const Split& sp) {
  if constexpr (kBasis == NoiseBasis::Perlin) {
    return PerlinKernel<kGrad>(lut, seed, sp);
  } else {
    return SimplexKernel<kGrad>(lut, seed, sp);
  }
}

// ------------------------------------------------------------------ Hessians (eroded fBm)
// Value, gradient and the six Hessian terms of one octave with respect to the lattice point, the
// float twins of perlinHess() and simplexHess() in noise.cpp (docs/math.md section 10).
struct OutH {
  VF v, gx, gy, gz;
  VF hxx, hyy, hzz, hxy, hxz, hyz;
};

// The quintic fade's second derivative 60 f (f - 1) (2 f - 1), given fm1 = f - 1.
HWY_INLINE VF Fade2(VF f, VF fm1) {
  const DF df;
  return hn::Mul(hn::Mul(hn::Mul(f, hn::Set(df, 60.0f)), fm1),
                 hn::MulSub(f, hn::Set(df, 2.0f), hn::Set(df, 1.0f)));
}

// Perlin noise is three nested lerps a = a0 + u(f) (a1 - a0) along x, then y, then z. For each lerp
// along axis j, with d = a1 - a0:  grad a = lerp(grad a0, grad a1) + u' d e_j  and
// Hess a = lerp(Hess a0, Hess a1) + u' (e_j dg^T + dg e_j^T) + u'' d e_j e_j^T, dg = grad d.
// The corner values g . (f - c) have zero Hessians, so an x edge has only its x row, a y face
// no z-z term; the stages below keep only the terms that can be non-zero.
struct EdgeX {
  VF v, gx, gy, gz, hxx, hxy, hxz;
};
struct FaceY {
  VF v, gx, gy, gz, hxx, hyy, hxy, hxz, hyz;
};

HWY_INLINE EdgeX LerpX(VF vA, VF vB, const G3& gA, const G3& gB, VF u, VF du, VF ddu) {
  const VF d = hn::Sub(vB, vA);
  const VF dgx = hn::Sub(gB.x, gA.x), dgy = hn::Sub(gB.y, gA.y), dgz = hn::Sub(gB.z, gA.z);
  const VF du2 = hn::Add(du, du);
  EdgeX e;
  e.v = hn::MulAdd(u, d, vA);
  e.gx = hn::MulAdd(du, d, hn::MulAdd(u, dgx, gA.x));
  e.gy = hn::MulAdd(u, dgy, gA.y);
  e.gz = hn::MulAdd(u, dgz, gA.z);
  e.hxx = hn::MulAdd(ddu, d, hn::Mul(du2, dgx));
  e.hxy = hn::Mul(du, dgy);
  e.hxz = hn::Mul(du, dgz);
  return e;
}

HWY_INLINE FaceY LerpY(const EdgeX& a, const EdgeX& b, VF u, VF du, VF ddu) {
  auto lerp = [u](VF p, VF q) { return hn::MulAdd(u, hn::Sub(q, p), p); };
  const VF d = hn::Sub(b.v, a.v);
  const VF dgx = hn::Sub(b.gx, a.gx), dgy = hn::Sub(b.gy, a.gy), dgz = hn::Sub(b.gz, a.gz);
  FaceY f;
  f.v = hn::MulAdd(u, d, a.v);
  f.gx = hn::MulAdd(u, dgx, a.gx);
  f.gy = hn::MulAdd(du, d, hn::MulAdd(u, dgy, a.gy));
  f.gz = hn::MulAdd(u, dgz, a.gz);
  f.hxx = lerp(a.hxx, b.hxx);
  f.hxz = lerp(a.hxz, b.hxz);
  f.hxy = hn::MulAdd(du, dgx, lerp(a.hxy, b.hxy));
  f.hyy = hn::MulAdd(ddu, d, hn::Mul(hn::Add(du, du), dgy));
  f.hyz = hn::Mul(du, dgz);
  return f;
}

HWY_INLINE OutH LerpZ(const FaceY& a, const FaceY& b, VF u, VF du, VF ddu) {
  auto lerp = [u](VF p, VF q) { return hn::MulAdd(u, hn::Sub(q, p), p); };
  const VF d = hn::Sub(b.v, a.v);
  const VF dgx = hn::Sub(b.gx, a.gx), dgy = hn::Sub(b.gy, a.gy), dgz = hn::Sub(b.gz, a.gz);
  OutH o;
  o.v = hn::MulAdd(u, d, a.v);
  o.gx = hn::MulAdd(u, dgx, a.gx);
  o.gy = hn::MulAdd(u, dgy, a.gy);
  o.gz = hn::MulAdd(du, d, hn::MulAdd(u, dgz, a.gz));
  o.hxx = lerp(a.hxx, b.hxx);
  o.hyy = lerp(a.hyy, b.hyy);
  o.hxy = lerp(a.hxy, b.hxy);
  o.hxz = hn::MulAdd(du, dgx, lerp(a.hxz, b.hxz));
  o.hyz = hn::MulAdd(du, dgy, lerp(a.hyz, b.hyz));
  o.hzz = hn::MulAdd(ddu, d, hn::Mul(hn::Add(du, du), dgz));
  return o;
}

HWY_INLINE OutH PerlinHessKernel(const GradLut& lut, VU seed, const Split& sp) {
  const DF df;
  const Corners c = PerlinCorners(lut, seed, sp);
  const G3 &g000 = c.g000, &g100 = c.g100, &g010 = c.g010, &g110 = c.g110, &g001 = c.g001,
           &g101 = c.g101, &g011 = c.g011, &g111 = c.g111;
  const VF one = hn::Set(df, 1.0f);
  const VF x0 = sp.fx, y0 = sp.fy, z0 = sp.fz;
  const VF x1 = hn::Sub(x0, one), y1 = hn::Sub(y0, one), z1 = hn::Sub(z0, one);
  const VF ux = Fade(x0), uy = Fade(y0), uz = Fade(z0);
  const VF dux = Fade1(x0, x1), duy = Fade1(y0, y1), duz = Fade1(z0, z1);
  const VF ddux = Fade2(x0, x1), dduy = Fade2(y0, y1), dduz = Fade2(z0, z1);
  const EdgeX e00 = LerpX(Dot(g000, x0, y0, z0), Dot(g100, x1, y0, z0), g000, g100, ux, dux, ddux);
  const EdgeX e10 = LerpX(Dot(g010, x0, y1, z0), Dot(g110, x1, y1, z0), g010, g110, ux, dux, ddux);
  const EdgeX e01 = LerpX(Dot(g001, x0, y0, z1), Dot(g101, x1, y0, z1), g001, g101, ux, dux, ddux);
  const EdgeX e11 = LerpX(Dot(g011, x0, y1, z1), Dot(g111, x1, y1, z1), g011, g111, ux, dux, ddux);
  const FaceY f0 = LerpY(e00, e10, uy, duy, dduy);
  const FaceY f1 = LerpY(e01, e11, uy, duy, dduy);
  return LerpZ(f0, f1, uz, duz, dduz);
}

// One simplex corner with its Hessian: with t = R^2 - |d|^2 > 0 and s = g . d, the term t^4 s has
// gradient t^4 g - 8 t^3 s d and Hessian 48 t^2 s d d^T - 8 t^3 (s I + d g^T + g d^T).
HWY_INLINE void SimplexCornerH(const GradLut& lut, VU h, VF dx, VF dy, VF dz, OutH& o) {
  const DF df;
  const VF d2 = hn::MulAdd(dz, dz, hn::MulAdd(dy, dy, hn::Mul(dx, dx)));
  const VF t = hn::Max(hn::Sub(hn::Set(df, static_cast<float>(kSimplexR2)), d2), hn::Zero(df));
  const G3 g = LookupGrad(lut, h);
  const VF gd = Dot(g, dx, dy, dz);
  const VF t2 = hn::Mul(t, t);
  const VF t3 = hn::Mul(t2, t);
  const VF t4 = hn::Mul(t2, t2);
  o.v = hn::MulAdd(t4, gd, o.v);
  const VF c = hn::Mul(t3, hn::Mul(gd, hn::Set(df, -8.0f)));
  o.gx = hn::MulAdd(t4, g.x, hn::MulAdd(c, dx, o.gx));
  o.gy = hn::MulAdd(t4, g.y, hn::MulAdd(c, dy, o.gy));
  o.gz = hn::MulAdd(t4, g.z, hn::MulAdd(c, dz, o.gz));
  const VF a = hn::Mul(t2, hn::Mul(gd, hn::Set(df, 48.0f)));
  const VF b = hn::Mul(t3, hn::Set(df, -8.0f));
  const VF adx = hn::Mul(a, dx), ady = hn::Mul(a, dy), adz = hn::Mul(a, dz);
  // b (s + 2 d_j g_j) on the diagonal, b (d_j g_k + g_j d_k) off it.
  o.hxx = hn::MulAdd(adx, dx, hn::MulAdd(b, hn::MulAdd(hn::Add(dx, dx), g.x, gd), o.hxx));
  o.hyy = hn::MulAdd(ady, dy, hn::MulAdd(b, hn::MulAdd(hn::Add(dy, dy), g.y, gd), o.hyy));
  o.hzz = hn::MulAdd(adz, dz, hn::MulAdd(b, hn::MulAdd(hn::Add(dz, dz), g.z, gd), o.hzz));
  o.hxy = hn::MulAdd(adx, dy, hn::MulAdd(b, hn::MulAdd(dx, g.y, hn::Mul(g.x, dy)), o.hxy));
  o.hxz = hn::MulAdd(adx, dz, hn::MulAdd(b, hn::MulAdd(dx, g.z, hn::Mul(g.x, dz)), o.hxz));
  o.hyz = hn::MulAdd(ady, dz, hn::MulAdd(b, hn::MulAdd(dy, g.z, hn::Mul(g.y, dz)), o.hyz));
}

HWY_INLINE OutH SimplexHessKernel(const GradLut& lut, VU seed, const Split& sp) {
  const DF df;
  OutH o;
  o.v = o.gx = o.gy = o.gz = hn::Zero(df);
  o.hxx = o.hyy = o.hzz = o.hxy = o.hxz = o.hyz = hn::Zero(df);
  SimplexCorners(seed, sp, [&](VU h, VF dx, VF dy, VF dz) { SimplexCornerH(lut, h, dx, dy, dz, o); });
  const VF s = hn::Set(df, static_cast<float>(kSimplexScale));
  o.v = hn::Mul(o.v, s);
  o.gx = hn::Mul(o.gx, s);
  o.gy = hn::Mul(o.gy, s);
  o.gz = hn::Mul(o.gz, s);
  o.hxx = hn::Mul(o.hxx, s);
  o.hyy = hn::Mul(o.hyy, s);
  o.hzz = hn::Mul(o.hzz, s);
  o.hxy = hn::Mul(o.hxy, s);
  o.hxz = hn::Mul(o.hxz, s);
  o.hyz = hn::Mul(o.hyz, s);
  return o;
}

template <NoiseBasis kBasis>
HWY_INLINE OutH NoiseHessKernelF(const GradLut& lut, VU seed, const Split& sp) {
  if constexpr (kBasis == NoiseBasis::Perlin) {
    return PerlinHessKernel(lut, seed, sp);
  } else {
    return SimplexHessKernel(lut, seed, sp);
  }
}

// ------------------------------------------------------------------ batch loops
// Chunk i covers points [i kN, i kN + kN). A partial last chunk is read from a zero-padded stack
// copy and written to a stack buffer (then copied out), through the same single copy of the code
// as every other chunk, so a point's result does not depend on n or on where a batch was split.
struct ChunkIO {
  const double *x, *y, *z;
  float *v, *gx, *gy, *gz;
};

struct TailBuffers {
  HWY_ALIGN double in[3][kN];
  HWY_ALIGN float out[4][kN];
};

// Pointers for the chunk starting at point i (0 <= i < n).
template <bool kGrad>
HWY_INLINE ChunkIO ChunkAt(std::size_t i, const double* px, const double* py, const double* pz,
                           std::size_t n, float* value, float* gx, float* gy, float* gz,
                           TailBuffers& tail) {
  if (HWY_LIKELY(i + kN <= n)) {
    return {px + i,
            py + i,
            pz + i,
            value + i,
            kGrad ? gx + i : nullptr,
            kGrad ? gy + i : nullptr,
            kGrad ? gz + i : nullptr};
  }
  const std::size_t m = n - i;
  for (std::size_t j = 0; j < kN; ++j) {
    tail.in[0][j] = j < m ? px[i + j] : 0.0;
    tail.in[1][j] = j < m ? py[i + j] : 0.0;
    tail.in[2][j] = j < m ? pz[i + j] : 0.0;
  }
  return {tail.in[0], tail.in[1], tail.in[2], tail.out[0], tail.out[1], tail.out[2], tail.out[3]};
}

template <bool kGrad>
HWY_INLINE void CopyTailOut(std::size_t i, std::size_t n, float* value, float* gx, float* gy,
                            float* gz, const TailBuffers& tail) {
  const std::size_t m = n - i;
  std::memcpy(value + i, tail.out[0], m * sizeof(float));
  if constexpr (kGrad) {
    std::memcpy(gx + i, tail.out[1], m * sizeof(float));
    std::memcpy(gy + i, tail.out[2], m * sizeof(float));
    std::memcpy(gz + i, tail.out[3], m * sizeof(float));
  }
}

// Software prefetch 16 chunks ahead (targets with >= 8 lanes): with the hardware prefetchers
// alone the AVX3 value-only loop (24 bytes read and 4 written per point, at about 1.2 ns) ran
// about 20 % slower on 1e6 points than on cache-resident ones. Prefetches never fault, so running
// past the arrays (or the tail buffers) is harmless.
HWY_INLINE void PrefetchAhead(const ChunkIO& io, bool grad) {
#if defined(__GNUC__) || defined(__clang__)
  if constexpr (kN >= 8) {
    constexpr std::size_t kAhead = 16 * kN;
    __builtin_prefetch(io.x + kAhead);
    __builtin_prefetch(io.x + kAhead + kN / 2);
    __builtin_prefetch(io.y + kAhead);
    __builtin_prefetch(io.y + kAhead + kN / 2);
    __builtin_prefetch(io.z + kAhead);
    __builtin_prefetch(io.z + kAhead + kN / 2);
    __builtin_prefetch(io.v + kAhead, 1);
    if (grad) {
      __builtin_prefetch(io.gx + kAhead, 1);
      __builtin_prefetch(io.gy + kAhead, 1);
      __builtin_prefetch(io.gz + kAhead, 1);
    }
  }
#else
  (void)io;
  (void)grad;
#endif
}

template <bool kGrad>
HWY_INLINE void StoreOut(const Out& o, const ChunkIO& io) {
  const DF df;
  hn::StoreU(o.v, df, io.v);
  if constexpr (kGrad) {
    hn::StoreU(o.gx, df, io.gx);
    hn::StoreU(o.gy, df, io.gy);
    hn::StoreU(o.gz, df, io.gz);
  }
}

// One octave. Simplex is software-pipelined: iteration j splits chunk j (double arithmetic with
// long dependency chains) and runs the float kernel on chunk j - 1, whose split is carried over in
// registers; the two are independent, which keeps the out-of-order core busy (measured on Zen 5,
// AVX3: simplex value 2.0 -> 1.55 ns/pt). Iteration 0 only splits; the last splits a dummy chunk
// and discards it; the split and the kernel each exist once in the loop body. For Perlin (a
// shorter split) the plain loop was as fast for the value and 5 % faster with the gradient.
template <NoiseBasis kBasis, bool kGrad>
HWY_NOINLINE void NoiseLoop(std::uint32_t seed, const double* px, const double* py,
                            const double* pz, std::size_t n, float* value, float* gx, float* gy,
                            float* gz) {
  const GradLut lut = LoadGradLut();
  const VU vseed = hn::Set(DU(), seed);
  TailBuffers tail;
  if constexpr (kBasis == NoiseBasis::Perlin) {
    for (std::size_t i = 0; i < n; i += kN) {
      const ChunkIO io = ChunkAt<kGrad>(i, px, py, pz, n, value, gx, gy, gz, tail);
      PrefetchAhead(io, kGrad);
      const Split sp = NoiseSplit<kBasis>(LoadDP(io.x), LoadDP(io.y), LoadDP(io.z));
      StoreOut<kGrad>(NoiseKernelF<kBasis, kGrad>(lut, vseed, sp), io);
      if (HWY_UNLIKELY(i + kN > n)) CopyTailOut<kGrad>(i, n, value, gx, gy, gz, tail);
    }
    return;
  }
  const std::size_t chunks = (n + kN - 1) / kN;
  Split prev{};
  ChunkIO prevIO{};
  for (std::size_t j = 0; j <= chunks; ++j) {
    // Split chunk j (a dummy all-zero chunk after the last).
    ChunkIO io{tail.in[0], tail.in[0], tail.in[0], nullptr, nullptr, nullptr, nullptr};
    if (j < chunks) {
      io = ChunkAt<kGrad>(j * kN, px, py, pz, n, value, gx, gy, gz, tail);
      PrefetchAhead(io, kGrad);
    } else {
      for (std::size_t l = 0; l < kN; ++l) tail.in[0][l] = 0.0;
    }
    const Split cur = NoiseSplit<kBasis>(LoadDP(io.x), LoadDP(io.y), LoadDP(io.z));
    if (j > 0) {
      StoreOut<kGrad>(NoiseKernelF<kBasis, kGrad>(lut, vseed, prev), prevIO);
      if (HWY_UNLIKELY(j == chunks && n % kN != 0)) {
        CopyTailOut<kGrad>((j - 1) * kN, n, value, gx, gy, gz, tail);
      }
    }
    prev = cur;
    prevIO = io;
  }
}

// Octave op's lattice point (k x) + o in double, as fbmScalar forms it (the compiler may fuse
// it: a difference of an ulp of p). Results through references, as in CellWords.
HWY_INLINE void OctavePoint(const detail::OctaveParams& op, const DP& xs, const DP& ys, const DP& zs,
                            DP& qx, DP& qy, DP& qz) {
  const DD dd;
  const VD k = hn::Set(dd, op.k);
  const VD ox = hn::Set(dd, op.o[0]), oy = hn::Set(dd, op.o[1]), oz = hn::Set(dd, op.o[2]);
  qx = DP{hn::Add(hn::Mul(k, xs.a), ox), hn::Add(hn::Mul(k, xs.b), ox)};
  qy = DP{hn::Add(hn::Mul(k, ys.a), oy), hn::Add(hn::Mul(k, ys.b), oy)};
  qz = DP{hn::Add(hn::Mul(k, zs.a), oz), hn::Add(hn::Mul(k, zs.b), oz)};
}

// fBm: the octave loop inside a chunk already gives independent work.
template <NoiseBasis kBasis, bool kGrad>
HWY_NOINLINE void FbmLoop(const detail::OctaveParams* oct, int octaves, const double* px,
                          const double* py, const double* pz, std::size_t n, float* value,
                          float* gx, float* gy, float* gz) {
  const DF df;
  const DU du;
  const GradLut lut = LoadGradLut();
  TailBuffers tail;
  for (std::size_t i = 0; i < n; i += kN) {
    const ChunkIO io = ChunkAt<kGrad>(i, px, py, pz, n, value, gx, gy, gz, tail);
    PrefetchAhead(io, kGrad);
    const DP xs = LoadDP(io.x), ys = LoadDP(io.y), zs = LoadDP(io.z);
    Out acc;
    acc.v = hn::Zero(df);
    if constexpr (kGrad) acc.gx = acc.gy = acc.gz = hn::Zero(df);
    for (int o = 0; o < octaves; ++o) {
      const detail::OctaveParams& op = oct[o];
      DP qx, qy, qz;
      OctavePoint(op, xs, ys, zs, qx, qy, qz);
      const Out nv =
          NoiseKernelF<kBasis, kGrad>(lut, hn::Set(du, op.seed), NoiseSplit<kBasis>(qx, qy, qz));
      acc.v = hn::MulAdd(hn::Set(df, op.w), nv.v, acc.v);
      if constexpr (kGrad) {
        const VF wk = hn::Set(df, op.wk);
        acc.gx = hn::MulAdd(wk, nv.gx, acc.gx);
        acc.gy = hn::MulAdd(wk, nv.gy, acc.gy);
        acc.gz = hn::MulAdd(wk, nv.gz, acc.gz);
      }
    }
    StoreOut<kGrad>(acc, io);
    if (HWY_UNLIKELY(i + kN > n)) CopyTailOut<kGrad>(i, n, value, gx, gy, gz, tail);
  }
}

// Eroded fBm (layers.hpp, docs/math.md section 10): per octave i, with n_i, g_i, H_i the noise,
// its gradient and Hessian with respect to the octave's lattice point,
//   D += g_i,  K += k_i H_i,  den = 1 + e |D|^2,
//   value += w_i n_i / den,  grad += w_i ((k_i / den) g_i - (2 e n_i / den^2) K D),
// all in float lanes after the double lattice split, as ErodedNode::eval does in double.
template <NoiseBasis kBasis>
HWY_NOINLINE void ErodedLoop(const detail::OctaveParams* oct, int octaves, float erosion,
                             const double* px, const double* py, const double* pz, std::size_t n,
                             float* value, float* gx, float* gy, float* gz) {
  const DF df;
  const DU du;
  const GradLut lut = LoadGradLut();
  const VF e = hn::Set(df, erosion), one = hn::Set(df, 1.0f);
  const VF m2e = hn::Set(df, -2.0f * erosion);
  TailBuffers tail;
  for (std::size_t i = 0; i < n; i += kN) {
    const ChunkIO io = ChunkAt<true>(i, px, py, pz, n, value, gx, gy, gz, tail);
    PrefetchAhead(io, true);
    const DP xs = LoadDP(io.x), ys = LoadDP(io.y), zs = LoadDP(io.z);
    Out acc;
    acc.v = acc.gx = acc.gy = acc.gz = hn::Zero(df);
    VF Dx = hn::Zero(df), Dy = Dx, Dz = Dx;
    VF Kxx = Dx, Kyy = Dx, Kzz = Dx, Kxy = Dx, Kxz = Dx, Kyz = Dx;
    for (int o = 0; o < octaves; ++o) {
      const detail::OctaveParams& op = oct[o];
      DP qx, qy, qz;
      OctavePoint(op, xs, ys, zs, qx, qy, qz);
      const OutH h =
          NoiseHessKernelF<kBasis>(lut, hn::Set(du, op.seed), NoiseSplit<kBasis>(qx, qy, qz));
      Dx = hn::Add(Dx, h.gx);
      Dy = hn::Add(Dy, h.gy);
      Dz = hn::Add(Dz, h.gz);
      const VF kf = hn::Set(df, op.kf);
      Kxx = hn::MulAdd(kf, h.hxx, Kxx);
      Kyy = hn::MulAdd(kf, h.hyy, Kyy);
      Kzz = hn::MulAdd(kf, h.hzz, Kzz);
      Kxy = hn::MulAdd(kf, h.hxy, Kxy);
      Kxz = hn::MulAdd(kf, h.hxz, Kxz);
      Kyz = hn::MulAdd(kf, h.hyz, Kyz);
      const VF inv =
          hn::Div(one, hn::MulAdd(e, hn::MulAdd(Dz, Dz, hn::MulAdd(Dy, Dy, hn::Mul(Dx, Dx))), one));
      const VF wn = hn::Mul(hn::Set(df, op.w), h.v);
      acc.v = hn::MulAdd(wn, inv, acc.v);
      // K D (K symmetric).
      const VF kdx = hn::MulAdd(Kxz, Dz, hn::MulAdd(Kxy, Dy, hn::Mul(Kxx, Dx)));
      const VF kdy = hn::MulAdd(Kyz, Dz, hn::MulAdd(Kyy, Dy, hn::Mul(Kxy, Dx)));
      const VF kdz = hn::MulAdd(Kzz, Dz, hn::MulAdd(Kyz, Dy, hn::Mul(Kxz, Dx)));
      const VF a = hn::Mul(hn::Set(df, op.wk), inv);
      const VF b = hn::Mul(hn::Mul(m2e, wn), hn::Mul(inv, inv));
      acc.gx = hn::MulAdd(a, h.gx, hn::MulAdd(b, kdx, acc.gx));
      acc.gy = hn::MulAdd(a, h.gy, hn::MulAdd(b, kdy, acc.gy));
      acc.gz = hn::MulAdd(a, h.gz, hn::MulAdd(b, kdz, acc.gz));
    }
    StoreOut<true>(acc, io);
    if (HWY_UNLIKELY(i + kN > n)) CopyTailOut<true>(i, n, value, gx, gy, gz, tail);
  }
}

// The creased kinds (layers.hpp: makeBillow, makeRidged; docs/math.md 10) in float lanes after
// the double lattice split, as BillowNode::eval and RidgedNode::eval do in double. With
// r = sqrt(n^2 + c^2) (c = crest, the crease's rounding), |n|_c = r - c and d|n|_c/dn = n / r:
//   billow: value += w (2 |n|_c - 1),  grad += 2 w (n / r) g;
//   ridged: a = offset - |n|_c,  s = a^2 u,  value += w s,
//           grad += w (2 a u (-(n / r) g) + a^2 du),  then with v = s ridgeGain the next weight
//           u = v (2 - v), du = (2 - 2 v) ridgeGain ds below v = 1, else u = 1, du = 0.
// g is the octave's gradient with respect to x (k times the lattice gradient).
template <bool kRidged>
HWY_NOINLINE void CreasedLoop(const detail::OctaveParams* oct, int octaves, NoiseBasis basis, float crest,
                              float offset, float ridgeGain, const double* px, const double* py,
                              const double* pz, std::size_t n, float* value, float* gx, float* gy,
                              float* gz) {
  const DF df;
  const DU du;
  const GradLut lut = LoadGradLut();
  const VF c = hn::Set(df, crest), c2 = hn::Set(df, crest * crest), one = hn::Set(df, 1.0f),
           two = hn::Set(df, 2.0f), off = hn::Set(df, offset), rg = hn::Set(df, ridgeGain);
  TailBuffers tail;
  for (std::size_t i = 0; i < n; i += kN) {
    const ChunkIO io = ChunkAt<true>(i, px, py, pz, n, value, gx, gy, gz, tail);
    PrefetchAhead(io, true);
    const DP xs = LoadDP(io.x), ys = LoadDP(io.y), zs = LoadDP(io.z);
    Out acc;
    acc.v = acc.gx = acc.gy = acc.gz = hn::Zero(df);
    VF u = one, dux = hn::Zero(df), duy = dux, duz = dux;  // ridged: the octave weight and its gradient
    for (int o = 0; o < octaves; ++o) {
      const detail::OctaveParams& op = oct[o];
      DP qx, qy, qz;
      OctavePoint(op, xs, ys, zs, qx, qy, qz);
      const VU seed = hn::Set(du, op.seed);
      const Out nv = basis == NoiseBasis::Perlin
                         ? NoiseKernelF<NoiseBasis::Perlin, true>(lut, seed, NoiseSplit<NoiseBasis::Perlin>(qx, qy, qz))
                         : NoiseKernelF<NoiseBasis::Simplex, true>(lut, seed, NoiseSplit<NoiseBasis::Simplex>(qx, qy, qz));
      const VF r = hn::Sqrt(hn::MulAdd(nv.v, nv.v, c2));
      const VF slope = hn::Div(nv.v, r);  // d|n|_c/dn
      const VF absn = hn::Sub(r, c);
      const VF k = hn::Set(df, op.kf), w = hn::Set(df, op.w);
      if constexpr (!kRidged) {
        acc.v = hn::MulAdd(w, hn::MulSub(two, absn, one), acc.v);
        const VF gk = hn::Mul(hn::Mul(two, hn::Set(df, op.wk)), slope);
        acc.gx = hn::MulAdd(gk, nv.gx, acc.gx);
        acc.gy = hn::MulAdd(gk, nv.gy, acc.gy);
        acc.gz = hn::MulAdd(gk, nv.gz, acc.gz);
      } else {
        const VF a = hn::Sub(off, absn);
        const VF a2 = hn::Mul(a, a);
        const VF sv = hn::Mul(a2, u);
        // ds = 2 a u ga + a^2 du with ga = -slope k g.
        const VF f = hn::Neg(hn::Mul(hn::Mul(two, hn::Mul(a, u)), hn::Mul(slope, k)));
        const VF dsx = hn::MulAdd(f, nv.gx, hn::Mul(a2, dux));
        const VF dsy = hn::MulAdd(f, nv.gy, hn::Mul(a2, duy));
        const VF dsz = hn::MulAdd(f, nv.gz, hn::Mul(a2, duz));
        acc.v = hn::MulAdd(w, sv, acc.v);
        acc.gx = hn::MulAdd(w, dsx, acc.gx);
        acc.gy = hn::MulAdd(w, dsy, acc.gy);
        acc.gz = hn::MulAdd(w, dsz, acc.gz);
        const VF v = hn::Mul(sv, rg);
        const auto sat = hn::Ge(v, one);
        u = hn::IfThenElse(sat, one, hn::Mul(v, hn::Sub(two, v)));
        const VF dk = hn::IfThenZeroElse(sat, hn::Mul(hn::Sub(two, hn::Add(v, v)), rg));
        dux = hn::Mul(dk, dsx);
        duy = hn::Mul(dk, dsy);
        duz = hn::Mul(dk, dsz);
      }
    }
    StoreOut<true>(acc, io);
    if (HWY_UNLIKELY(i + kN > n)) CopyTailOut<true>(i, n, value, gx, gy, gz, tail);
  }
}

// ------------------------------------------------------------------ exported entry points
void NoiseBatchImpl(NoiseBasis basis, std::uint32_t seed, const double* px, const double* py,
                    const double* pz, std::size_t n, float* value, float* gx, float* gy,
                    float* gz) {
  const bool grad = gx != nullptr && gy != nullptr && gz != nullptr;
  if (basis == NoiseBasis::Perlin) {
    if (grad) {
      NoiseLoop<NoiseBasis::Perlin, true>(seed, px, py, pz, n, value, gx, gy, gz);
    } else {
      NoiseLoop<NoiseBasis::Perlin, false>(seed, px, py, pz, n, value, gx, gy, gz);
    }
  } else {
    if (grad) {
      NoiseLoop<NoiseBasis::Simplex, true>(seed, px, py, pz, n, value, gx, gy, gz);
    } else {
      NoiseLoop<NoiseBasis::Simplex, false>(seed, px, py, pz, n, value, gx, gy, gz);
    }
  }
}

void FbmBatchImpl(NoiseBasis basis, const detail::OctaveParams* oct, int octaves, const double* px,
                  const double* py, const double* pz, std::size_t n, float* value, float* gx,
                  float* gy, float* gz) {
  const bool grad = gx != nullptr && gy != nullptr && gz != nullptr;
  if (basis == NoiseBasis::Perlin) {
    if (grad) {
      FbmLoop<NoiseBasis::Perlin, true>(oct, octaves, px, py, pz, n, value, gx, gy, gz);
    } else {
      FbmLoop<NoiseBasis::Perlin, false>(oct, octaves, px, py, pz, n, value, gx, gy, gz);
    }
  } else {
    if (grad) {
      FbmLoop<NoiseBasis::Simplex, true>(oct, octaves, px, py, pz, n, value, gx, gy, gz);
    } else {
      FbmLoop<NoiseBasis::Simplex, false>(oct, octaves, px, py, pz, n, value, gx, gy, gz);
    }
  }
}

void ErodedBatchImpl(NoiseBasis basis, const detail::OctaveParams* oct, int octaves, float erosion,
                     const double* px, const double* py, const double* pz, std::size_t n,
                     float* value, float* gx, float* gy, float* gz) {
  if (basis == NoiseBasis::Perlin) {
    ErodedLoop<NoiseBasis::Perlin>(oct, octaves, erosion, px, py, pz, n, value, gx, gy, gz);
  } else {
    ErodedLoop<NoiseBasis::Simplex>(oct, octaves, erosion, px, py, pz, n, value, gx, gy, gz);
  }
}

void CreasedBatchImpl(bool ridged, NoiseBasis basis, const detail::OctaveParams* oct, int octaves, float crest,
                      float offset, float ridgeGain, const double* px, const double* py, const double* pz,
                      std::size_t n, float* value, float* gx, float* gy, float* gz) {
  if (ridged) {
    CreasedLoop<true>(oct, octaves, basis, crest, offset, ridgeGain, px, py, pz, n, value, gx, gy, gz);
  } else {
    CreasedLoop<false>(oct, octaves, basis, crest, offset, ridgeGain, px, py, pz, n, value, gx, gy, gz);
  }
}

std::int64_t CurrentTargetImpl() {
  return HWY_TARGET;
}

// NOLINTNEXTLINE(google-readability-namespace-comments)
}  // namespace HWY_NAMESPACE
}  // namespace regolith::terrain::simd
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace regolith::terrain::simd {

HWY_EXPORT(NoiseBatchImpl);
HWY_EXPORT(FbmBatchImpl);
HWY_EXPORT(ErodedBatchImpl);
HWY_EXPORT(CreasedBatchImpl);
HWY_EXPORT(CurrentTargetImpl);

namespace {
// The target forced by forceTarget (0: none). hwy::SupportedTargets() reports the forced set while
// a force is active, so supportedTargets() lifts it to see the CPU's own.
std::int64_t g_forced = 0;

std::int64_t realSupportedMask() {
  const std::int64_t forced = g_forced;
  if (forced != 0) hwy::SetSupportedTargetsForTest(0);
  const std::int64_t mask = hwy::SupportedTargets() & HWY_TARGETS;
  if (forced != 0) hwy::SetSupportedTargetsForTest(forced);
  return mask;
}
}  // namespace

std::vector<Target> supportedTargets() {
  std::vector<Target> out;
  // Highway orders targets so that a lower bit is a better target.
  for (std::int64_t m = realSupportedMask(); m != 0; m &= m - 1) {
    const std::int64_t bit = m & -m;
    out.push_back({bit, hwy::TargetName(bit)});
  }
  return out;
}

void forceTarget(std::int64_t id) {
  if (id != 0 && ((id & (id - 1)) != 0 || (id & realSupportedMask()) == 0)) {
    throw std::invalid_argument("forceTarget: not a single compiled and supported target: " +
                                std::to_string(id));
  }
  g_forced = id;
  hwy::SetSupportedTargetsForTest(id);
}

std::string activeTargetName() {
  return hwy::TargetName(HWY_DYNAMIC_DISPATCH(CurrentTargetImpl)());
}

void noiseBatch(NoiseBasis basis, std::uint32_t seed, const double* px, const double* py,
                const double* pz, std::size_t n, float* value, float* gx, float* gy, float* gz) {
  if (n == 0) return;
  HWY_DYNAMIC_DISPATCH(NoiseBatchImpl)(basis, seed, px, py, pz, n, value, gx, gy, gz);
}

namespace {
// The octave table of a spec: the same k and w sequences as fbmScalar (repeated multiplication in
// double). Holds up to kMaxOctaves on the stack.
struct OctaveTable {
  detail::OctaveParams stack[kMaxOctaves];
  std::vector<detail::OctaveParams> heap;
  detail::OctaveParams* oct = stack;
  int octaves = 0;
  explicit OctaveTable(const FbmSpec& spec) : octaves(std::max(spec.octaves, 0)) {
    if (octaves > kMaxOctaves) {
      heap.resize(static_cast<std::size_t>(octaves));
      oct = heap.data();
    }
    double k = spec.k0, w = 1.0;
    for (int i = 0; i < octaves; ++i) {
      const glm::dvec3 o = octaveOffset(spec.seed, i);
      const double wi = octaveWeight(spec, i, w);
      oct[i] = {k,
                {o.x, o.y, o.z},
                octaveSeed(spec.seed, i),
                static_cast<float>(wi),
                static_cast<float>(wi * k),
                static_cast<float>(k)};
      k *= spec.lacunarity;
      w *= spec.gain;
    }
  }
};
}  // namespace

void fbmBatch(const FbmSpec& spec, const double* x, const double* y, const double* z, std::size_t n,
              float* value, float* gx, float* gy, float* gz) {
  if (n == 0) return;
  const OctaveTable t(spec);
  HWY_DYNAMIC_DISPATCH(FbmBatchImpl)(spec.basis, t.oct, t.octaves, x, y, z, n, value, gx, gy, gz);
}

void erodedBatch(const FbmSpec& spec, double erosion, const double* x, const double* y,
                 const double* z, std::size_t n, float* value, float* gx, float* gy, float* gz) {
  if (n == 0) return;
  const OctaveTable t(spec);
  HWY_DYNAMIC_DISPATCH(ErodedBatchImpl)(spec.basis, t.oct, t.octaves, static_cast<float>(erosion),
                                        x, y, z, n, value, gx, gy, gz);
}

void billowBatch(const FbmSpec& spec, double crest, const double* x, const double* y, const double* z,
                 std::size_t n, float* value, float* gx, float* gy, float* gz) {
  if (n == 0) return;
  const OctaveTable t(spec);
  HWY_DYNAMIC_DISPATCH(CreasedBatchImpl)(false, spec.basis, t.oct, t.octaves, static_cast<float>(crest), 0.0f,
                                         0.0f, x, y, z, n, value, gx, gy, gz);
}

void ridgedBatch(const FbmSpec& spec, double crest, double offset, double ridgeGain, const double* x,
                 const double* y, const double* z, std::size_t n, float* value, float* gx, float* gy,
                 float* gz) {
  if (n == 0) return;
  const OctaveTable t(spec);
  HWY_DYNAMIC_DISPATCH(CreasedBatchImpl)(true, spec.basis, t.oct, t.octaves, static_cast<float>(crest),
                                         static_cast<float>(offset), static_cast<float>(ridgeGain), x, y, z,
                                         n, value, gx, gy, gz);
}

}  // namespace regolith::terrain::simd
#endif  // HWY_ONCE
