#pragma once
// The raymarcher (shaders/raymarch.comp): an image of a body from any camera, drawn from its
// Hermite tiles (or, for the comparison methods, from the same tiles with another reconstruction),
// on any Vulkan device. No window: images come back to the CPU; presentation takes the same
// output (flythrough issue).
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include <glm/vec3.hpp>
#include <glm/vec4.hpp>

#include "regolith/engine/context.hpp"
#include "regolith/terrain/body.hpp"
#include "regolith/terrain/streaming.hpp"

namespace regolith::engine {

enum class RenderMethod : std::uint8_t {
  Nearest = 0, Bilinear = 1, Bicubic = 2, FastBicubic = 3, Hermite = 4, Reference = 5
};
const char* toString(RenderMethod m);
RenderMethod renderMethodFromString(const std::string& s);  // throws regolith::Error listing names

// Camera pose in double, body frame.
struct Camera {
  glm::dvec3 position{0};
  glm::dvec3 forward{0, 0, -1};  // unit
  glm::dvec3 up{0, 1, 0};        // unit, orthogonal to forward
  double fovYDeg = 60.0;
};
// A camera at geodetic (lat, lon, altitude above the reference surface) looking with heading
// (degrees clockwise from north) and pitch (degrees, negative looks down; -90 straight down).
Camera cameraFromGeodetic(const terrain::Body& body, double latDeg, double lonDeg,
                          double altitudeMeters, double headingDeg, double pitchDeg,
                          double fovYDeg = 60.0);
// The raymarcher's ray through the centre of pixel (x, y) of a W x H image (row 0 at the top), as
// the shader forms it (the float direction, widened): for per-pixel ground truth on the CPU.
glm::dvec3 pixelRay(const Camera& camera, int width, int height, int x, int y);

// How the GPU marches (raymarch.glsl): camera-relative fp32 with per-face camera constants (any
// device; the default), or the point in double (needs shaderFloat64; the precision comparison).
// The reference method always evaluates the height graph in double.
enum class MarchPrecision : std::uint8_t { Float32 = 0, Float64 = 1 };
const char* toString(MarchPrecision p);
MarchPrecision marchPrecisionFromString(const std::string& s);  // "fp32" / "fp64"

// How the image is shaded (docs/look.md). Plain: the fixed diffuse shading that compares
// geometry and normals (worldgen report, the golden image). Full: the atmosphere, sun shadows,
// materials, water, exposure and the AgX display transform, from the world's look tables.
enum class Look : std::uint8_t { Plain = 0, Full = 1 };
const char* toString(Look l);
Look lookFromString(const std::string& s);  // "plain" / "full"

struct RenderSettings {
  int width = 640, height = 360;
  Look look = Look::Full;
  bool shadows = true;  // full look: terrain shadows from a second march towards the sun
  int shadowSteps = 32; // that march's step budget (a ray still unoccluded then counts as lit)
  // Full look: adaptive supersampling, four more rays (a rotated grid) where a pixel's display
  // colour differs from a neighbour's (silhouettes, coasts, shadow edges), in two more passes.
  // Off by default: on lavapipe it costs 1.4-1.7x the frame, and compiling its pipeline about
  // 15 s at load (docs/look.md); worldgen render --antialias.
  bool antialias = false;
  // Temporal accumulation: while a frame's camera, sun, size and drawn tiles (their fades
  // included) equal the last frame's, each pixel's sample moves within the pixel (the R2
  // sequence) and the image is the running mean of up to kMaxAccumulatedFrames frames in display
  // space; anything that changes starts a fresh image, so its first frame is the plain render.
  // Costs one more vec4 read and write per pixel. On in the flythrough (while the camera rests).
  bool accumulate = false;
  RenderMethod method = RenderMethod::Hermite;
  int maxSteps = 256;
  bool aux = false;  // also return per-pixel normal and distance
  // Also return each pixel's linear radiance before exposure's display transform (full look:
  // scaled by the exposure, so 1 is a sunlit white surface at EV100 15; plain: the fixed shading).
  bool radiance = false;
  double hitFraction = 0.25;  // stop when the gap is below this fraction of a pixel footprint
  bool bgra = false;          // pack pixels as BGRA (for BGRA swapchains)
  // Over-relaxed safe steps (omega in [1, 2); 1: plain safe steps). A relaxed step that may have
  // jumped a crossing is taken back, so the surface found is the same.
  double relaxation = 1.6;
  MarchPrecision precision = MarchPrecision::Float32;
  // The safe step's bound along each ray (docs/math.md 7): the gap closes at most at m - w.d, so
  // grazing rays take longer steps and rays rising faster than any slope stop. false: the plain
  // bound Lambda = sqrt(1 + m^2) for every step (for comparison).
  bool boundAlongRay = true;
};

// The GPU side of streaming: a fixed atlas pool sized at start-up.
struct GpuStreamSettings {
  std::uint32_t atlasLayers = 1024;  // tiles the GPU holds at once (the pool), >= 6
  int uploadsPerFrame = 96;          // new tiles integrated per frame
  int fadeFrames = 8;                // frames a new tile takes to fade in (0: at once)
};

// Streaming for an offscreen still (worldgen render, the Python Renderer): every tile the camera
// selects, waited for (the same camera gives the same tiles and the same image), uploaded in one
// frame without fading, with a CPU cache that holds them all.
struct StillStreaming {
  terrain::StreamSettings stream;
  GpuStreamSettings gpu;
};
StillStreaming stillStreaming(const terrain::Body& body, std::size_t maxTiles, double pixelsPerTexel = 1.0);

struct GpuStreamStats {
  std::size_t gpuResident = 0;   // tiles in the page table this frame
  std::size_t uploaded = 0;      // this frame
  std::size_t waiting = 0;       // selected and CPU-resident but not yet on the GPU
  std::size_t fading = 0;        // tiles still fading in
  std::size_t atlasLayers = 0, atlasBytes = 0;
  double updateMs = 0;           // selection, collection, requests (CPU)
  double integrateMs = 0;        // uploads and page table (CPU + copy)
  terrain::StreamStats cpu;
};

struct RenderStats {
  double gpuMs = 0;
  double stepsMean = 0, stepsP95 = 0, stepsMax = 0;
  // Passes of the march loop per 8-lane vector (the most steps among 8 pixels that run
  // together: a row of an 8x8 workgroup), averaged: what a SIMD driver that runs a loop until its
  // last lane is done pays for, against stepsMean.
  double stepsVectorMean = 0;
  std::size_t tiles = 0;
  double bakeMs = 0, uploadMs = 0;
  double lutMs = 0;   // the atmosphere's LUTs, built at load (0: none)
  double lambda = 1;  // the safe-step divisor used
  double shellMin = 0, shellMax = 0;  // the bounding shell's radii (from the tiles)
  bool streaming = false;
  GpuStreamStats stream;
  int accumulated = 1;  // frames in the image's running mean (RenderSettings::accumulate)
};

// The most frames temporal accumulation averages: later ones keep the weight 1 / 256.
inline constexpr int kMaxAccumulatedFrames = 256;
// The sample's offset from the pixel centre in frame k of an accumulation (k = 0: none), in
// pixels, each in [-0.5, 0.5): Roberts' R2 low-discrepancy sequence.
glm::dvec2 accumulationJitter(int k);

struct RenderImage {
  int width = 0, height = 0;
  std::vector<std::uint32_t> rgba;  // RGBA8, row 0 at the top
  std::vector<glm::vec4> aux;       // normal.xyz and distance (-1: sky), when requested
  std::vector<glm::vec4> radiance;  // linear RGB (w = 1), when requested
  std::vector<std::uint32_t> steps; // height evaluations per pixel
};

// Tile sets.
std::vector<terrain::TileKey> uniformTiles(int level);
// A quadtree cut refined around the camera: a tile splits while its texels, seen from the
// camera, subtend more than `pixelsPerTexel` pixels, down to maxLevel, within `maxTiles`.
std::vector<terrain::TileKey> tilesAroundCamera(const terrain::Body& body, const Camera& cam,
                                                int imageHeight, int maxLevel,
                                                std::size_t maxTiles, double pixelsPerTexel = 1.0);

class Renderer {
 public:
  // Creates (and so warms) the pipeline for settings.method; no pipeline is created mid-frame.
  Renderer(const Context& ctx, const terrain::Body& body, const RenderSettings& settings);
  ~Renderer();
  Renderer(const Renderer&) = delete;
  Renderer& operator=(const Renderer&) = delete;

  // Bakes (through the body's tile cache) and uploads the tiles; builds the page table. The
  // surface is the deepest tile at each point (no level blend).
  void setTiles(const std::vector<terrain::TileKey>& keys);
  // Streaming: from now on each render() updates the streamer for the camera, integrates the
  // tiles it has produced (at most uploadsPerFrame per frame, coarse first, a tile only after
  // its parent) into the atlas pool, and draws with the level blend. The streamer must outlive
  // the renderer (or the next setTiles / setStreamer call).
  void setStreamer(terrain::TileStreamer& streamer, const GpuStreamSettings& g = {});
  RenderImage render(const Camera& cam, RenderStats* stats = nullptr);
  // The direction towards the sun (body frame, normalised here; the world's by default).
  void setSun(const glm::dvec3& towardsSun);
  const glm::dvec3& sun() const;
  const RenderSettings& settings() const { return settings_; }
  // Frames in the last image's temporal mean (1: a fresh image, 0: no frame yet;
  // RenderSettings::accumulate).
  int accumulated() const;
  // The tiles drawn in the last streamed frame, with their fade weights (for CPU queries of the
  // same surface: terrain::ResidentSurface).
  terrain::ResidentSurface residentSurface() const;
  // Streaming figures of the last frame (also without a RenderStats).
  const GpuStreamStats& streamStats() const;
  // The GPU colour buffer of the last frame (packed 8-bit RGBA, or BGRA when bgra is set), for
  // presentation without a CPU round trip.
  const Buffer& colorBuffer() const;

 private:
  struct Impl;
  void integrate(const Camera& cam, RenderStats* stats);
  void bindAll();
  void bindPipeline(ComputePipeline& p);
  const Context& ctx_;
  const terrain::Body& body_;
  RenderSettings settings_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace regolith::engine
