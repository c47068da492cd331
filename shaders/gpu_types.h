// Structs both the C++ side and the shaders read. This file compiles as C++ (engine/src, with
// static_asserts on size and offsets in renderer.cpp) and as GLSL (std430 / scalar-free layout:
// only 4-byte scalars and vec4-aligned members, so std430 and C++ agree).
#ifndef REGOLITH_GPU_TYPES_H
#define REGOLITH_GPU_TYPES_H

#ifdef __cplusplus
#include <cstdint>
namespace regolith::engine::gpu {
using uint = std::uint32_t;
struct vec4 { float x, y, z, w; };
struct ivec4 {
  std::int32_t x, y, z, w;
  std::int32_t& at(int i) { return i == 0 ? x : i == 1 ? y : i == 2 ? z : w; }
};
#define REGOLITH_STRUCT(name) struct name
#else
#define REGOLITH_STRUCT(name) struct name
#endif

// Per-frame parameters (binding 0, uniform buffer, std140-compatible: all members 16-byte vec4).
REGOLITH_STRUCT(FrameParams) {
  vec4 cameraHi;       // xyz: camera position in the body frame, high float part (metres)
  vec4 cameraLo;       // xyz: low part (camera = hi + lo exactly in double); w: unused
  vec4 right;          // xyz: camera right (unit), w: tan(fov/2) * aspect
  vec4 up;             // xyz: camera up (unit), w: tan(fov/2)
  vec4 forward;        // xyz: camera forward (unit), w: pixel angle (radians)
  vec4 sun;            // xyz: direction towards the sun (unit), w: ambient
  vec4 body;           // x: reference radius R_ref, y: min radius, z: max radius (shell), w: sea level radius (0: none)
  vec4 march;          // x: Lambda = sqrt(1 + m^2) (safe-step divisor), y: max steps, z: hit tolerance factor,
                       // w: the slope bound m >= |grad_S r| / r
  vec4 shapeParams;    // x: shape kind (0 sphere, 1 ellipsoid, 2 tiles only), y: a, z: c (polar radius), w: projection (0 gnomonic, 1 equi-angular)
  vec4 tileParams;     // x: N, y: pad, z: stride (N + 2 pad), w: number of tiles
  ivec4 size;          // x: width, y: height, z: flags (bit 0: write normals/depth, bit 1: BGRA,
                       // bit 2: write linear radiance), w: unused
  vec4 lod;            // x: unused (streamed or fixed tiles is the pipeline's kStreamed constant);
                       // y: lod bias (lambda = bias - log2(distance)), z: blend start,
                       // w: over-relaxation omega of the march (1: plain safe steps)
  // Camera-relative constants of the fp32 march (raymarch.glsl), formed in double on the CPU.
  vec4 camDir;         // xyz: C / |C| (unit), w: |C|
  vec4 camAlt;         // x: |C|^2 - R_c^2 with R_c = R_ref + y, y: hc = float(|C| - R_ref),
                       // z: |C|^2 - rmax^2 (rmax: the shell, raised to the sea where that is higher), w: unused
  vec4 seaK;           // the sea (base ellipsoid sa, sa, sc raised by the sea level): x: sa - R_ref - hc,
                       // y: q = sa^2 / sc^2 - 1, z: sa, w: 1 = there is a sea
  ivec4 levels;        // x: deepest level in the page table, y: 1 = fp64 march, zw: unused
  // Per face f (docs/math.md 2, the tile-local inverse, with the camera's own face point as origin):
  // [5f].w A_s = a_s . C with a_s = e_s - u0 e_m;  [5f+1].w A_t;  [5f+2].w A_m = e_m . C (xyz unused:
  // the shader forms a_s, a_t, e_m from the face's axes and u0, v0);
  // [5f+3] u0, v0 (gnomonic, of the reference point), f0 hi (s, t);  [5f+4] f0 lo (s, t), unused.
  vec4 faces[30];
  vec4 accum;          // temporal accumulation: xy: the sample's offset from the pixel centre
                       // (pixels), z: this frame's weight in the running mean (1: a fresh
                       // image), w: unused
};

// One resident tile (binding 2, storage buffer), indexed by atlas layer.
REGOLITH_STRUCT(TileInfo) {
  ivec4 key;           // x: face, y: level, z: tile x, w: tile y
  vec4 heights;        // x: heightRef (r - R_ref, metres), y: min, z: max, w: max slope (|grad_S r| / R)
  vec4 extra;          // x: fade-in weight (0..1; streaming), y: heightRef - float(heightRef), zw: unused
};

// Quadtree page table node (binding 3, storage buffer): nodes 0..5 are the face roots.
REGOLITH_STRUCT(PageNode) {
  ivec4 child;         // child index per quadrant (qx + 2 qy), -1 where absent
  ivec4 tile;          // x: atlas layer of this node's tile (-1: none), y: parent node (-1: a face root),
                       // z: the deepest tile at or above this node (-1: none), w: that tile's level
};

// The look (binding 7, uniform buffer, written once per renderer): the atmosphere in the units of
// shaders/atmosphere.h, the light, the water and the material rules (terrain/look.hpp).
REGOLITH_STRUCT(MaterialGpu) {
  vec4 albedo;         // xyz: linear albedo, w: roughness
  vec4 height;         // x: low, y: high, z: fade (m), w: latitude lift (m)
  vec4 slope;          // x: low, y: high, z: fade (degrees), w: noise amplitude (m)
  vec4 latitude;       // x: low, y: high, z: fade (degrees of |latitude|), w: noise wavelength (m)
};
#define REGOLITH_MAX_MATERIALS 8
REGOLITH_STRUCT(LookParams) {
  vec4 radii;          // x: bottom radius, y: top radius (m), z: body-frame z scale into the
                       // atmosphere frame (a / c: the ellipsoid becomes a sphere), w: Mie g
  vec4 rayleigh;       // xyz: scattering at the ground (1/m), w: scale height (m)
  vec4 mieScattering;  // xyz: (1/m), w: scale height (m)
  vec4 mieExtinction;  // xyz: (1/m), w: ozone peak altitude (m)
  vec4 ozone;          // xyz: absorption at the peak (1/m), w: half width (m; 0: none)
  vec4 groundAlbedo;   // xyz: for multiple scattering, w: unused
  vec4 sun;            // xyz: the sun's illuminance times the exposure (linear RGB), w: angular radius (rad)
  vec4 misc;           // x: number of material rules, y: fill light (fraction of the sun, airless bodies), zw: unused
  vec4 waterShallow;   // xyz: albedo, w: depth scale (m)
  vec4 waterDeep;      // xyz: albedo, w: glint roughness
  vec4 waterShore;     // x: shore width (m), yzw: unused
  vec4 noiseWavelengths;  // the material rules' distinct noise wavelengths (m), one per slot
                          // (kMaterialNoises of them; a rule finds its slot by its own wavelength)
  MaterialGpu materials[REGOLITH_MAX_MATERIALS];
};

#ifdef __cplusplus
}  // namespace regolith::engine::gpu
#endif
#endif
