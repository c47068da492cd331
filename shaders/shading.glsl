// The full look (kLook = 1), included by raymarch.glsl after the march: sky and aerial
// perspective from the atmosphere's LUTs (shaders/atmosphere.h), sun light with terrain shadows,
// sky light, materials from rules, water, and the display transform (exposure was folded into the
// sun's illuminance on the CPU; AgX, sRGB, dither). docs/look.md describes each part. Every choice
// a scene does not need is a specialization constant, so its code is not compiled.
#ifndef REGOLITH_SHADING_GLSL
#define REGOLITH_SHADING_GLSL

#include "atmosphere_medium.glsl"
#define kAtmoFieldBands kDiffuseOrder
#include "atmosphere.h"

// The atmosphere frame: the body frame with z scaled by look.radii.z (a / c), which turns the
// ellipsoid into the sphere the LUTs assume (heights change by at most the flattening, 0.3 %).
vec3 toAtmosphere(vec3 X) { return vec3(X.xy, X.z * look.radii.z); }

// The light scattered towards the camera along the view ray up to atmosphere-frame distance tEnd
// (tEnd < 0: the whole ray), times the sun; T the ray's transmittance. From the view volume
// (atmosphere_view.comp): the pixel's own depth in its own segment, u = sqrt((t - t0) / (t1 - t0)),
// is slice coordinate u K; bilinear across columns, linear between the two slices around it.
vec3 inScattered(vec2 at, vec3 cA, vec3 dA, float tEnd, vec3 sA, out vec3 T) {
  T = vec3(1.0);
  float t0, t1;
  bool onGround;
  if (!viewSegment(cA, dA, t0, t1, onGround)) return vec3(0.0);
  float t = tEnd >= 0.0 ? clamp(tEnd, t0, t1) : t1;
  // Near the horizon and the limb the columns around the pixel end on the ground sphere and
  // off it by turns, or their segments' lengths change fast: there the pixel integrates its own
  // ray (a thin band: few vectors pay for it).
  float ownGround = onGround ? 1.0 : 0.0;
  vec2 uvc = at / (vec2(textureSize(viewInscatter, 0).xy) * float(kViewColumnPixels));
  float around = textureLod(viewInscatter, vec3(uvc, 0.0), 0.0).a;
  float lengthAround = textureLod(viewTransmittance, vec3(uvc, 0.0), 0.0).a;
  // A sky ray that grazes the ground sphere (grazingRay) gathers light that grows exponentially
  // as its lowest point sinks, which the columns' bilinear mix overshoots by orders of magnitude:
  // seen from orbit, a line of bright slivers along the limb. Such a ray, and every pixel next to
  // a column whose ray grazes, integrates itself.
  float grazingAround = textureLod(viewInscatter, vec3(uvc, 1.0), 0.0).a;
  if ((tEnd < 0.0 && grazingRay(cA, dA, t0, t1, onGround)) || grazingAround > 0.0 ||
      abs(around - ownGround) > 1e-3 || abs(lengthAround - (t1 - t0)) > 0.05 * (t1 - t0))
    return integrateScattering(cA + dA * t0, dA, t - t0, sA, kViewSamples, false, T) * look.sun.xyz;
  float u = sqrt(clamp((t - t0) / max(t1 - t0, 1e-6), 0.0, 1.0));
  vec2 uv = uvc;
  float z = u * float(kViewSlices) - 1.0;  // layer k holds the end of slice k, at u = (k + 1) / K
  float k0 = floor(z), f = z - k0;
  int a = int(k0), b = a + 1;
  vec3 L0 = a >= 0 ? textureLod(viewInscatter, vec3(uv, float(a)), 0.0).rgb : vec3(0.0);
  vec3 T0 = a >= 0 ? textureLod(viewTransmittance, vec3(uv, float(a)), 0.0).rgb : vec3(1.0);
  int bb = min(b, kViewSlices - 1);
  vec3 L1 = textureLod(viewInscatter, vec3(uv, float(bb)), 0.0).rgb;
  vec3 T1 = textureLod(viewTransmittance, vec3(uv, float(bb)), 0.0).rgb;
  T = mix(T0, T1, f);
  return mix(L0, L1, f) * look.sun.xyz;
}

// A soft band [lo, hi] with fade f (terrain/look.hpp, MaterialRule).
float ramp(float x, float e, float f) {
  float u = clamp((x - e) / (2.0 * max(f, 1e-3)) + 0.5, 0.0, 1.0);
  return u * u * (3.0 - 2.0 * u);
}
float band(float x, float lo, float hi, float f) { return ramp(x, lo, f) * (1.0 - ramp(x, hi, f)); }
// A band over an angle in [0, 90] degrees (slope, |latitude|): an edge at the end of the range
// is open, so the equator, the poles and flat ground get the whole weight, not half of it.
float angleBand(float x, float lo, float hi, float f) {
  return (lo <= 0.0 ? 1.0 : ramp(x, lo, f)) * (hi >= 90.0 ? 1.0 : 1.0 - ramp(x, hi, f));
}

// Value noise in [-1, 1], two octaves, each faded out where its cell is under two pixel
// footprints (fp: the footprint in cells of the first octave), so it never aliases.
float hashCell(ivec3 c) {
  uint h = uint(c.x) * 0x8da6b343u ^ uint(c.y) * 0xd8163841u ^ uint(c.z) * 0xcb1ab31fu;
  h ^= h >> 13;
  h *= 0x5bd1e995u;
  h ^= h >> 15;
  return float(h & 0xffffffu) * (2.0 / 16777215.0) - 1.0;
}
float valueNoise(vec3 q) {
  vec3 fl = floor(q);
  ivec3 i = ivec3(fl);
  vec3 f = q - fl;
  f = f * f * (3.0 - 2.0 * f);
  float a = mix(hashCell(i), hashCell(i + ivec3(1, 0, 0)), f.x);
  float b = mix(hashCell(i + ivec3(0, 1, 0)), hashCell(i + ivec3(1, 1, 0)), f.x);
  float c = mix(hashCell(i + ivec3(0, 0, 1)), hashCell(i + ivec3(1, 0, 1)), f.x);
  float e = mix(hashCell(i + ivec3(0, 1, 1)), hashCell(i + ivec3(1, 1, 1)), f.x);
  return mix(mix(a, b, f.y), mix(c, e, f.y), f.z);
}
float bandNoise(vec3 q, float fp) {
  float n = 0.0, amp = 0.5, norm = 0.0;
  for (int k = 0; k < 2; ++k) {
    float keep = clamp(1.5 - 2.0 * fp, 0.0, 1.0);  // cells of 1/fp footprints: fade below 2
    n += amp * keep * valueNoise(q);
    norm += amp;
    q = q * 2.03 + vec3(17.1, 5.3, 11.7);
    fp *= 2.03;
    amp *= 0.5;
  }
  return n / norm;
}

// The rules of the look buffer, laid over a neutral grey in order. dh: the height change across
// one pixel, which widens the height fade (material boundaries are filtered over the footprint).
vec3 materialAt(float hSea, float slopeDeg, float absLat, vec3 X, float footprint, float dh, out float rough) {
  vec3 albedo = vec3(0.3);
  rough = 0.8;
  float sinLat = sin(radians(absLat));
  // The noise of each distinct wavelength once, not once per rule (both sides of the rules'
  // noise-or-not test run here): the same function of the same arguments, so the same values.
  vec4 slot = vec4(0.0), W = look.noiseWavelengths;
  if (kMaterialNoises >= 1 && kMaterialNoises <= 4)
    for (int j = 0; j < kMaterialNoises; ++j) slot[j] = bandNoise(X / W[j], footprint / W[j]);
  for (int i = 0; i < kMaterials; ++i) {
    vec4 A = look.materials[i].albedo, Hb = look.materials[i].height, Sb = look.materials[i].slope,
         Lb = look.materials[i].latitude;
    float nz = 0.0;
    if (kMaterialNoises == 5) {
      nz = Sb.w > 0.0 ? Sb.w * bandNoise(X / Lb.w, footprint / Lb.w) : 0.0;
    } else if (kMaterialNoises > 0) {
      float n = Lb.w == W.x ? slot.x : Lb.w == W.y ? slot.y : Lb.w == W.z ? slot.z : slot.w;
      nz = Sb.w > 0.0 ? Sb.w * n : 0.0;
    }
    float h = hSea + Hb.w * sinLat + nz;
    float fh = sqrt(Hb.z * Hb.z + dh * dh);
    float wgt = band(h, Hb.x, Hb.y, fh) * angleBand(slopeDeg, Sb.x, Sb.y, Sb.z) * angleBand(absLat, Lb.x, Lb.y, Lb.z);
    albedo = mix(albedo, A.xyz, wgt);
    rough = mix(rough, A.w, wgt);
  }
  return albedo;
}

// GGX (Trowbridge-Reitz) with Smith-Schlick visibility and Schlick's Fresnel: the specular
// radiance per unit irradiance E cos(theta_l) from direction L, seen from V.
float ggxSpecular(vec3 N, vec3 V, vec3 L, float rough, float F0) {
  vec3 Hh = normalize(L + V);
  float nl = max(dot(N, L), 0.0), nv = max(dot(N, V), 1e-3), nh = max(dot(N, Hh), 0.0);
  float a = max(rough * rough, 1e-3), a2 = a * a;
  float den = nh * nh * (a2 - 1.0) + 1.0;
  float D = a2 / (kAtmoPi * den * den);
  float k = a * 0.5;
  float Vis = 1.0 / ((nl * (1.0 - k) + k) * (nv * (1.0 - k) + k));
  // Schlick's grazing rise damped by the roughness (rough ground, soil and vegetation, shadows and
  // masks its own microfacets far more than GGX's Smith term allows; water keeps its rise).
  float F = F0 + (max(1.0 - rough, F0) - F0) * pow(1.0 - max(dot(Hh, V), 0.0), 5.0);
  return D * Vis * F * 0.25 * nl;
}

// The radiance reaching the camera through pixel px (exposed: the sun's illuminance carries the
// exposure): the sky where the ray missed, the shaded surface seen through the air where it hit.
vec3 shadeFull(vec2 at, vec3 d, bool hit, bool inside, float t, Under kept, inout vec4 auxv) {
  if (kAtmosphere != 0) loadMedium();
  vec3 C = frame.camDir.xyz * frame.camDir.w;
  vec3 L = frame.sun.xyz;
  vec3 sA = normalize(L * vec3(1.0, 1.0, look.radii.z));
  vec3 cA = toAtmosphere(C);
  vec3 dA = d * vec3(1.0, 1.0, look.radii.z);
  float dScale = length(dA);
  dA /= dScale;
  if (inside) {
    auxv = vec4(-d, 0.0);
    return vec3(0.0);
  }
  // Lavapipe runs both sides of a branch (docs/performance.md), so the sky and the surface share
  // one lookup of the air along the ray, at the end.
  vec3 colour = vec3(0.0);
  if (hit) {
  vec3 w, gradS;
  float hRel, hSea;
  bool sea;
  surfaceAt(mreal(t), kept, w, hRel, hSea, gradS, sea);
  vec3 X = C + t * d;
  vec3 V = -d;
  vec3 up = w;
  vec3 nLand = radialNormal(w, frame.body.x + hRel, gradS);
  vec3 nSea = normalize(w * vec3(1.0, 1.0, 1.0 + frame.seaK.y));
  vec3 N = sea ? nSea : nLand;
  auxv = vec4(N, t);

  // The light at the point: the sun through the air (0 behind the planet) and the sky.
  vec3 XA = toAtmosphere(X);
  float rA = length(XA), muS = dot(XA, sA) / rA;
  vec3 Esun = look.sun.xyz;
  vec3 Esky = look.sun.xyz * look.misc.y;  // airless: a faint fill, so shadows keep their shape
  if (kAtmosphere != 0) {
    Esun *= sunTransmittance(rA, muS);
    Esky = look.sun.xyz * textureLod(irradianceTex, vec3(irradianceUv(rA, muS), 0.0), 0.0).rgb;
  }
  float vis = 1.0;
#ifndef REGOLITH_DOUBLE
  if (kShadows != 0 && dot(N, L) > 0.0) vis = sunVisibility(t * d, t, L);
#endif
  // Materials: height above the sea, slope from the analytic normal, |latitude|.
  float footprint = max(t * frame.forward.w, 1e-3);
  float cosSlope = clamp(dot(nLand, up), 0.0, 1.0);
  float slopeDeg = degrees(acos(cosSlope));
  float tanSlope = sqrt(max(1.0 - cosSlope * cosSlope, 0.0)) / max(cosSlope, 1e-3);
  float absLat = degrees(asin(clamp(abs(w.z), 0.0, 1.0)));
  float rough;
  vec3 albedo = materialAt(hSea, slopeDeg, absLat, X, footprint, footprint * tanSlope, rough);
  float nlLand = max(dot(nLand, L), 0.0);
  float skyLand = 0.5 + 0.5 * dot(nLand, up);
  vec3 land = albedo / kAtmoPi * (Esun * nlLand * vis + Esky * skyLand) +
              Esun * vis * ggxSpecular(nLand, V, L, rough, 0.04);
  colour = land;
  if (kSea != 0) {
    // Water over the sea floor: colour by depth, Fresnel reflection of the sky (its mean
    // radiance, E_sky / pi), a GGX sun glint, and a soft shoreline over shore_width of depth.
    float depth = max(-hSea, 0.0);
    vec3 body = mix(look.waterShallow.xyz, look.waterDeep.xyz, 1.0 - exp(-depth / look.waterShallow.w));
    float nv = max(dot(nSea, V), 1e-3);
    float F = 0.02 + 0.98 * pow(1.0 - nv, 5.0);
    float nlSea = max(dot(nSea, L), 0.0);
    vec3 water = (1.0 - F) * body / kAtmoPi * (Esun * nlSea * vis + Esky) + F * Esky / kAtmoPi +
                 Esun * vis * ggxSpecular(nSea, V, L, look.waterDeep.w, 0.02);
    float shore = sea ? smoothstep(0.0, max(look.waterShore.x, 1e-3), depth + 0.5 * footprint) : 0.0;
    colour = mix(land, water, shore);
  }
  }
  // The air: the sky where the ray missed; where it hit, the surface seen through the air
  // (aerial perspective) and the light the air adds.
  vec3 Tv = vec3(1.0);
  if (kAtmosphere != 0) {
    vec3 Lin = inScattered(at, cA, dA, hit ? t * dScale : -1.0, sA, Tv);
    colour = colour * Tv + Lin;
  }
  // The sun's disc, seen through the air.
  if (!hit && dot(d, L) > cos(look.sun.w)) colour += Tv * look.sun.xyz / (kAtmoPi * look.sun.w * look.sun.w);
  return colour;
}

#include "display.h"

vec3 displayEncodeLinear(vec3 c) { return srgbEncode(agxDisplay(c)); }
// Triangular dither of one 8-bit step, hashed by pixel: no banding in smooth skies.
uint packEncoded(vec3 e, ivec2 px) {
  float n = hashCell(ivec3(px, 7)) * 0.5 + hashCell(ivec3(px, 13)) * 0.5;  // in [-1, 1], triangular
  e = clamp(e + n / 255.0, 0.0, 1.0);
  bool swap = (frame.size.z & 2) != 0;
  e = swap ? e.bgr : e;
  uvec3 u = uvec3(e * 255.0 + 0.5);
  return u.x | (u.y << 8) | (u.z << 16) | (255u << 24);
}

#endif
