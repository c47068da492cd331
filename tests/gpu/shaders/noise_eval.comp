#version 460
// Evaluates shaders/noise.glsl at lattice points given in double, for the GLSL-vs-C++ test.
#extension GL_GOOGLE_include_directive : require
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer In { dvec4 points[]; };   // xyz: p, w: seed
layout(std430, binding = 1) writeonly buffer Out { vec4 results[]; }; // perlin (value, grad)
layout(std430, binding = 2) writeonly buffer Out2 { vec4 results2[]; }; // simplex
layout(std430, binding = 3) writeonly buffer Out3 { vec4 results3[]; }; // perlinHess: value, grad, Hessian rows
layout(push_constant) uniform Push { uint count; } pc;
#include "noise.glsl"
void main() {
  uint i = gl_GlobalInvocationID.x;
  if (i >= pc.count) return;
  dvec4 p = points[i];
  results[i] = perlinGrad(uint(p.w), p.xyz);
  results2[i] = simplexGrad(uint(p.w), p.xyz);
  mat3 h;
  results3[4 * i] = perlinHess(uint(p.w), p.xyz, h);
  results3[4 * i + 1] = vec4(h[0], 0.0);
  results3[4 * i + 2] = vec4(h[1], 0.0);
  results3[4 * i + 3] = vec4(h[2], 0.0);
}
