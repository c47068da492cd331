#version 460
// The raymarcher, camera-relative fp32 (see raymarch.glsl).
#extension GL_GOOGLE_include_directive : require
#define REGOLITH_FP32_ONLY 1
#include "raymarch.glsl"
