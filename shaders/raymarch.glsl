// The raymarcher: one invocation per pixel, included by raymarch.comp (fp32) and raymarch64.comp
// (REGOLITH_MARCH64), and by the generated reference (REGOLITH_REFERENCE).
//
// The surface is reconstructed from the tile atlas with the method chosen at pipeline creation
// (specialization constant), and the safe step is g / Lambda (docs/math.md 7) with Lambda from the
// resident tiles' slope bound. The camera is double in the body frame; how the GPU sees it:
// - fp32 (the default, no shaderFloat64 needed): every sample is a camera-relative float p = t d.
//   The altitude rho - R_ref comes from |C|^2 - R^2 (formed in double on the CPU) without
//   cancellation, and the tile address from per-face constants relative to the camera
//   (docs/math.md 2, the tile-local inverse): the face offset f - f0 is formed from p alone and added
//   to the camera's own face coordinate f0 = hi + lo, split so the integer tile index and the
//   tile-local (s, t) are exact to float rounding of quantities that are small near the camera.
// - fp64 (REGOLITH_MARCH64, and the reference): the point C + t d, its direction and its face
//   coordinates in double (the stability comparison; see docs/precision.md).

layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;

layout(constant_id = 0) const int kMethod = 4;
// constant_id 1 and 2 are unused: the tiles' N and padding come from the frame's uniforms (below),
// so one pipeline serves every N (Context shares equal pipelines; on lavapipe each compile is a
// second or two of LLVM).
layout(constant_id = 3) const int kProjection = 1;
layout(constant_id = 4) const int kSea = 0;  // 1: the world has a sea (else its code is left out)
// 1: streamed tiles with the level blend (setStreamer), 0: a fixed tile set, the deepest tile
// only (setTiles). A pipeline of its own each: the driver compiles only the path a frame takes.
layout(constant_id = 5) const int kStreamed = 0;
// The refinement after the march stops: false-position passes until the secant puts the outer end
// within kRefineWidth of the stopping tolerance of the root, at most kRefineMax (terrain::MarchRule's
// constants, passed by the renderer; Body::raycast with a MarchRule is the CPU twin).
layout(constant_id = 6) const int kRefineMax = 10;
layout(constant_id = 7) const float kRefineWidth = 0.0625;
// The look (shading.glsl; each a pipeline choice, so a scene compiles only what it uses):
// 0 the plain fixed shading (worldgen report, the golden image), 1 the full look.
layout(constant_id = 8) const int kLook = 0;
layout(constant_id = 9) const int kAtmosphere = 0;   // 1: the world has an atmosphere (LUTs bound)
layout(constant_id = 10) const int kShadows = 0;     // 1: a second march towards the sun
layout(constant_id = 11) const int kMaterials = 0;   // material rules in the look buffer
layout(constant_id = 12) const int kShadowSteps = 32;
// Supersampling passes after the march (pipelines of their own): 1 lists the edge pixels, 2 gives
// each four more rays.
layout(constant_id = 13) const int kSupersample = 0;
layout(constant_id = 14) const float kEdgeContrast = 0.08;
// 1: temporal accumulation (RenderSettings::accumulate): the display buffer keeps the running
// mean of jittered samples, and the image shows it.
layout(constant_id = 15) const int kAccumulate = 0;
// The material rules' distinct noise wavelengths (look.noiseWavelengths), each evaluated once per
// pixel: 0 none, 1-4 slots, 5 more than 4 (each rule evaluates its own).
layout(constant_id = 16) const int kMaterialNoises = 0;
// The diffuse field's SH bands that view rays read: 2 or 4 (AtmosphereDesc::diffuseOrder).
layout(constant_id = 17) const int kDiffuseOrder = 4;
const float kShadowRelax = 1.5;

#include "gpu_types.h"

layout(std140, binding = 0) uniform Frame { FrameParams frame; };
#define kN int(frame.tileParams.x)
#define kPad int(frame.tileParams.y)
layout(binding = 1) uniform sampler2DArray atlas;
layout(std430, binding = 2) readonly buffer Tiles { TileInfo tiles[]; };
layout(std430, binding = 3) readonly buffer Pages { PageNode nodes[]; };
layout(std430, binding = 4) writeonly buffer Color { uint color[]; };
layout(std430, binding = 5) writeonly buffer Aux { vec4 aux[]; };   // normal.xyz, distance
layout(std430, binding = 6) writeonly buffer Steps { uint steps[]; };
layout(std140, binding = 7) uniform Look { LookParams look; };
layout(binding = 8) uniform sampler2DArray transmittanceTex;
layout(binding = 9) uniform sampler2DArray multiScatteringTex;
layout(binding = 10) uniform sampler2DArray irradianceTex;
layout(binding = 11) uniform sampler2DArray viewInscatter;      // the view volume (atmosphere_view.comp)
layout(binding = 12) uniform sampler2DArray viewTransmittance;
layout(std430, binding = 13) writeonly buffer Radiance { vec4 radiance[]; };  // linear, before the display transform
layout(std430, binding = 14) buffer Display { vec4 display[]; };  // the first pass's display colour (supersampling)
layout(std430, binding = 15) buffer Edges { uint edges[]; };     // [0]: count, then the edge pixels

#include "cube_sphere.glsl"
#include "samplers.glsl"

#if defined(REGOLITH_MARCH64) || defined(REGOLITH_REFERENCE)
#define REGOLITH_DOUBLE 1
#define mreal double
#else
#define mreal float
#endif

// Streamed tiles: the level blend of terrain/streaming.hpp (ResidentSurface::sample is the CPU
// twin). Every page-table node holds a tile (the selection is ancestor-closed). Each march's
// findBlend walks its own addresses to the deepest tile at or above ceil(lambda) (gUpper) and its
// parent (gLower), kept between steps; blendOfWalk turns that walk into the blend.
struct Blend {
  int upper, lower;  // atlas layers of levels Lr and Lr - 1 (lower = -1 when a = 1)
  int upperLevel;
  float a;           // weight of the upper level
};
int gUpper = -1, gLower = -1, gNode = -1;
Blend blendOfWalk(float lambda, int Lr) {  // Lr: gUpper's level
  Blend B;
  float fade = Lr == 0 ? 1.0 : tiles[gUpper].extra.x;
  float l = min(lambda, float(Lr - 1) + fade);
  float u = clamp(l - float(Lr - 1), 0.0, 1.0);
  float b = frame.lod.z;
  float x = clamp((u - b) / (1.0 - b), 0.0, 1.0);
  B.a = Lr == 0 ? 1.0 : x * x * (3.0 - 2.0 * x);
  B.upper = gUpper;
  B.lower = B.a < 1.0 ? gLower : -1;
  B.upperLevel = Lr;
  return B;
}

#ifdef REGOLITH_DOUBLE
// |X| and X / |X| to double precision: one Newton step on the square root, so a device whose
// double sqrt is only float-accurate (llvmpipe: 1e-7 relative, 0.3 m at the Earth's radius)
// still gives the radius to the double ulp.
double len64(dvec3 X) {
  double q = dot(X, X);
  double r = sqrt(q);
  return r > 0.0 ? 0.5 * (r + q / r) : 0.0;
}
dvec3 unit64(dvec3 X) { return X / len64(X); }

struct Lookup {
  int layer;
  int face;
  vec2 UV;
  vec2 st;
  int level;
};

// Walk the face's quadtree to the deepest resident tile containing w.
// The last tile found by this invocation: consecutive march steps mostly stay in one tile, and
// the resident set is a quadtree cut (one tile covers each point), so a hit skips the walk.
int gLastLayer = -1;

Lookup findTile(dvec3 w) {
  Lookup L;
  L.face = faceOf(w);
  dvec2 UV = clamp(projectOntoFace(L.face, w, kProjection), dvec2(-1.0), dvec2(1.0));
  L.UV = vec2(UV);
  if (gLastLayer >= 0) {
    ivec4 k = tiles[gLastLayer].key;
    if (k.x == L.face) {
      dvec2 local = (UV + 1.0) * 0.5 * double(1 << k.y) - dvec2(k.zw);
      if (all(greaterThanEqual(local, dvec2(0.0))) && all(lessThanEqual(local, dvec2(1.0)))) {
        L.layer = gLastLayer;
        L.level = k.y;
        L.st = vec2(local);
        return L;
      }
    }
  }
  int node = L.face;
  L.layer = nodes[node].tile.x;
  dvec2 f = (UV + 1.0) * 0.5;  // [0, 1] across the face
  for (int level = 0; level < 28; ++level) {
    dvec2 g = f * double(1 << (level + 1));
    ivec2 q = ivec2(min(g, dvec2(double((1 << (level + 1)) - 1)))) & 1;
    int c = nodes[node].child[q.x + 2 * q.y];
    if (c < 0) break;
    node = c;
    if (nodes[c].tile.x >= 0) L.layer = nodes[c].tile.x;
  }
  ivec4 key = tiles[L.layer].key;
  L.level = key.y;
  dvec2 local = f * double(1 << key.y) - dvec2(key.zw);
  L.st = vec2(clamp(local, dvec2(0.0), dvec2(1.0)));
  gLastLayer = L.layer;
  return L;
}

// Streamed tiles (blendOfWalk above); the face coordinates come back in double: a float UV has
// an ulp of 6e-8, half a tile at level 24.

bool insideTile(int layer, dvec2 UV, out dvec2 local) {
  ivec4 k = tiles[layer].key;
  local = (UV + 1.0) * 0.5 * double(1 << k.y) - dvec2(k.zw);
  return all(greaterThanEqual(local, dvec2(0.0))) && all(lessThanEqual(local, dvec2(1.0)));
}

Blend findBlend(dvec3 w, double dist, out int face, out dvec2 UV) {
  face = faceOf(w);
  UV = clamp(projectOntoFace(face, w, kProjection), dvec2(-1.0), dvec2(1.0));
  float lambda = frame.lod.y - log2(max(float(dist), 1e-3));
  int target = clamp(int(ceil(lambda)), 0, 28);
  dvec2 local;
  bool cached = false;
  if (gUpper >= 0 && tiles[gUpper].key.x == face && insideTile(gUpper, UV, local)) {
    int lv = tiles[gUpper].key.y;
    ivec4 c = nodes[gNode].child;
    cached = lv == target || (lv < target && c.x < 0 && c.y < 0 && c.z < 0 && c.w < 0);
  }
  if (!cached) {
    int node = face;
    gUpper = nodes[node].tile.x;
    gLower = -1;
    dvec2 f = (UV + 1.0) * 0.5;
    for (int level = 0; level < target; ++level) {
      dvec2 g = f * double(1 << (level + 1));
      ivec2 q = ivec2(min(g, dvec2(double((1 << (level + 1)) - 1)))) & 1;
      int c = nodes[node].child[q.x + 2 * q.y];
      if (c < 0 || nodes[c].tile.x < 0) break;
      node = c;
      gLower = gUpper;
      gUpper = nodes[c].tile.x;
    }
    gNode = node;
  }
  return blendOfWalk(lambda, tiles[gUpper].key.y);
}

// Tile-local (s, t) of face coordinates, formed in double (tile-local addressing).
vec2 stIn(int layer, dvec2 UV) {
  ivec4 k = tiles[layer].key;
  dvec2 local = (UV + 1.0) * 0.5 * double(1 << k.y) - dvec2(k.zw);
  return vec2(clamp(local, dvec2(0.0), dvec2(1.0)));
}

#ifdef REGOLITH_REFERENCE
// The reference: the height graph evaluated directly (generated GLSL, reference_glsl.cpp).
#include "noise.glsl"
#include "reference_graph.glsl"
double radiusAt(dvec3 w, double dist) {
  vec3 g;
  return baseRadius(w, g) + double(heightGraph(w).x);
}
#else
// r(w) from the tiles: R_ref + heightRef + H (blended across levels when streaming).
double radiusAt(dvec3 w, double dist) {
  if (kStreamed != 0) {
    int face;
    dvec2 UV;
    Blend B = findBlend(w, dist, face, UV);
    double r = double(frame.body.x);
    double hu = double(tiles[B.upper].heights.x) + double(tileValue(kMethod, B.upper, stIn(B.upper, UV)));
    if (B.lower < 0) return r + hu;
    double hl = double(tiles[B.lower].heights.x) + double(tileValue(kMethod, B.lower, stIn(B.lower, UV)));
    return r + mix(hl, hu, double(B.a));
  }
  Lookup L = findTile(w);
  return double(frame.body.x) + double(tiles[L.layer].heights.x) +
         double(tileValue(kMethod, L.layer, L.st));
}
#endif

// grad_S r at the hit, from the same surface the march used.
vec3 surfaceGradient(dvec3 wHit, double dist) {
#ifdef REGOLITH_REFERENCE
  vec3 g0;
  baseRadius(wHit, g0);
  vec4 hg = heightGraph(wHit);
  vec3 w = vec3(wHit);
  return hg.yzw - dot(hg.yzw, w) * w + g0;
#else
  if (kStreamed != 0) {
    int face;
    dvec2 UV;
    Blend B = findBlend(wHit, dist, face, UV);
    vec3 gu = tileValueGrad(kMethod, B.upper, stIn(B.upper, UV));
    vec2 hUV = gu.yz * (float(1 << B.upperLevel) * 0.5);
    if (B.lower >= 0) {
      vec3 gl = tileValueGrad(kMethod, B.lower, stIn(B.lower, UV));
      hUV = mix(gl.yz * (float(1 << (B.upperLevel - 1)) * 0.5), hUV, B.a);
    }
    return sphereGradientFromFace(face, vec2(UV), hUV.x, hUV.y, kProjection);
  }
  Lookup Lk = findTile(wHit);
  vec3 hg = tileValueGrad(kMethod, Lk.layer, Lk.st);
  float dsdU = float(1 << Lk.level) * 0.5;  // h_U = h_s ds/dU
  return sphereGradientFromFace(Lk.face, Lk.UV, hg.y * dsdU, hg.z * dsdU, kProjection);
#endif
}


dvec3 gC, gD;  // camera and ray direction in double

// The sea's radius in direction w: the base ellipsoid raised by the sea level (semi-axes sa, sa,
// sc), r = sa / sqrt(1 + q w_z^2) with q = sa^2 / sc^2 - 1.
double seaRadius(dvec3 w) {
  double q = double(frame.seaK.y);
  return double(frame.seaK.z) / sqrt(1.0 + q * w.z * w.z);
}

// rho - r at C + t d: the altitude above the surface (the terrain, or the sea where it is
// higher), the march's g. The sea is part of the marched surface, so the land/sea decision is
// made on the same stopping tolerance as the hit.
// Also w . d there (w the unit radial direction), for the step bound along the ray.
struct Under {
  float h;
};
mreal gap(mreal t, out mreal wd, out Under u) {
  u.h = 0.0;
  dvec3 X = gC + t * gD;
  double rho = len64(X);
  dvec3 w = X / rho;
  double r = radiusAt(w, t);
  if (kSea != 0) r = max(r, seaRadius(w));
  wd = dot(w, gD);
  return rho - r;
}

// The surface under C + t d: direction, r - R_ref and grad_S r, for shading.
void surfaceAt(mreal t, Under kept, out vec3 w, out float hRel, out float hSea, out vec3 gradS, out bool sea) {
  dvec3 wd = unit64(gC + t * gD);
  double r = radiusAt(wd, t);
  sea = kSea != 0 && seaRadius(wd) > r;
  hSea = kSea != 0 ? float(r - seaRadius(wd)) : float(r - double(frame.body.x));
  hRel = float((sea ? seaRadius(wd) : r) - double(frame.body.x));
  gradS = sea ? vec3(0.0) : surfaceGradient(wd, t);
  w = vec3(wd);
}

#else  // camera-relative fp32

vec3 gD;  // ray direction

// Offset of the face coordinate f = (U + 1) / 2 of camera-relative point p on face `face` from
// the camera's reference f0 (docs/math.md 2): u - u0 = (A_s + a_s . p) / (A_m + e_m . p), with
// A = a . C formed in double on the CPU, so both terms are small near the camera.
vec2 faceOffset(int face, vec3 p) {
  // a_s = e_s - u0 e_m and a_t from the face's unit axes (selects, no table reads): e . p is exact,
  // and so is every component of a_s, so a_s . p rounds as the stored vector's would. Only the
  // per-face scalars come from the table (a gather per lane each).
  vec2 u0 = frame.faces[5 * face + 3].xy;
  float mp = dot(faceMajor(face), p), sp = dot(faceS(face), p), tp = dot(faceT(face), p);
  // The point is in front of the face (e_m . X > 0) when the face is its own; at the body's very
  // centre (X = 0) any face will do. Beyond |u| = 1e6 the point is on another face anyway.
  float den = max(frame.faces[5 * face + 2].w + mp, 1e-30);
  vec2 du = clamp(vec2(frame.faces[5 * face].w + (sp - u0.x * mp), frame.faces[5 * face + 1].w + (tp - u0.y * mp)) / den,
                  vec2(-1e6), vec2(1e6));
  if (kProjection == 1) {
    // U - U0 = (4/pi)(atan u - atan u0) with u = u0 + du: the argument of
    // (1 - i u0)(1 + i u) = (1 + u0 u) + i du, so one two-argument atan per axis, exact in every
    // quadrant (1 + u0 u <= 0 only at the far corners seen from the opposite edge), with nothing
    // to cancel near the camera where du is small.
    vec2 q = 1.0 + u0 * (u0 + du);
    du = vec2(atan(du.x, q.x), atan(du.y, q.y)) * (4.0 / kPi);
  }
  return 0.5 * du;
}

// The face holding p, and p's offset on it. The face is the major axis of X = C + p, decided on
// X to about 1e-7 m: s = hi + p rounded, its rounding error exactly (TwoSum, `precise` so the
// compiler keeps it), plus C's lo part; where two |X| components are close their difference is
// exact (Sterbenz), so the choice is the double one but for ties within that error. There the
// offset leaves the face by a rounding, which the pad covers. Straight-line code, one offset
// evaluation: the driver pays for every loop and branch on every pass of the march.
int faceAndOffset(vec3 p, out vec2 dF) {
  vec3 hi = frame.cameraHi.xyz;
  precise vec3 sx = hi + p;
  precise vec3 bv = sx - hi;
  precise vec3 ex = ((hi - (sx - bv)) + (p - bv)) + frame.cameraLo.xyz;
  vec3 sg = vec3(sx.x < 0.0 ? -1.0 : 1.0, sx.y < 0.0 ? -1.0 : 1.0, sx.z < 0.0 ? -1.0 : 1.0);
  precise vec3 aS = abs(sx);
  precise vec3 aE = sg * ex;
  precise float dxy = (aS.x - aS.y) + (aE.x - aE.y);
  precise float dxz = (aS.x - aS.z) + (aE.x - aE.z);
  precise float dyz = (aS.y - aS.z) + (aE.y - aE.z);
  int f = dxy >= 0.0 && dxz >= 0.0 ? (sg.x < 0.0 ? 1 : 0) : dyz >= 0.0 ? (sg.y < 0.0 ? 3 : 2) : (sg.z < 0.0 ? 5 : 4);
  dF = faceOffset(f, p);
  return f;
}

// A tile address at level L: the tile (x, y) and the tile-local (s, t), from f = f0 + dF with
// f0 = hi + lo. hi * 2^L is exact in float, so its integer and fraction parts are too; only the
// small terms are rounded. (s, t) may leave [0, 1] by a rounding at a face edge: the pad covers it.
struct Addr {
  int face, level;
  ivec2 xy;
  vec2 s;
};
Addr addressAt(int face, vec2 dF, int L) {
  Addr a;
  a.face = face;
  a.level = L;
  float n = float(1 << L);
  vec2 A = frame.faces[5 * face + 3].zw * n;
  vec2 ia = floor(A);
  vec2 z = (A - ia) + (frame.faces[5 * face + 4].xy + dF) * n;
  vec2 fz = floor(z);
  ivec2 xy = ivec2(ia) + ivec2(fz);
  ivec2 xc = clamp(xy, ivec2(0), ivec2((1 << L) - 1));
  a.s = (z - fz) + vec2(xy - xc);
  a.xy = xc;
  return a;
}
// (s, t) of the address in its ancestor at level l <= a.level.
vec2 stAt(Addr a, int l) {
  int sh = a.level - l;
  ivec2 x = a.xy >> sh;
  return (vec2(a.xy - (x << sh)) + a.s) / float(1 << sh);
}
vec2 faceUV(Addr a) { return (vec2(a.xy) + a.s) * (2.0 / float(1 << a.level)) - 1.0; }

// The page-table walk, kept between steps in registers: the node, its face, level and (x, y).
// Each lookup goes up from the last node to the common ancestor with the new address and down
// again (the node's parent is in the table), so a step into the neighbouring tile costs a level or
// two, not a walk from the root; a step in the same tile costs one pass.
int gNodeFace = -1, gNodeLevel = 0;
ivec2 gNodeXY = ivec2(0);

// Moves the kept node to the deepest node on the address's path at most `target` deep (target <=
// a.level). Streamed sets are ancestor-closed, so every node there holds a tile.
void walkTo(Addr a, int target) {
  if (gNodeFace != a.face) {
    gNode = a.face;
    gNodeFace = a.face;
    gNodeLevel = 0;
    gNodeXY = ivec2(0);
  }
  for (int it = 0; it < 60; ++it) {  // up and down at most 28 levels each
    bool inside = gNodeLevel <= target && all(equal(a.xy >> (a.level - min(gNodeLevel, a.level)), gNodeXY));
    ivec2 q = (a.xy >> max(a.level - 1 - gNodeLevel, 0)) & 1;
    int c = nodes[gNode].child[q.x + 2 * q.y];
    if (!inside) {
      gNode = nodes[gNode].tile.y;  // a face root always holds the address: never -1 here
      gNodeLevel -= 1;
      gNodeXY >>= 1;
    } else if (gNodeLevel < target && c >= 0) {
      gNode = c;
      gNodeLevel += 1;
      gNodeXY = 2 * gNodeXY + q;
    } else {
      break;
    }
  }
}

// A fixed tile set (setTiles): the deepest resident tile holding the address (the set need not be
// ancestor-closed: each node knows the deepest tile at or above it, and that tile's level).
int findTile(Addr a, out int lv) {
  walkTo(a, a.level);
  ivec2 t = nodes[gNode].tile.zw;
  lv = t.y;
  return t.x;
}

// Streamed tiles (blendOfWalk above): the deepest tile at or above ceil(lambda) and its parent.
Blend findBlend(Addr a, float lambda) {
  walkTo(a, a.level);
  gUpper = nodes[gNode].tile.x;
  gLower = gNodeLevel > 0 ? nodes[nodes[gNode].tile.y].tile.x : -1;
  return blendOfWalk(lambda, gNodeLevel);
}

// A tile's height reference relative to R_c = R_ref + hc (hc: the camera's own altitude, a
// float): hi - hc is exact when the two are close (Sterbenz), then the lo part of the double.
float refAboveRc(int layer) { return (tiles[layer].heights.x - frame.camAlt.y) + tiles[layer].extra.y; }

// The surface under camera-relative p: r - R_c, the face and its (U, V) there, and, when asked,
// h_U and h_V (blended across levels when streaming). For Hermite the gradient comes from the same
// four texels as the value, so the march asks for it on every step and keeps the last point's
// (no second lookup for shading); the other methods take central differences, asked for once.
struct Under {
  float h;
  int face;
  vec2 UV;
  vec2 hUV;
};
Under underPoint(vec3 p, float dist, bool wantGrad) {
  vec2 dF;
  Under u;
  u.face = faceAndOffset(p, dF);
  u.hUV = vec2(0.0);
  if (kStreamed != 0) {
    float lambda = frame.lod.y - log2(max(dist, 1e-3));
    Addr a = addressAt(u.face, dF, clamp(int(ceil(lambda)), 0, frame.levels.x));
    Blend B = findBlend(a, lambda);
    vec2 su = stAt(a, B.upperLevel);
    vec2 sl = stAt(a, max(B.upperLevel - 1, 0));
    u.UV = faceUV(a);
    if (wantGrad) {
      vec3 gu = tileValueGrad(kMethod, B.upper, su);
      u.h = refAboveRc(B.upper) + gu.x;
      u.hUV = gu.yz * (float(1 << B.upperLevel) * 0.5);
      if (B.lower >= 0) {
        vec3 gl = tileValueGrad(kMethod, B.lower, sl);
        u.h = mix(refAboveRc(B.lower) + gl.x, u.h, B.a);
        u.hUV = mix(gl.yz * (float(1 << max(B.upperLevel - 1, 0)) * 0.5), u.hUV, B.a);
      }
    } else {
      u.h = refAboveRc(B.upper) + tileValue(kMethod, B.upper, su);
      if (B.lower >= 0) u.h = mix(refAboveRc(B.lower) + tileValue(kMethod, B.lower, sl), u.h, B.a);
    }
    return u;
  }
  Addr a = addressAt(u.face, dF, frame.levels.x);
  int lv;
  int layer = findTile(a, lv);
  vec2 st = stAt(a, lv);
  u.UV = faceUV(a);
  if (wantGrad) {
    vec3 hg = tileValueGrad(kMethod, layer, st);
    u.h = refAboveRc(layer) + hg.x;
    u.hUV = hg.yz * (float(1 << lv) * 0.5);  // h_U = h_s ds/dU
  } else {
    u.h = refAboveRc(layer) + tileValue(kMethod, layer, st);
  }
  return u;
}

// The sea above R_c in the direction of X (camera-relative p plus C, coarse: the sea is smooth):
// r - R_ref = (sa - R_ref) - sa q w_z^2 / (s (1 + s)), s = sqrt(1 + q w_z^2), without cancellation.
float seaAboveRc(vec3 X) {
  float wz = X.z / max(length(X), 1e-30);
  float q = frame.seaK.y, s = sqrt(1.0 + q * wz * wz);
  return frame.seaK.x - frame.seaK.z * q * wz * wz / (s * (1.0 + s));
}

// rho - R_c at camera-relative p without cancellation: rho^2 - R_c^2 = (|C|^2 - R_c^2) + 2 C.p + p.p
// with |C|^2 - R_c^2 formed in double on the CPU (small: R_c is at the camera's altitude); every
// float term is small or carries only a relative rounding. rho itself (coarse) is only needed in
// the denominator; R_c = |C| to float rounding, so that is 0 only for a camera at the centre, at
// p = 0. Also w . d, for the step bound along the ray.
const bool kFusedGradient = kMethod == METHOD_HERMITE;
// At any camera-relative point p, with dir the direction w . dir is taken along and dist the
// distance that sets the level of detail: the march's points (p = t d) and the shadow ray's.
float gapAt(vec3 p, vec3 dir, float dist, bool wantGrad, out float wd, out Under u) {
  vec3 X = frame.camDir.xyz * frame.camDir.w + p;
  float rho = max(length(X), 1e-30);
  u = underPoint(p, dist, wantGrad);
  float h = u.h;
  if (kSea != 0) h = max(h, seaAboveRc(X));
  float Cn = frame.camDir.w;
  float num = (frame.camAlt.x + 2.0 * Cn * dot(frame.camDir.xyz, p)) + dot(p, p);
  wd = dot(X, dir) / rho;
  return num / max(rho + (frame.body.x + frame.camAlt.y), 1e-30) - h;
}
mreal gap(mreal t, out mreal wd, out Under u) { return gapAt(t * gD, gD, t, kFusedGradient, wd, u); }

// The surface under C + t d for shading: direction, r - R_ref, grad_S r, sea or land; from the
// march's own sample when it carried the gradient.
void surfaceAt(mreal t, Under kept, out vec3 w, out float hRel, out float hSea, out vec3 gradS, out bool sea) {
  vec3 p = t * gD;
  vec3 X = frame.camDir.xyz * frame.camDir.w + p;
  w = normalize(X);
  Under u = kFusedGradient ? kept : underPoint(p, t, true);
  gradS = sphereGradientFromFace(u.face, u.UV, u.hUV.x, u.hUV.y, kProjection);
  float hs = kSea != 0 ? seaAboveRc(X) : -1e30;
  sea = hs > u.h;
  hSea = kSea != 0 ? u.h - hs : u.h + frame.camAlt.y;
  hRel = (sea ? hs : u.h) + frame.camAlt.y;
}

// The sun's visibility from the camera-relative surface point pHit (distance tHit): a march
// towards the sun with the same safe step, bound along the ray and tile sampling as the view
// ray's, and a soft penumbra from the closest approach: the gap seen from the hit point, in sun
// radii (the sun's disc half covered where the shadow ray grazes the terrain). 1 lit, 0 shadowed.
float sunVisibility(vec3 pHit, float tHit, vec3 L) {
  float eps = max(tHit * frame.forward.w * frame.march.z, 1e-3);
  float lam = frame.march.x, m = frame.march.w;
  float invSun = 1.0 / max(look.sun.w, 1e-4);
  float closest = 1e30;  // the smallest gap / distance, in sun radii
  float s = 4.0 * eps;
  bool blocked = false;
  for (int i = 0; i < kShadowSteps; ++i) {
    float wd;
    Under u;
    vec3 p = pHit + s * L;
    // The value alone (no gradient), from tiles two levels coarser than the view ray's there
    // (a shadow needs the occluder's shape, not its texture).
    float g = gapAt(p, L, 4.0 * (tHit + s), false, wd, u);
    if (g < 0.0) {
      blocked = true;
      break;
    }
    closest = min(closest, g / s * invSun);
    // Above the shell, or rising away faster than any slope: nothing ahead can shade it.
    vec3 X = frame.camDir.xyz * frame.camDir.w + p;
    if (m - wd <= 0.0 || dot(X, X) > frame.body.z * frame.body.z || closest < -1.0) break;
    // Over-relaxed by kShadowRelax: a step past the safe one can only land inside the terrain
    // (then the point is shadowed, which it is) or jump a crest narrower than the excess, a
    // light leak the penumbra mostly hides; it lets the budget reach a low sun's long shadows.
    s += max(kShadowRelax * g / min(lam, max(m - wd, 1e-6)), eps);
  }
  return blocked ? 0.0 : smoothstep(-1.0, 1.0, closest);
}
#endif  // REGOLITH_DOUBLE


// The refinement is done when the outer end ta is within `width` of the root by the secant of
// the bracket's true gaps ga >= 0 > gb (so at most the bracket's width, and 0 on the surface).
bool refined(mreal ta, mreal tb, mreal ga, mreal gb, mreal width) { return ga * (tb - ta) <= width * (ga - gb); }

vec3 sky(vec3 d) {
  float s = max(dot(d, frame.sun.xyz), 0.0);
  return vec3(0.02, 0.03, 0.06) + vec3(1.0, 0.9, 0.7) * pow(s, 800.0) * 4.0;
}

vec3 terrainColour(float slope, float height, float lat) {
  vec3 soil = vec3(0.32, 0.29, 0.26), rock = vec3(0.20, 0.19, 0.185), high = vec3(0.55, 0.55, 0.58);
  vec3 c = mix(soil, rock, smoothstep(0.15, 0.45, slope));
  return mix(c, high, smoothstep(0.6, 1.0, height) * (1.0 - smoothstep(0.3, 0.6, slope)));
}

uint packColour(vec3 c) {
  c = pow(clamp(c, 0.0, 1.0), vec3(1.0 / 2.2));
  if ((frame.size.z & 2) != 0) c = c.bgr;  // BGRA swapchains
  uvec3 u = uvec3(c * 255.0 + 0.5);
  return u.x | (u.y << 8) | (u.z << 16) | (255u << 24);
}

#include "shading.glsl"

// One ray through image position at (pixels from the top-left corner): the march, then the
// shading; the linear colour (the full look's exposed radiance, or the plain shading), the aux
// values and the passes the march took.
vec3 renderSample(vec2 at, out vec4 auxv, out uint n) {
  int W = frame.size.x, H = frame.size.y;
  vec2 ndc = at / vec2(W, H) * 2.0 - 1.0;
  vec3 d = normalize(frame.forward.xyz + ndc.x * frame.right.w * frame.right.xyz -
                     ndc.y * frame.up.w * frame.up.xyz);
  gD = d;
#ifdef REGOLITH_DOUBLE
  gC = dvec3(frame.cameraHi.xyz) + dvec3(frame.cameraLo.xyz);
  gD = dvec3(d);
#endif

  // The bounding shell |X| = rmax, in float from |C|^2 - rmax^2 (formed in double on the CPU),
  // with the near root in the form that does not cancel.
  float Cn = frame.camDir.w;
  float b = Cn * dot(frame.camDir.xyz, d), c = frame.camAlt.z;
  float disc = b * b - c;
  vec3 colour = sky(d);
  auxv = vec4(0.0, 0.0, 0.0, -1.0);
  n = 0u;
  mreal t = 0.0;
  bool hit = false, inside = false;
  Under kept;  // the sample under the point the march ends on (see the loop)
  kept.h = 0.0;
  if (disc >= 0.0) {
    float sq = sqrt(disc);
    float t1 = -b + sq;
    t = mreal(max(b < 0.0 ? c / (-b + sq) : -b - sq, 0.0));
    int maxSteps = int(frame.march.y);
    if (t1 > 0.0) {
      // Over-relaxed safe steps (Keinert et al. 2014): step omega g / Lambda; when the
      // unbounding intervals of the last accepted point and the new one do not overlap, the
      // relaxed step may have jumped a crossing, so go back and take the safe step instead
      // (and stay at omega = 1 for the rest of this ray). omega = 1 is the plain safe march.
      //
      // The step bound along the ray (docs/math.md 7): g' = w.d - grad_S r . d_perp / rho, so with
      // m >= |grad_S r| / r the gap closes at most at m - w.d and opens at most at m + w.d, and
      // w.d never decreases along a straight ray (d/dt w.d = (1 - (w.d)^2) / rho). Each bound is
      // capped by Lambda = sqrt(1 + m^2). Ahead of t the closing rate is at most m - w.d(t), so
      // a grazing ray steps g / (m + sin(depression)) instead of g / Lambda, and a ray rising
      // faster than any slope (w.d >= m) can never meet the surface again: it is sky.
      mreal omega = max(mreal(frame.lod.w), 1.0);
      // (march.w < 0: the plain bound Lambda everywhere, for comparison.)
      mreal lam = mreal(frame.march.x), slopeM = mreal(frame.march.w);
      bool alongRay = slopeM >= 0.0;
      mreal tPrev = t, rPrev = 0.0, step = 0.0;
      // One gap() per iteration: the driver may run every branch of a loop body under masks, so
      // the march, the probe beyond a near hit and the refinement are phases of one loop (mode 0,
      // 1, 2), each lane in its own, with one surface evaluation per pass. Each lane evaluates
      // exactly the points a march-then-refine loop would, in the same order.
      int mode = 0, i = 0, k = 0, side = -1;
      mreal ta = t, tb = t, ga = 0.0, gb = 0.0, gaTrue = 0.0, gbTrue = 0.0, gPrev = 0.0, width = 0.0;
      for (int pass = 0; pass < maxSteps + kRefineMax + 1; ++pass) {
        // The point of this pass: the march's, the probe's, or the false-position point.
        mreal tq = mode == 0 ? t : mode == 1 ? tb : ta + ga * (tb - ta) / (ga - gb);
        mreal wd;
        Under uq;
        mreal g = gap(tq, wd, uq);
        ++n;
        bool done = false;
        if (mode == 0) {
          if (i == 0 && g < 0.0) {
            // Below the surface at the start: the camera is inside the body (a defined, dark
            // image), or the shell entry's rounding put it just under a surface at the shell.
            if (t == 0.0) inside = true;
            else hit = true;
            kept = uq;
            break;
          }
          // The new point's root-free radius behind it: g falls going back at most at the opening
          // rate m + w.d where g > 0, and rises (towards a root) at most at the closing rate m - w.d
          // where an overshoot put it below the surface.
          mreal back = alongRay ? min(lam, max(slopeM + (g >= 0.0 ? wd : -wd), 1e-6)) : lam;
          // Stop within a fraction of the pixel footprint (or on the surface to 1 mm).
          mreal eps = max(t * mreal(frame.forward.w * frame.march.z), 1e-3);
          if (i > 0 && omega > 1.0 && abs(g) / back + rPrev < step) {
            omega = 1.0;
            step = rPrev;
            t = tPrev + step;
          } else if (g < eps) {
            hit = true;
            // Refine: bracket the root (between the last point above and this one below, or
            // just beyond a point above the surface: the probe 4 g ahead), then close the bracket
            // by false position (the Illinois rule, docs/math.md 7), keeping the point on the outer side,
            // until the outer end is within kRefineWidth of the tolerance of the root.
            if (g >= 0.0) kept = uq;  // else the last accepted point's, already kept
            ta = g < 0.0 ? tPrev : t;
            ga = g < 0.0 ? gPrev : g;
            tb = g < 0.0 ? t : t + 4.0 * g;
            gb = g;
            gaTrue = ga;
            gbTrue = g;
            width = eps * kRefineWidth;
            mode = g < 0.0 ? 2 : 1;
            done = g == 0.0;
          } else if (alongRay && slopeM - wd <= 0.0) {
            break;  // rising away faster than any slope: no hit ahead
          } else {
            tPrev = t;
            gPrev = g;
            kept = uq;
            rPrev = g / (alongRay ? min(lam, slopeM - wd) : lam);
            step = omega * rPrev;
            t += step;
            if (t > t1) break;
            if (i == maxSteps - 1) {
              // Out of steps inside the shell: a ray grazing the terrain for longer than the step
              // budget. Draw the surface under the last point rather than a hole of sky.
              hit = true;
              t = tPrev;
              break;
            }
          }
          ++i;
          if (mode == 0 && i >= maxSteps) break;  // the budget spent on a relaxation roll-back
        } else if (mode == 1) {
          // The probe: no sign change within 4 g, so the point stays where it is; a bracket whose
          // secant already puts the outer end within the width of the root needs nothing more.
          mode = 2;
          gb = g;
          gbTrue = g;
          done = g >= 0.0 || refined(ta, tb, gaTrue, gbTrue, width);
        } else {
          // Illinois: when the same end moves twice, halve the other end's value.
          if (g >= 0.0) {
            ta = tq;
            kept = uq;
            ga = g;
            gaTrue = g;
            if (side == 0) gb *= 0.5;
            side = 0;
          } else {
            tb = tq;
            gb = g;
            gbTrue = g;
            if (side == 1) ga *= 0.5;
            side = 1;
          }
          ++k;
          if (k == kRefineMax || refined(ta, tb, gaTrue, gbTrue, width)) {
            t = ta;
            done = true;
          }
        }
        if (done) break;
      }
    }
    if (kLook == 0) {
      vec3 L = frame.sun.xyz;
      float ambient = frame.sun.w;
      if (inside) {
        colour = vec3(0.01);
        auxv = vec4(-d, 0.0);
      } else if (hit) {
        vec3 w, gradS;
        float hRel, hSea;
        bool sea;
        surfaceAt(t, kept, w, hRel, hSea, gradS, sea);
        if (sea) {
          // The sea: the normal of the ellipsoid (sa, sa, sc), X scaled by (1, 1, sa^2 / sc^2).
          vec3 nrm = normalize(w * vec3(1.0, 1.0, 1.0 + frame.seaK.y));
          float diff = max(dot(nrm, L), 0.0);
          float spec = pow(max(dot(reflect(-L, nrm), -d), 0.0), 120.0);
          colour = vec3(0.02, 0.08, 0.18) * (ambient + diff) + vec3(0.6) * spec;
          auxv = vec4(nrm, float(t));
        } else {
          vec3 nrm = radialNormal(w, frame.body.x + hRel, gradS);
          float slope = 1.0 - clamp(dot(nrm, w), 0.0, 1.0);
          float relief = max(frame.body.z - frame.body.x, 1e-3);
          vec3 albedo = terrainColour(sqrt(slope * 2.0), hRel / relief, 0.0);
          float diff = max(dot(nrm, L), 0.0);
          vec3 hv = normalize(L - d);
          float spec = pow(max(dot(nrm, hv), 0.0), 48.0) * 0.25;
          colour = albedo * (ambient + diff) + vec3(spec) * step(0.0, dot(nrm, L));
          auxv = vec4(nrm, float(t));
        }
      }
    }
  }
  if (kLook != 0) colour = shadeFull(at, d, disc >= 0.0 && hit, inside, float(t), kept, auxv);
  return colour;
}

void main() {
  ivec2 px = ivec2(gl_GlobalInvocationID.xy);
  int W = frame.size.x, H = frame.size.y;
  if (px.x >= W || px.y >= H) return;
  uint idx = uint(px.y * W + px.x);
  if (kSupersample == 1) {
    // Supersampling, first half (full look): a pixel whose display colour from the march differs
    // from a neighbour's by more than kEdgeContrast in some channel (a silhouette, a coast, a
    // shadow edge) goes on the edge list. The list keeps the second half's 8-lane vectors full:
    // the driver runs a vector as long as its slowest lane.
    vec3 c0 = display[idx].rgb;
    float contrast = 0.0;
    for (int k = 0; k < 4; ++k) {
      ivec2 q = clamp(px + ivec2(k == 0 ? 1 : k == 1 ? -1 : 0, k == 2 ? 1 : k == 3 ? -1 : 0), ivec2(0), ivec2(W - 1, H - 1));
      vec3 dc = abs(display[uint(q.y * W + q.x)].rgb - c0);
      contrast = max(contrast, max(dc.r, max(dc.g, dc.b)));
    }
    if (contrast > kEdgeContrast) edges[1u + atomicAdd(edges[0], 1u)] = idx;
    return;
  }
  if (kSupersample == 2) {
    // The second half: edge pixel number idx gets four more rays on a rotated grid, and the mean
    // of the five in display space.
    if (idx >= edges[0]) return;
    uint e = edges[1u + idx];
    px = ivec2(int(e % uint(W)), int(e / uint(W)));
    vec3 c0 = display[e].rgb;
    vec3 sum = c0;
    for (int k = 0; k < 4; ++k) {
      vec2 o = k == 0 ? vec2(0.375, 0.125) : k == 1 ? vec2(0.875, 0.375) : k == 2 ? vec2(0.625, 0.875) : vec2(0.125, 0.625);
      vec4 a;
      uint m;
      sum += displayEncodeLinear(renderSample(vec2(px) + o, a, m));
    }
    color[e] = packEncoded(sum * 0.2, px);
    return;
  }
  vec4 auxv;
  uint n;
  vec3 colour = renderSample(vec2(px) + 0.5 + frame.accum.xy, auxv, n);
  vec3 e = kLook != 0 ? displayEncodeLinear(colour) : colour;
  if (kAccumulate != 0) {
    // The running mean in display space (as supersampling averages), reset where the weight is
    // 1; a select, not a branch, and never a read of what a fresh image replaces.
    vec3 mean = display[idx].rgb;
    e = frame.accum.z >= 1.0 ? e : mix(mean, e, frame.accum.z);
    display[idx] = vec4(e, 1.0);
  }
  if (kLook != 0) {
    color[idx] = packEncoded(e, px);
    if (kAccumulate == 0 && (frame.size.z & 8) != 0) display[idx] = vec4(e, 1.0);
  } else {
    color[idx] = packColour(e);
  }
  if ((frame.size.z & 1) != 0) aux[idx] = auxv;
  if ((frame.size.z & 4) != 0) radiance[idx] = vec4(colour, 1.0);
  steps[idx] = n;
}
