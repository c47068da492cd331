#version 460
// The raymarcher with the march in double (see raymarch.glsl): the precision comparison.
#extension GL_GOOGLE_include_directive : require
#define REGOLITH_MARCH64 1
#include "raymarch.glsl"
