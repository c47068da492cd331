#version 460
// Evaluates shaders/noise.glsl at lattice points given in double, for the GLSL-vs-C++ test.
#extension GL_GOOGLE_include_directive : require
layout(local_size_x = 64) in;
layout(std430, binding = 0) readonly buffer In { dvec4 points[]; };   // xyz: p, w: seed
layout(std430, binding = 1) writeonly buffer Out { vec4 results[]; }; // perlin (value, grad)
layout(std430, binding = 2) writeonly buffer Out2 { vec4 results2[]; }; // simplex
layout(push_constant) uniform Push { uint count; } pc;
#include "noise.glsl"
void main() {
  uint i = gl_GlobalInvocationID.x;
  if (i >= pc.count) return;
  dvec4 p = points[i];
  results[i] = perlinGrad(uint(p.w), p.xyz);
  results2[i] = simplexGrad(uint(p.w), p.xyz);
}
