// Gradient noise in GLSL: the twin of terrain/src/noise.cpp and noise_simd.cpp. The lattice
// point is split in double (int64 cell as low/high 32-bit words, offset in [0, 1]) before any
// float arithmetic, with the identical hash and gradient table, so GPU and CPU agree to float
// rounding (tests/gpu: GLSL noise against the C++ reference).
#ifndef REGOLITH_NOISE_GLSL
#define REGOLITH_NOISE_GLSL

const uint kPrimeX = 501125321u, kPrimeY = 1136930381u, kPrimeZ = 1720413743u;
const uint kHiX = 0x9E3779B1u, kHiY = 0x85EBCA77u, kHiZ = 0xC2B2AE3Du, kMix = 0x27d4eb2du;

struct Cell {
  uvec3 lo, hi;  // low and high 32-bit words of the int64 cell
};

Cell cellOf(dvec3 c) {  // c: integer-valued doubles
  dvec3 hiD = floor(c * (1.0 / 4294967296.0));
  dvec3 loD = c - hiD * 4294967296.0;
  Cell r;
  r.lo = uvec3(loD);
  r.hi = uvec3(ivec3(hiD));
  return r;
}

// The cell offset by o in {0, 1}^3 (carry from the low into the high word).
Cell cellPlus(Cell c, uvec3 o) {
  Cell r;
  r.lo = c.lo + o;
  r.hi = c.hi + uvec3(equal(r.lo, uvec3(0u))) * o;
  return r;
}

uint latticeHash(uint seed, Cell c) {
  uint h = seed ^ (c.lo.x * kPrimeX) ^ (c.lo.y * kPrimeY) ^ (c.lo.z * kPrimeZ) ^
           (c.hi.x * kHiX) ^ (c.hi.y * kHiY) ^ (c.hi.z * kHiZ);
  return h * kMix;
}

vec3 gradientOf(uint h) {
  uint i = h >> 28;
  const float gx[16] = float[16](1, -1, 1, -1, 1, -1, 1, -1, 0, 0, 0, 0, 1, -1, 0, 0);
  const float gy[16] = float[16](1, 1, -1, -1, 0, 0, 0, 0, 1, -1, 1, -1, 1, 1, -1, -1);
  const float gz[16] = float[16](0, 0, 0, 0, 1, 1, -1, -1, 1, 1, -1, -1, 0, 0, 1, -1);
  return vec3(gx[i], gy[i], gz[i]);
}

// Perlin noise value and gradient (d/dp) at lattice point p.
vec4 perlinGrad(uint seed, dvec3 p) {
  dvec3 c = floor(p);
  vec3 f = vec3(p - c);
  Cell cell = cellOf(c);
  vec3 u = f * f * f * (f * (f * 6.0 - 15.0) + 10.0);
  vec3 du = 30.0 * f * f * (f * (f - 2.0) + 1.0);
  float value = 0.0;
  vec3 grad = vec3(0.0);
  for (int k = 0; k < 8; ++k) {
    uvec3 o = uvec3(k & 1, (k >> 1) & 1, (k >> 2) & 1);
    vec3 g = gradientOf(latticeHash(seed, cellPlus(cell, o)));
    vec3 d = f - vec3(o);
    float v = dot(g, d);
    vec3 a = mix(1.0 - u, u, vec3(o));
    vec3 da = mix(-du, du, vec3(o));
    float W = a.x * a.y * a.z;
    value += W * v;
    grad += vec3(da.x * a.y * a.z, a.x * da.y * a.z, a.x * a.y * da.z) * v + W * g;
  }
  return vec4(value, grad);
}

// Perlin noise value and gradient (returned) and Hessian (hess), for eroded fBm (noise.cpp
// perlinHess: n = sum_c W_c v_c, W_c the product of the fades, v_c = g_c . (f - c)).
vec4 perlinHess(uint seed, dvec3 p, out mat3 hess) {
  dvec3 c = floor(p);
  vec3 f = vec3(p - c);
  Cell cell = cellOf(c);
  vec3 u = f * f * f * (f * (f * 6.0 - 15.0) + 10.0);
  vec3 du = 30.0 * f * f * (f * (f - 2.0) + 1.0);
  vec3 ddu = 60.0 * f * (f * (2.0 * f - 3.0) + 1.0);
  float value = 0.0;
  vec3 grad = vec3(0.0);
  hess = mat3(0.0);
  for (int k = 0; k < 8; ++k) {
    uvec3 o = uvec3(k & 1, (k >> 1) & 1, (k >> 2) & 1);
    vec3 g = gradientOf(latticeHash(seed, cellPlus(cell, o)));
    vec3 d = f - vec3(o);
    float v = dot(g, d);
    vec3 a = mix(1.0 - u, u, vec3(o));
    vec3 da = mix(-du, du, vec3(o));
    vec3 dda = mix(-ddu, ddu, vec3(o));
    float W = a.x * a.y * a.z;
    vec3 dW = vec3(da.x * a.y * a.z, a.x * da.y * a.z, a.x * a.y * da.z);
    value += W * v;
    grad += dW * v + W * g;
    // ddW: the diagonal from the second fade derivatives, off the diagonal from two first ones.
    mat3 ddW = mat3(dda.x * a.y * a.z, da.x * da.y * a.z, da.x * a.y * da.z,
                    da.x * da.y * a.z, a.x * dda.y * a.z, a.x * da.y * da.z,
                    da.x * a.y * da.z, a.x * da.y * da.z, a.x * a.y * dda.z);
    hess += ddW * v + outerProduct(dW, g) + outerProduct(g, dW);
  }
  return vec4(value, grad);
}

// Simplex noise value and gradient; the skewed cell split keeps precision at |p| ~ 1e9
// (noise.cpp simplexSplit).
vec4 simplexGrad(uint seed, dvec3 p) {
  double s = (p.x + p.y + p.z) * (1.0 / 3.0);
  dvec3 ci = floor(p + s);
  double sum = ci.x + ci.y + ci.z;
  double q = floor(sum / 6.0);
  double r = sum - 6.0 * q;
  vec3 d0 = vec3((p - (ci - q)) + r / 6.0);
  Cell cell = cellOf(ci);
  uvec3 i1, i2;
  if (d0.x >= d0.y) {
    if (d0.y >= d0.z) { i1 = uvec3(1, 0, 0); i2 = uvec3(1, 1, 0); }
    else if (d0.x >= d0.z) { i1 = uvec3(1, 0, 0); i2 = uvec3(1, 0, 1); }
    else { i1 = uvec3(0, 0, 1); i2 = uvec3(1, 0, 1); }
  } else {
    if (d0.y < d0.z) { i1 = uvec3(0, 0, 1); i2 = uvec3(0, 1, 1); }
    else if (d0.x < d0.z) { i1 = uvec3(0, 1, 0); i2 = uvec3(0, 1, 1); }
    else { i1 = uvec3(0, 1, 0); i2 = uvec3(1, 1, 0); }
  }
  float value = 0.0;
  vec3 grad = vec3(0.0);
  for (int k = 0; k < 4; ++k) {
    uvec3 o = k == 0 ? uvec3(0) : k == 1 ? i1 : k == 2 ? i2 : uvec3(1);
    vec3 d = d0 - vec3(o) + float(k) * (1.0 / 6.0);
    float t = 0.5 - dot(d, d);
    if (t <= 0.0) continue;
    vec3 g = gradientOf(latticeHash(seed, cellPlus(cell, o)));
    float gd = dot(g, d);
    float t2 = t * t;
    value += t2 * t2 * gd;
    grad += -8.0 * t2 * t * gd * d + t2 * t2 * g;
  }
  return vec4(value, grad) * 70.0;
}

float smoothAbs(float n) { return sqrt(n * n + 1e-4) - 0.01; }
float smoothAbsSlope(float n) { return n / sqrt(n * n + 1e-4); }
// The septic smoothstep (terrain/src/layers/common.hpp smoothStep7): C3 masks and crater profiles.
float smoothStep7(float t) { float t2 = t * t; return t2 * t2 * (35.0 + t * (-84.0 + t * (70.0 - 20.0 * t))); }

#endif
