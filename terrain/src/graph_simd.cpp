// The height graph's glue in SIMD lanes (graph_simd.hpp): Google Highway, static + dynamic
// dispatch, like noise_simd.cpp (this file includes itself once per compiled target).
//
// Compiled with -ffp-contract=off (terrain/CMakeLists.txt): each lane runs the scalar code's
// multiplications and additions one by one, so a batch gives eval()'s bits. A partial last
// vector goes through a stack copy and the same code.
#include "graph_simd.hpp"

#include <cstring>

#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "graph_simd.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

HWY_BEFORE_NAMESPACE();
namespace regolith::terrain::simd {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

using DD = hn::ScalableTag<double>;
using VD = hn::Vec<DD>;
constexpr std::size_t kMaxN = hn::MaxLanes(DD());
static_assert(sizeof(HeightSample) == 4 * sizeof(double), "HeightSample is value, gradient");

// N points: c and m interleaved (value, gx, gy, gz), u contiguous.
HWY_INLINE void BlendVec(DD d, const double* c, const double* m, const double* u, VD dScale,
                         double* out) {
  VD cv, cx, cy, cz, mv, mx, my, mz;
  hn::LoadInterleaved4(d, c, cv, cx, cy, cz);
  hn::LoadInterleaved4(d, m, mv, mx, my, mz);
  (void)mv;
  const VD t = hn::LoadU(d, u);
  const VD one = hn::Set(d, 1.0);
  const VD v = hn::Mul(t, hn::Sub(one, t));
  const auto full = hn::Ge(t, one);
  // smoothStep7(t) = t2 * t2 * (35 + t * (-84 + t * (70 - 20 t))), t2 = t * t
  const VD t2 = hn::Mul(t, t);
  VD p = hn::Sub(hn::Set(d, 70.0), hn::Mul(hn::Set(d, 20.0), t));
  p = hn::Add(hn::Set(d, -84.0), hn::Mul(t, p));
  p = hn::Add(hn::Set(d, 35.0), hn::Mul(t, p));
  const VD S = hn::IfThenElse(full, one, hn::Mul(hn::Mul(t2, t2), p));
  const VD dS = hn::IfThenZeroElse(full, hn::Mul(dScale, hn::Mul(hn::Mul(v, v), v)));
  const VD F = hn::Mul(cv, dS);
  hn::StoreInterleaved4(hn::Mul(cv, S), hn::Add(hn::Mul(S, cx), hn::Mul(F, mx)),
                        hn::Add(hn::Mul(S, cy), hn::Mul(F, my)), hn::Add(hn::Mul(S, cz), hn::Mul(F, mz)),
                        d, out);
}

void MaskBlendImpl(const HeightSample* c, const HeightSample* m, const double* u, std::size_t n,
                   double dScale, HeightSample* out) {
  const DD d;
  const std::size_t N = hn::Lanes(d);
  const VD ds = hn::Set(d, dScale);
  const double* cp = reinterpret_cast<const double*>(c);
  const double* mp = reinterpret_cast<const double*>(m);
  double* op = reinterpret_cast<double*>(out);
  std::size_t i = 0;
  for (; i + N <= n; i += N) BlendVec(d, cp + 4 * i, mp + 4 * i, u + i, ds, op + 4 * i);
  if (i == n) return;
  HWY_ALIGN double bc[4 * kMaxN] = {}, bm[4 * kMaxN] = {}, bu[kMaxN] = {}, bo[4 * kMaxN];
  const std::size_t r = n - i;
  std::memcpy(bc, cp + 4 * i, 4 * r * sizeof(double));
  std::memcpy(bm, mp + 4 * i, 4 * r * sizeof(double));
  std::memcpy(bu, u + i, r * sizeof(double));
  BlendVec(d, bc, bm, bu, ds, bo);
  std::memcpy(op + 4 * i, bo, 4 * r * sizeof(double));
}

// N results: the float lanes promoted (exactly) to double, times a, then stored, or +0 plus
// that, or added to what is there.
template <ScaleMode kMode>
HWY_INLINE void ScaleVec(DD d, const float* v, const float* gx, const float* gy, const float* gz,
                         VD a, double* out) {
  const hn::Rebind<float, DD> df;
  const VD sv = hn::Mul(a, hn::PromoteTo(d, hn::LoadU(df, v)));
  const VD sx = hn::Mul(a, hn::PromoteTo(d, hn::LoadU(df, gx)));
  const VD sy = hn::Mul(a, hn::PromoteTo(d, hn::LoadU(df, gy)));
  const VD sz = hn::Mul(a, hn::PromoteTo(d, hn::LoadU(df, gz)));
  if constexpr (kMode == ScaleMode::Set) {
    hn::StoreInterleaved4(sv, sx, sy, sz, d, out);
  } else if constexpr (kMode == ScaleMode::FirstOfSum) {
    const VD z = hn::Zero(d);
    hn::StoreInterleaved4(hn::Add(z, sv), hn::Add(z, sx), hn::Add(z, sy), hn::Add(z, sz), d, out);
  } else {
    VD ov, ox, oy, oz;
    hn::LoadInterleaved4(d, out, ov, ox, oy, oz);
    hn::StoreInterleaved4(hn::Add(ov, sv), hn::Add(ox, sx), hn::Add(oy, sy), hn::Add(oz, sz), d, out);
  }
}

template <ScaleMode kMode>
HWY_INLINE void ScaleLoop(const float* v, const float* gx, const float* gy, const float* gz,
                          std::size_t n, double a, double* out) {
  const DD d;
  const std::size_t N = hn::Lanes(d);
  const VD va = hn::Set(d, a);
  std::size_t i = 0;
  for (; i + N <= n; i += N) ScaleVec<kMode>(d, v + i, gx + i, gy + i, gz + i, va, out + 4 * i);
  if (i == n) return;
  HWY_ALIGN float b[4][kMaxN] = {};
  HWY_ALIGN double bo[4 * kMaxN] = {};
  const std::size_t r = n - i;
  std::memcpy(b[0], v + i, r * sizeof(float));
  std::memcpy(b[1], gx + i, r * sizeof(float));
  std::memcpy(b[2], gy + i, r * sizeof(float));
  std::memcpy(b[3], gz + i, r * sizeof(float));
  std::memcpy(bo, out + 4 * i, 4 * r * sizeof(double));
  ScaleVec<kMode>(d, b[0], b[1], b[2], b[3], va, bo);
  std::memcpy(out + 4 * i, bo, 4 * r * sizeof(double));
}

void ScaledSamplesImpl(const float* v, const float* gx, const float* gy, const float* gz,
                       std::size_t n, double a, ScaleMode mode, HeightSample* out) {
  double* op = reinterpret_cast<double*>(out);
  switch (mode) {
    case ScaleMode::Set: ScaleLoop<ScaleMode::Set>(v, gx, gy, gz, n, a, op); break;
    case ScaleMode::FirstOfSum: ScaleLoop<ScaleMode::FirstOfSum>(v, gx, gy, gz, n, a, op); break;
    case ScaleMode::Add: ScaleLoop<ScaleMode::Add>(v, gx, gy, gz, n, a, op); break;
  }
}

}  // namespace HWY_NAMESPACE
}  // namespace regolith::terrain::simd
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace regolith::terrain::simd {

HWY_EXPORT(MaskBlendImpl);
HWY_EXPORT(ScaledSamplesImpl);

void maskBlend(const HeightSample* c, const HeightSample* m, const double* u, std::size_t n,
               double dScale, HeightSample* out) {
  HWY_DYNAMIC_DISPATCH(MaskBlendImpl)(c, m, u, n, dScale, out);
}

void scaledSamples(const float* v, const float* gx, const float* gy, const float* gz, std::size_t n,
                   double a, ScaleMode mode, HeightSample* out) {
  HWY_DYNAMIC_DISPATCH(ScaledSamplesImpl)(v, gx, gy, gz, n, a, mode, out);
}

}  // namespace regolith::terrain::simd
#endif  // HWY_ONCE
