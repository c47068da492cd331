#pragma once
// The bicubic Hermite blend of a 2x2 footprint (docs/math.md section 6). One
// definition for every CPU path; shaders/hermite.glsl is its line-by-line GLSL twin.
//
// Corner data p[a][b] = (H, S, T, X) at node (i0 + a, j0 + b), in stored (texel) units:
// S = d h_s, T = d h_t, X = d^2 h_st. (alpha, beta) in [0, 1] within the cell.
// Returns the value and the derivatives with respect to alpha and beta (texel units):
// h_s = dAlpha / d, h_t = dBeta / d.
namespace regolith::terrain {

template <class T>
struct HermiteResult {
  T value, dAlpha, dBeta;
};

template <class T>
struct HermiteBasis {
  T v0, v1, w0, w1;      // value weights h00, h01; slope weights h10, h11
  T dv0, dv1, dw0, dw1;  // their derivatives
  explicit HermiteBasis(T a) {
    const T a2 = a * a, a3 = a2 * a;
    v0 = T(2) * a3 - T(3) * a2 + T(1);
    v1 = T(-2) * a3 + T(3) * a2;
    w0 = a3 - T(2) * a2 + a;
    w1 = a3 - a2;
    dv0 = T(6) * a2 - T(6) * a;
    dv1 = -dv0;
    dw0 = T(3) * a2 - T(4) * a + T(1);
    dw1 = T(3) * a2 - T(2) * a;
  }
};

// C is any type with members x, y, z, w (H, S, T, X) convertible to T.
template <class T, class C>
HermiteResult<T> hermiteBlend(const C& p00, const C& p10, const C& p01, const C& p11, T alpha,
                              T beta) {
  const HermiteBasis<T> a(alpha), b(beta);
  // Per corner: value V_a V_b, S-slope W_a V_b, T-slope V_a W_b, twist W_a W_b.
  auto corner = [](const C& p, T va, T wa, T vb, T wb) {
    return T(p.x) * va * vb + T(p.y) * wa * vb + T(p.z) * va * wb + T(p.w) * wa * wb;
  };
  HermiteResult<T> r;
  r.value = corner(p00, a.v0, a.w0, b.v0, b.w0) + corner(p10, a.v1, a.w1, b.v0, b.w0) +
            corner(p01, a.v0, a.w0, b.v1, b.w1) + corner(p11, a.v1, a.w1, b.v1, b.w1);
  r.dAlpha = corner(p00, a.dv0, a.dw0, b.v0, b.w0) + corner(p10, a.dv1, a.dw1, b.v0, b.w0) +
             corner(p01, a.dv0, a.dw0, b.v1, b.w1) + corner(p11, a.dv1, a.dw1, b.v1, b.w1);
  r.dBeta = corner(p00, a.v0, a.w0, b.dv0, b.dw0) + corner(p10, a.v1, a.w1, b.dv0, b.dw0) +
            corner(p01, a.v0, a.w0, b.dv1, b.dw1) + corner(p11, a.v1, a.w1, b.dv1, b.dw1);
  return r;
}

}  // namespace regolith::terrain
