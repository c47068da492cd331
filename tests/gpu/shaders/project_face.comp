#version 460
// Evaluates faceOf and projectOntoFace (shaders/cube_sphere.glsl, the renderer's own code) at a
// list of double directions, for the CPU-GPU projection agreement test.
#extension GL_GOOGLE_include_directive : require
layout(local_size_x = 64) in;
layout(constant_id = 0) const int kProjection = 1;
layout(std430, binding = 0) readonly buffer In { dvec4 dirs[]; };
layout(std430, binding = 1) writeonly buffer Out { dvec4 results[]; };  // face, U, V, |d|
layout(push_constant) uniform Push { uint count; } pc;
#include "cube_sphere.glsl"
void main() {
  uint i = gl_GlobalInvocationID.x;
  if (i >= pc.count) return;
  dvec3 d = dirs[i].xyz;
  int f = faceOf(d);
  dvec2 UV = projectOntoFace(f, d, kProjection);
  results[i] = dvec4(double(f), UV, length(d * dirs[i].w));  // w: a scale (planet radii)
}
