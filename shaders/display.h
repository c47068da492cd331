// The display transform: linear exposed radiance to display-encoded sRGB in [0, 1]. One source
// for the GPU (shading.glsl) and the CPU (regolith::engine::displayEncode), as atmosphere.h is.
#ifndef REGOLITH_DISPLAY_H
#define REGOLITH_DISPLAY_H


// AgX (Sobotka): a log2 encoding of an inset of the primaries, a sigmoid (the published
// sixth-degree fit) and the outset, then back to linear for the sRGB encoding. Chosen over ACES
// because it desaturates towards white as radiance rises instead of skewing hues: a sunlit limb,
// a bright sky and the sun's disc stay blue, white and yellow rather than turning cyan or purple.
vec3 agxDisplay(vec3 c) {
  const mat3 inset = mat3(0.842479062253094, 0.0423282422610123, 0.0423756549057051,
                          0.0784335999999992, 0.878468636469772, 0.0784336,
                          0.0792237451477643, 0.0791661274605434, 0.879142973793104);
  const mat3 outset = mat3(1.19687900512017, -0.0528968517574562, -0.0529716355144438,
                           -0.0980208811401368, 1.15190312990417, -0.0980434501171241,
                           -0.0990297440797205, -0.0989611768448433, 1.15107367264116);
  const float lo = -12.47393f, hi = 4.026069f;
  vec3 x = inset * max(c, vec3(1e-10f));
  x = clamp((log2(x) - lo) / (hi - lo), 0.0f, 1.0f);
  vec3 x2 = x * x, x4 = x2 * x2;
  x = 15.5f * x4 * x2 - 40.14f * x4 * x + 31.96f * x4 - 6.868f * x2 * x + 0.4298f * x2 + 0.1191f * x - vec3(0.00232f);
  x = outset * x;
  return pow(clamp(x, 0.0f, 1.0f), vec3(2.2f));
}
vec3 srgbEncode(vec3 c) {
  vec3 lo = 12.92f * c, hi = 1.055f * pow(c, vec3(1.0f / 2.4f)) - vec3(0.055f);
  return mix(hi, lo, step(c, vec3(0.0031308f)));
}
#endif
