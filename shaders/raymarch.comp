#version 460
// The raymarcher: one invocation per pixel. The camera position is double in the body frame
// (hi + lo floats); the ray is marched in double (lavapipe and desktop GPUs have fp64), the
// surface is reconstructed from the tile atlas with the method chosen at pipeline creation
// (specialization constant), and the safe step is g / Lambda (MATH.md 7) with Lambda from the
// resident tiles' slope bound.
#extension GL_GOOGLE_include_directive : require

layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;

layout(constant_id = 0) const int kMethod = 4;
layout(constant_id = 1) const int kN = 65;
layout(constant_id = 2) const int kPad = 2;
layout(constant_id = 3) const int kProjection = 1;

#include "gpu_types.h"

layout(std140, binding = 0) uniform Frame { FrameParams frame; };
layout(binding = 1) uniform sampler2DArray atlas;
layout(std430, binding = 2) readonly buffer Tiles { TileInfo tiles[]; };
layout(std430, binding = 3) readonly buffer Pages { PageNode nodes[]; };
layout(std430, binding = 4) writeonly buffer Color { uint color[]; };
layout(std430, binding = 5) writeonly buffer Aux { vec4 aux[]; };   // normal.xyz, distance
layout(std430, binding = 6) writeonly buffer Steps { uint steps[]; };

#include "cube_sphere.glsl"
#include "samplers.glsl"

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

// Streamed tiles: the level blend of terrain/streaming.hpp (ResidentSurface::sample is the CPU
// twin). Every page-table node holds a tile (the selection is ancestor-closed).
struct Blend {
  int upper, lower;  // atlas layers of levels Lr and Lr - 1 (lower = -1 when a = 1)
  int upperLevel;
  float a;           // weight of the upper level
  int face;
  dvec2 UV;          // double: a float UV has an ulp of 6e-8, half a tile at level 24
};
int gUpper = -1, gLower = -1, gNode = -1;

bool insideTile(int layer, dvec2 UV, out dvec2 local) {
  ivec4 k = tiles[layer].key;
  local = (UV + 1.0) * 0.5 * double(1 << k.y) - dvec2(k.zw);
  return all(greaterThanEqual(local, dvec2(0.0))) && all(lessThanEqual(local, dvec2(1.0)));
}

Blend findBlend(dvec3 w, double dist) {
  Blend B;
  B.face = faceOf(w);
  dvec2 UV = clamp(projectOntoFace(B.face, w, kProjection), dvec2(-1.0), dvec2(1.0));
  B.UV = UV;
  float lambda = frame.lod.y - log2(max(float(dist), 1e-3));
  int target = clamp(int(ceil(lambda)), 0, 28);
  dvec2 local;
  bool cached = false;
  if (gUpper >= 0 && tiles[gUpper].key.x == B.face && insideTile(gUpper, UV, local)) {
    int lv = tiles[gUpper].key.y;
    ivec4 c = nodes[gNode].child;
    cached = lv == target || (lv < target && c.x < 0 && c.y < 0 && c.z < 0 && c.w < 0);
  }
  if (!cached) {
    int node = B.face;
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
  int Lr = tiles[gUpper].key.y;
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
  if (frame.lod.x > 0.5) {
    Blend B = findBlend(w, dist);
    double r = double(frame.body.x);
    double hu = double(tiles[B.upper].heights.x) + double(tileValue(kMethod, B.upper, stIn(B.upper, B.UV)));
    if (B.lower < 0) return r + hu;
    double hl = double(tiles[B.lower].heights.x) + double(tileValue(kMethod, B.lower, stIn(B.lower, B.UV)));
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
  if (frame.lod.x > 0.5) {
    Blend B = findBlend(wHit, dist);
    vec3 gu = tileValueGrad(kMethod, B.upper, stIn(B.upper, B.UV));
    vec2 hUV = gu.yz * (float(1 << B.upperLevel) * 0.5);
    if (B.lower >= 0) {
      vec3 gl = tileValueGrad(kMethod, B.lower, stIn(B.lower, B.UV));
      hUV = mix(gl.yz * (float(1 << (B.upperLevel - 1)) * 0.5), hUV, B.a);
    }
    return sphereGradientFromFace(B.face, vec2(B.UV), hUV.x, hUV.y, kProjection);
  }
  Lookup Lk = findTile(wHit);
  vec3 hg = tileValueGrad(kMethod, Lk.layer, Lk.st);
  float dsdU = float(1 << Lk.level) * 0.5;  // h_U = h_s ds/dU
  return sphereGradientFromFace(Lk.face, Lk.UV, hg.y * dsdU, hg.z * dsdU, kProjection);
#endif
}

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

void main() {
  ivec2 px = ivec2(gl_GlobalInvocationID.xy);
  int W = frame.size.x, H = frame.size.y;
  if (px.x >= W || px.y >= H) return;
  uint idx = uint(px.y * W + px.x);

  vec2 ndc = (vec2(px) + 0.5) / vec2(W, H) * 2.0 - 1.0;
  vec3 d = normalize(frame.forward.xyz + ndc.x * frame.right.w * frame.right.xyz -
                     ndc.y * frame.up.w * frame.up.xyz);
  dvec3 C = dvec3(frame.cameraHi.xyz) + dvec3(frame.cameraLo.xyz);
  dvec3 dd = dvec3(d);

  double rmax = double(frame.body.z);
  double b = dot(C, dd), c = dot(C, C) - rmax * rmax;
  double disc = b * b - c;
  vec3 colour = sky(d);
  vec4 auxv = vec4(0.0, 0.0, 0.0, -1.0);
  uint n = 0u;
  if (disc >= 0.0) {
    double sq = sqrt(disc);
    double t1 = -b + sq;
    double t = max(-b - sq, 0.0);
    double lambda = double(frame.march.x);
    int maxSteps = int(frame.march.y);
    bool hit = false, inside = false;
    double rHit = 0.0;
    dvec3 wHit = dvec3(0.0);
    if (t1 > 0.0) {
      // Over-relaxed safe steps (Keinert et al. 2014): step omega g / Lambda; when the
      // unbounding intervals of the last accepted point and the new one do not overlap, the
      // relaxed step may have jumped a crossing, so go back and take the safe step instead
      // (and stay at omega = 1 for the rest of this ray). omega = 1 is the plain safe march.
      double omega = max(double(frame.lod.w), 1.0);
      double tPrev = t, rPrev = 0.0, step = 0.0;
      for (int i = 0; i < maxSteps; ++i) {
        dvec3 X = C + t * dd;
        double rho = len64(X);
        dvec3 w = rho > 0.0 ? X / rho : dd;  // at the exact centre, any direction will do
        double r = radiusAt(w, t);
        double g = rho - r;
        ++n;
        if (i == 0 && g < 0.0) {  // the camera is inside the body: a defined, dark image
          inside = true;
          break;
        }
        if (i > 0 && omega > 1.0 && abs(g) / lambda + rPrev < step) {
          omega = 1.0;
          step = rPrev;
          t = tPrev + step;
          continue;
        }
        // Stop within a fraction of the pixel footprint (or on the surface to 1 mm).
        double eps = max(t * double(frame.forward.w) * double(frame.march.z), 1e-3);
        if (g < eps) {
          hit = true;
          rHit = r;
          wHit = w;
          // Refine: bracket the root (just beyond a point above the surface, or between the
          // last point above and this one below) and bisect, keeping the point on the outer side.
          double ta = t, tb = t + 4.0 * g;
          bool bracketed = g < 0.0;
          if (bracketed) {
            ta = tPrev;
            tb = t;
          } else if (g > 0.0) {
            dvec3 Xb = C + tb * dd;
            double gb = len64(Xb) - radiusAt(unit64(Xb), tb);
            ++n;
            bracketed = gb < 0.0;
          }
          if (bracketed) {
            for (int k = 0; k < (g < 0.0 ? 10 : 6); ++k) {
              double tm = 0.5 * (ta + tb);
              dvec3 Xm = C + tm * dd;
              double gm = len64(Xm) - radiusAt(unit64(Xm), tm);
              ++n;
              if (gm >= 0.0) ta = tm; else tb = tm;
            }
            t = ta;
            dvec3 Xa = C + t * dd;
            wHit = unit64(Xa);
            rHit = radiusAt(wHit, t);
          }
          break;
        }
        tPrev = t;
        rPrev = g / lambda;
        step = omega * rPrev;
        t += step;
        if (t > t1) break;
        if (i == maxSteps - 1) {
          // Out of steps inside the shell: a ray grazing the terrain for longer than the step
          // budget. Draw the surface under the last point rather than a hole of sky.
          hit = true;
          t = tPrev;
          wHit = unit64(C + t * dd);
          rHit = radiusAt(wHit, t);
        }
      }
    }
    // The sea: the base ellipsoid (semi-axes a, a, c) raised by the sea level, drawn where it
    // is nearer than the terrain. Intersected in the frame scaled by a / c along z (a sphere).
    bool sea = false;
    double tSea = 0.0;
    dvec3 seaNormal = dvec3(0.0);
    if (frame.body.w > -1e29) {
      double sa = double(frame.shapeParams.y) + double(frame.body.w);
      double sc = double(frame.shapeParams.z) + double(frame.body.w);
      dvec3 k = dvec3(1.0, 1.0, sa / sc);
      dvec3 Cs = C * k, ds3 = dd * k;
      double A = dot(ds3, ds3), Bh = dot(Cs, ds3), Cq = dot(Cs, Cs) - sa * sa;
      double D = Bh * Bh - A * Cq;
      if (D >= 0.0) {
        double sqD = sqrt(D);
        tSea = (-Bh - sqD) / A;
        if (tSea < 0.0) tSea = (-Bh + sqD) / A;
        sea = tSea > 0.0 && (!hit || tSea < t);
        dvec3 P = C + tSea * dd;
        seaNormal = normalize(P * k * k);
      }
    }
    vec3 L = frame.sun.xyz;
    float ambient = frame.sun.w;
    if (inside) {
      colour = vec3(0.01);
      auxv = vec4(-d, 0.0);
    } else if (sea) {
      vec3 nrm = vec3(seaNormal);
      float diff = max(dot(nrm, L), 0.0);
      float spec = pow(max(dot(reflect(-L, nrm), -d), 0.0), 120.0);
      colour = vec3(0.02, 0.08, 0.18) * (ambient + diff) + vec3(0.6) * spec;
      auxv = vec4(nrm, float(tSea));
    } else if (hit) {
      vec3 w = vec3(wHit);
      vec3 gradS = surfaceGradient(wHit, t);
      vec3 nrm = radialNormal(w, float(rHit), gradS);
      float slope = 1.0 - clamp(dot(nrm, w), 0.0, 1.0);
      float relief = max(frame.body.z - frame.body.x, 1e-3);
      float hnorm = float(rHit - double(frame.body.x)) / relief;
      vec3 albedo = terrainColour(sqrt(slope * 2.0), hnorm, 0.0);
      float diff = max(dot(nrm, L), 0.0);
      vec3 hv = normalize(L - d);
      float spec = pow(max(dot(nrm, hv), 0.0), 48.0) * 0.25;
      colour = albedo * (ambient + diff) + vec3(spec) * step(0.0, dot(nrm, L));
      auxv = vec4(nrm, float(t));
    }
  }
  color[idx] = packColour(colour);
  if ((frame.size.z & 1) != 0) aux[idx] = auxv;
  steps[idx] = n;
}
