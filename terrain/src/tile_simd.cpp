// The tile bake's geometry in SIMD lanes (tile_simd.hpp): Google Highway, static + dynamic
// dispatch, like noise_simd.cpp (this file includes itself once per compiled target).
//
// Every lane runs the same operations as faceTangentsFromPlane() and the bake's projection of
// the gradient, in double. A partial last vector is read from and written to a stack copy through
// the same code, so a node's result does not depend on the row's length or on where it starts:
// a cell baked alone stores the whole tile's bits (for a given target).
#include "tile_simd.hpp"

#include <cstring>

#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "tile_simd.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep
#include <hwy/highway.h>

HWY_BEFORE_NAMESPACE();
namespace regolith::terrain::simd {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

using DD = hn::ScalableTag<double>;
using VD = hn::Vec<DD>;
constexpr std::size_t kMaxN = hn::MaxLanes(DD());

struct Vec3 {
  VD x, y, z;
};

HWY_INLINE Vec3 Splat3(DD d, const glm::dvec3& a) {
  return {hn::Set(d, a.x), hn::Set(d, a.y), hn::Set(d, a.z)};
}

// P = e_m + u e_s + v e_t and rho^2 = 1 + u^2 + v^2 (= |P|^2: the frame is orthonormal).
HWY_INLINE Vec3 PlanePoint(const Vec3& m, const Vec3& s, const Vec3& t, VD u, VD v) {
  return {hn::Add(hn::Add(m.x, hn::Mul(u, s.x)), hn::Mul(v, t.x)),
          hn::Add(hn::Add(m.y, hn::Mul(u, s.y)), hn::Mul(v, t.y)),
          hn::Add(hn::Add(m.z, hn::Mul(u, s.z)), hn::Mul(v, t.z))};
}

HWY_INLINE VD Rho2(DD d, VD u, VD v) {
  return hn::Add(hn::Add(hn::Set(d, 1.0), hn::Mul(u, u)), hn::Mul(v, v));
}

HWY_INLINE VD Dot(const Vec3& a, const Vec3& b) {
  return hn::Add(hn::Add(hn::Mul(a.x, b.x), hn::Mul(a.y, b.y)), hn::Mul(a.z, b.z));
}

// c ((rho^2 e - u P) / rho^3): a column of faceTangentsFromPlane's Jacobian.
HWY_INLINE Vec3 Tangent(VD c, VD rho2, const Vec3& e, VD u, const Vec3& P, VD invRho3) {
  return {hn::Mul(c, hn::Mul(hn::Sub(hn::Mul(rho2, e.x), hn::Mul(u, P.x)), invRho3)),
          hn::Mul(c, hn::Mul(hn::Sub(hn::Mul(rho2, e.y), hn::Mul(u, P.y)), invRho3)),
          hn::Mul(c, hn::Mul(hn::Sub(hn::Mul(rho2, e.z), hn::Mul(u, P.z)), invRho3))};
}

void DirectionsImpl(const FaceFrame& f, const double* u, double v, std::size_t n, glm::dvec3* w,
                    double* invRho) {
  const DD d;
  const std::size_t N = hn::Lanes(d);
  const Vec3 m = Splat3(d, f.major), s = Splat3(d, f.s), t = Splat3(d, f.t);
  const VD vv = hn::Set(d, v);
  auto body = [&](const double* pu, double* pw, double* pr) {
    const VD uu = hn::LoadU(d, pu);
    const Vec3 P = PlanePoint(m, s, t, uu, vv);
    const VD ir = hn::Div(hn::Set(d, 1.0), hn::Sqrt(Rho2(d, uu, vv)));
    hn::StoreInterleaved3(hn::Mul(P.x, ir), hn::Mul(P.y, ir), hn::Mul(P.z, ir), d, pw);
    hn::StoreU(ir, d, pr);
  };
  double* wd = &w[0].x;
  std::size_t i = 0;
  for (; i + N <= n; i += N) body(u + i, wd + 3 * i, invRho + i);
  if (i < n) {
    HWY_ALIGN double tu[kMaxN] = {}, tw[3 * kMaxN], tr[kMaxN];
    const std::size_t r = n - i;
    std::memcpy(tu, u + i, r * sizeof(double));
    body(tu, tw, tr);
    std::memcpy(wd + 3 * i, tw, 3 * r * sizeof(double));
    std::memcpy(invRho + i, tr, r * sizeof(double));
  }
}

void DerivativesImpl(const FaceFrame& f, const double* u, const double* cu, double v, double cv,
                     const double* invRho, double scale, const HeightSample* samples, std::size_t n,
                     double* h, double* S, double* T, double* slope) {
  const DD d;
  const std::size_t N = hn::Lanes(d);
  const Vec3 m = Splat3(d, f.major), s = Splat3(d, f.s), t = Splat3(d, f.t);
  const VD vv = hn::Set(d, v), cvv = hn::Set(d, cv), k = hn::Set(d, scale);
  auto body = [&](const double* pu, const double* pcu, const double* pr, const double* ps,
                  double* ph, double* pS, double* pT, double* pslope) {
    const VD uu = hn::LoadU(d, pu), cuu = hn::LoadU(d, pcu), ir = hn::LoadU(d, pr);
    VD value, gx, gy, gz;
    hn::LoadInterleaved4(d, ps, value, gx, gy, gz);
    const Vec3 grad{gx, gy, gz};
    const Vec3 P = PlanePoint(m, s, t, uu, vv);
    const VD rho2 = Rho2(d, uu, vv);
    const VD ir3 = hn::Div(ir, rho2);
    const Vec3 wU = Tangent(cuu, rho2, s, uu, P, ir3);
    const Vec3 wV = Tangent(cvv, rho2, t, vv, P, ir3);
    const Vec3 w{hn::Mul(P.x, ir), hn::Mul(P.y, ir), hn::Mul(P.z, ir)};
    const VD gw = Dot(grad, w);
    const Vec3 gs{hn::Sub(gx, hn::Mul(gw, w.x)), hn::Sub(gy, hn::Mul(gw, w.y)),
                  hn::Sub(gz, hn::Mul(gw, w.z))};
    hn::StoreU(value, d, ph);
    hn::StoreU(hn::Mul(k, Dot(grad, wU)), d, pS);
    hn::StoreU(hn::Mul(k, Dot(grad, wV)), d, pT);
    hn::StoreU(Dot(gs, gs), d, pslope);
  };
  static_assert(sizeof(HeightSample) == 4 * sizeof(double), "HeightSample is {value, grad}");
  const double* sd = &samples[0].value;
  std::size_t i = 0;
  for (; i + N <= n; i += N)
    body(u + i, cu + i, invRho + i, sd + 4 * i, h + i, S + i, T + i, slope + i);
  if (i < n) {
    HWY_ALIGN double tu[kMaxN] = {}, tc[kMaxN] = {}, tr[kMaxN] = {}, ts[4 * kMaxN] = {};
    HWY_ALIGN double th[kMaxN], tS[kMaxN], tT[kMaxN], tsl[kMaxN];
    const std::size_t r = n - i;
    std::memcpy(tu, u + i, r * sizeof(double));
    std::memcpy(tc, cu + i, r * sizeof(double));
    std::memcpy(tr, invRho + i, r * sizeof(double));
    std::memcpy(ts, sd + 4 * i, 4 * r * sizeof(double));
    body(tu, tc, tr, ts, th, tS, tT, tsl);
    std::memcpy(h + i, th, r * sizeof(double));
    std::memcpy(S + i, tS, r * sizeof(double));
    std::memcpy(T + i, tT, r * sizeof(double));
    std::memcpy(slope + i, tsl, r * sizeof(double));
  }
}

// NOLINTNEXTLINE(google-readability-namespace-comments)
}  // namespace HWY_NAMESPACE
}  // namespace regolith::terrain::simd
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace regolith::terrain::simd {

HWY_EXPORT(DirectionsImpl);
HWY_EXPORT(DerivativesImpl);

void tileRowDirections(const FaceFrame& f, const double* u, double v, std::size_t n, glm::dvec3* w,
                       double* invRho) {
  HWY_DYNAMIC_DISPATCH(DirectionsImpl)(f, u, v, n, w, invRho);
}

void tileRowDerivatives(const FaceFrame& f, const double* u, const double* cu, double v, double cv,
                        const double* invRho, double scale, const HeightSample* samples,
                        std::size_t n, double* h, double* S, double* T, double* slope) {
  HWY_DYNAMIC_DISPATCH(DerivativesImpl)(f, u, cu, v, cv, invRho, scale, samples, n, h, S, T, slope);
}

}  // namespace regolith::terrain::simd
#endif  // HWY_ONCE
