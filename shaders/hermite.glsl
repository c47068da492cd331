// The bicubic Hermite blend of a 2x2 footprint: the GLSL twin of
// terrain/include/regolith/terrain/hermite.hpp (same weights, same corner order).
// p00..p11 = (H, S, T, X) at nodes (i0 + a, j0 + b); returns (value, d/dalpha, d/dbeta).
#ifndef REGOLITH_HERMITE_GLSL
#define REGOLITH_HERMITE_GLSL

void hermiteBasis(float a, out vec4 v, out vec4 dv) {
  // v = (h00, h01, h10, h11) value and slope weights; dv their derivatives.
  float a2 = a * a, a3 = a2 * a;
  v = vec4(2.0 * a3 - 3.0 * a2 + 1.0, -2.0 * a3 + 3.0 * a2, a3 - 2.0 * a2 + a, a3 - a2);
  float d0 = 6.0 * a2 - 6.0 * a;
  dv = vec4(d0, -d0, 3.0 * a2 - 4.0 * a + 1.0, 3.0 * a2 - 2.0 * a);
}

float hermiteCorner(vec4 p, float va, float wa, float vb, float wb) {
  return p.x * va * vb + p.y * wa * vb + p.z * va * wb + p.w * wa * wb;
}

vec3 hermiteBlend(vec4 p00, vec4 p10, vec4 p01, vec4 p11, float alpha, float beta) {
  vec4 A, dA, B, dB;
  hermiteBasis(alpha, A, dA);
  hermiteBasis(beta, B, dB);
  float value = hermiteCorner(p00, A.x, A.z, B.x, B.z) + hermiteCorner(p10, A.y, A.w, B.x, B.z) +
                hermiteCorner(p01, A.x, A.z, B.y, B.w) + hermiteCorner(p11, A.y, A.w, B.y, B.w);
  float da = hermiteCorner(p00, dA.x, dA.z, B.x, B.z) + hermiteCorner(p10, dA.y, dA.w, B.x, B.z) +
             hermiteCorner(p01, dA.x, dA.z, B.y, B.w) + hermiteCorner(p11, dA.y, dA.w, B.y, B.w);
  float db = hermiteCorner(p00, A.x, A.z, dB.x, dB.z) + hermiteCorner(p10, A.y, A.w, dB.x, dB.z) +
             hermiteCorner(p01, A.x, A.z, dB.y, dB.w) + hermiteCorner(p11, A.y, A.w, dB.y, dB.w);
  return vec3(value, da, db);
}

#endif
