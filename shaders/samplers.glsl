// Reconstruction from the tile atlas, every compared method: the GLSL twin of
// terrain/src/samplers.cpp (same cell clamping, same Catmull-Rom weights, same fast-bicubic
// folding, same finite-difference step). Requires: atlas (sampler2DArray), kN, kPad defined.
#ifndef REGOLITH_SAMPLERS_GLSL
#define REGOLITH_SAMPLERS_GLSL

#include "hermite.glsl"

#define METHOD_NEAREST 0
#define METHOD_BILINEAR 1
#define METHOD_BICUBIC 2
#define METHOD_FASTBICUBIC 3
#define METHOD_HERMITE 4
#define METHOD_REFERENCE 5

const float kFdStepTexels = 0.5;

vec4 texel(int layer, int i, int j) { return texelFetch(atlas, ivec3(i + kPad, j + kPad, layer), 0); }
float texelH(int layer, int i, int j) { return texel(layer, i, j).x; }

void cellOf(float sigma, int first, int last, out int i0, out float a) {
  i0 = clamp(int(floor(sigma)), first, last);
  a = sigma - float(i0);
}

float hNearest(int layer, float x, float y) {
  int i = clamp(int(floor(x + 0.5)), -kPad, kN - 1 + kPad);
  int j = clamp(int(floor(y + 0.5)), -kPad, kN - 1 + kPad);
  return texelH(layer, i, j);
}

float hBilinear(int layer, float x, float y) {
  int i, j;
  float a, b;
  cellOf(x, -kPad, kN - 2 + kPad, i, a);
  cellOf(y, -kPad, kN - 2 + kPad, j, b);
  float h0 = mix(texelH(layer, i, j), texelH(layer, i + 1, j), a);
  float h1 = mix(texelH(layer, i, j + 1), texelH(layer, i + 1, j + 1), a);
  return mix(h0, h1, b);
}

vec4 catmullRom(float a) {
  float a2 = a * a, a3 = a2 * a;
  return vec4(-0.5 * a3 + a2 - 0.5 * a, 1.5 * a3 - 2.5 * a2 + 1.0, -1.5 * a3 + 2.0 * a2 + 0.5 * a,
              0.5 * a3 - 0.5 * a2);
}

float hBicubic(int layer, float x, float y) {
  int i, j;
  float a, b;
  cellOf(x, -kPad + 1, kN - 3 + kPad, i, a);
  cellOf(y, -kPad + 1, kN - 3 + kPad, j, b);
  vec4 wx = catmullRom(a), wy = catmullRom(b);
  // Written out row by row: a driver that does not unroll loops pays a loop's bookkeeping for
  // each of the four rows otherwise, which would be a cost of the shader, not of the method.
  vec4 r0 = vec4(texelH(layer, i - 1, j - 1), texelH(layer, i, j - 1), texelH(layer, i + 1, j - 1), texelH(layer, i + 2, j - 1));
  vec4 r1 = vec4(texelH(layer, i - 1, j), texelH(layer, i, j), texelH(layer, i + 1, j), texelH(layer, i + 2, j));
  vec4 r2 = vec4(texelH(layer, i - 1, j + 1), texelH(layer, i, j + 1), texelH(layer, i + 1, j + 1), texelH(layer, i + 2, j + 1));
  vec4 r3 = vec4(texelH(layer, i - 1, j + 2), texelH(layer, i, j + 2), texelH(layer, i + 1, j + 2), texelH(layer, i + 2, j + 2));
  return dot(wy, vec4(dot(wx, r0), dot(wx, r1), dot(wx, r2), dot(wx, r3)));
}

// Cubic B-spline weights folded into 2 bilinear taps per axis (see samplers.cpp).
void foldTaps(float a, out float g0, out float g1, out float o0, out float o1) {
  float a2 = a * a, a3 = a2 * a, m = 1.0 - a;
  float w0 = m * m * m / 6.0, w1 = (3.0 * a3 - 6.0 * a2 + 4.0) / 6.0;
  float w2 = (-3.0 * a3 + 3.0 * a2 + 3.0 * a + 1.0) / 6.0, w3 = a3 / 6.0;
  g0 = w0 + w1;
  g1 = w2 + w3;
  o0 = w1 / g0;
  o1 = w3 / g1;
}

float hFastBicubic(int layer, float x, float y) {
  int i, j;
  float a, b, gx0, gx1, ox0, ox1, gy0, gy1, oy0, oy1;
  cellOf(x, -kPad + 1, kN - 3 + kPad, i, a);
  cellOf(y, -kPad + 1, kN - 3 + kPad, j, b);
  foldTaps(a, gx0, gx1, ox0, ox1);
  foldTaps(b, gy0, gy1, oy0, oy1);
  float x0 = float(i - 1) + ox0, x1 = float(i + 1) + ox1;
  float y0 = float(j - 1) + oy0, y1 = float(j + 1) + oy1;
  return gy0 * (gx0 * hBilinear(layer, x0, y0) + gx1 * hBilinear(layer, x1, y0)) +
         gy1 * (gx0 * hBilinear(layer, x0, y1) + gx1 * hBilinear(layer, x1, y1));
}

vec3 hHermite(int layer, float x, float y) {
  int i, j;
  float a, b;
  cellOf(x, -kPad, kN - 2 + kPad, i, a);
  cellOf(y, -kPad, kN - 2 + kPad, j, b);
  return hermiteBlend(texel(layer, i, j), texel(layer, i + 1, j), texel(layer, i, j + 1),
                      texel(layer, i + 1, j + 1), a, b);
}

// Height relative to the tile reference at tile-local (s, t) in [0, 1] with the chosen method.
float tileValue(int method, int layer, vec2 st) {
  float x = st.x * float(kN - 1), y = st.y * float(kN - 1);
  if (method == METHOD_HERMITE) return hHermite(layer, x, y).x;
  if (method == METHOD_NEAREST) return hNearest(layer, x, y);
  if (method == METHOD_BILINEAR) return hBilinear(layer, x, y);
  if (method == METHOD_BICUBIC) return hBicubic(layer, x, y);
  return hFastBicubic(layer, x, y);
}

// (value, dh/ds, dh/dt): analytic for Hermite, central differences of the method otherwise.
vec3 tileValueGrad(int method, int layer, vec2 st) {
  float n1 = float(kN - 1);
  float x = st.x * n1, y = st.y * n1;
  if (method == METHOD_HERMITE) {
    vec3 r = hHermite(layer, x, y);
    return vec3(r.x, r.y * n1, r.z * n1);
  }
  float e = kFdStepTexels;
  float v = tileValue(method, layer, st);
  float hs = (tileValue(method, layer, vec2((x + e) / n1, st.y)) -
              tileValue(method, layer, vec2((x - e) / n1, st.y))) / (2.0 * e) * n1;
  float ht = (tileValue(method, layer, vec2(st.x, (y + e) / n1)) -
              tileValue(method, layer, vec2(st.x, (y - e) / n1))) / (2.0 * e) * n1;
  return vec3(v, hs, ht);
}

#endif
