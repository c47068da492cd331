// The raymarcher's CPU side: tile atlas and page table upload, frame parameters, dispatch,
// readback, statistics.
#include "regolith/engine/renderer.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <atomic>
#include <bit>
#include <filesystem>
#include <fstream>
#include <numbers>
#include <sstream>
#include <unordered_map>
#include <unordered_set>

#include <unistd.h>

#include <glm/geometric.hpp>

#include "gpu_types.h"
#include "look_gpu.hpp"
#include "raymarch.comp.h"
#include "raymarch64.comp.h"
#include "regolith/terrain/cube_sphere.hpp"
#include "regolith/engine/glsl.hpp"
#include "regolith/engine/reference_glsl.hpp"
#include "regolith/terrain/error.hpp"

namespace regolith::engine {

using terrain::TileKey;

// Supersampling: a pixel whose display colour differs from a neighbour's by more than this in
// some channel (0..1) gets four more rays.
constexpr double kEdgeContrast = 0.15;

// One definition for both sides: check the C++ view of the shader structs.
static_assert(sizeof(gpu::FrameParams) == 47 * 16);
static_assert(offsetof(gpu::FrameParams, accum) == 46 * 16);
static_assert(offsetof(gpu::FrameParams, camDir) == 12 * 16);
static_assert(offsetof(gpu::FrameParams, levels) == 15 * 16);
static_assert(offsetof(gpu::FrameParams, faces) == 16 * 16);
static_assert(offsetof(gpu::FrameParams, lod) == 11 * 16);
static_assert(offsetof(gpu::FrameParams, march) == 7 * 16);
static_assert(offsetof(gpu::FrameParams, size) == 10 * 16);
static_assert(sizeof(gpu::TileInfo) == 48);
static_assert(offsetof(gpu::TileInfo, extra) == 32);
static_assert(offsetof(gpu::TileInfo, heights) == 16);
static_assert(sizeof(gpu::PageNode) == 32);

const char* toString(RenderMethod m) {
  switch (m) {
    case RenderMethod::Nearest: return "nearest";
    case RenderMethod::Bilinear: return "bilinear";
    case RenderMethod::Bicubic: return "bicubic";
    case RenderMethod::FastBicubic: return "fastbicubic";
    case RenderMethod::Hermite: return "hermite";
    case RenderMethod::Reference: return "reference";
  }
  return "?";
}

const char* toString(Look l) { return l == Look::Full ? "full" : "plain"; }

Look lookFromString(const std::string& s) {
  if (s == "full") return Look::Full;
  if (s == "plain") return Look::Plain;
  throw Error("unknown look \"" + s + "\": expected full or plain");
}

const char* toString(MarchPrecision p) { return p == MarchPrecision::Float64 ? "fp64" : "fp32"; }

MarchPrecision marchPrecisionFromString(const std::string& s) {
  if (s == "fp32") return MarchPrecision::Float32;
  if (s == "fp64") return MarchPrecision::Float64;
  throw Error("unknown march precision \"" + s + "\": expected fp32 or fp64");
}

RenderMethod renderMethodFromString(const std::string& s) {
  for (int i = 0; i <= 5; ++i)
    if (s == toString(RenderMethod(i))) return RenderMethod(i);
  throw Error("unknown method \"" + s +
              "\": expected one of nearest, bilinear, bicubic, fastbicubic, hermite, reference");
}

Camera cameraFromGeodetic(const terrain::Body& body, double lat, double lon, double alt,
                          double heading, double pitch, double fov) {
  requireRange("camera latitude", lat, -90.0, 90.0);
  requireFinite("camera longitude", lon);
  requireFinite("camera altitude", alt);
  requireRange("camera pitch", pitch, -90.0, 90.0);
  requireFinite("camera heading", heading);
  const glm::dmat3 enu = body.enuFrame(lat, lon);
  const double k = std::numbers::pi / 180.0;
  const double h = heading * k, p = pitch * k;
  const glm::dvec3 horiz = std::sin(h) * enu[0] + std::cos(h) * enu[1];
  Camera c;
  c.position = body.positionAt(lat, lon, alt);
  c.forward = glm::normalize(std::cos(p) * horiz + std::sin(p) * enu[2]);
  c.up = glm::normalize(-std::sin(p) * horiz + std::cos(p) * enu[2]);
  c.fovYDeg = fov;
  return c;
}

glm::dvec3 pixelRay(const Camera& c, int W, int H, int x, int y) {
  const glm::dvec3 fw = glm::normalize(c.forward), right = glm::normalize(glm::cross(fw, c.up));
  const glm::dvec3 up = glm::cross(right, fw);
  const double ty = std::tan(0.5 * c.fovYDeg * std::numbers::pi / 180.0), tx = ty * W / H;
  const double nx = (x + 0.5) / W * 2 - 1, ny = (y + 0.5) / H * 2 - 1;
  return glm::normalize(glm::dvec3(glm::vec3(fw + nx * tx * right - ny * ty * up)));
}

StillStreaming stillStreaming(const terrain::Body& body, std::size_t maxTiles, double pixelsPerTexel) {
  StillStreaming st;
  st.stream.lod.pixelsPerTexel = pixelsPerTexel;
  st.stream.lod.maxTiles = maxTiles;
  const auto& t = body.desc().tiles;
  const std::size_t tileBytes = std::size_t(t.N + 2 * t.pad) * std::size_t(t.N + 2 * t.pad) * 16;
  st.stream.cpuBudgetBytes = std::max(st.stream.cpuBudgetBytes, tileBytes * (maxTiles + 64));
  st.stream.wait = true;
  st.gpu.atlasLayers = std::uint32_t(maxTiles);
  st.gpu.uploadsPerFrame = int(maxTiles);
  st.gpu.fadeFrames = 0;
  return st;
}

std::vector<TileKey> uniformTiles(int level) {
  requireRange("tile level", level, 0, 10);  // 6 * 4^10 tiles is already far beyond any atlas
  std::vector<TileKey> v;
  const std::uint32_t n = 1u << level;
  for (int f = 0; f < 6; ++f)
    for (std::uint32_t y = 0; y < n; ++y)
      for (std::uint32_t x = 0; x < n; ++x) v.push_back(TileKey::make(f, level, x, y));
  return v;
}

std::vector<TileKey> tilesAroundCamera(const terrain::Body& body, const Camera& cam,
                                       int imageHeight, int maxLevel, std::size_t maxTiles,
                                       double pixelsPerTexel) {
  const auto& w = body.desc();
  const double R = body.referenceRadius();
  const double pixelAngle = cam.fovYDeg * std::numbers::pi / 180.0 / imageHeight;
  const terrain::Projection pr = w.tiles.projection;
  // Priority refinement: split the tile whose texels look largest first.
  struct Cand {
    TileKey key;
    double score;
  };
  auto score = [&](const TileKey& k) {
    const glm::dvec3 c = R * terrain::directionFromFace(pr, k.face, k.projectionCoord({0.5, 0.5}));
    const double texel = R * (std::numbers::pi / 2) / double(1u << k.level) / (w.tiles.N - 1);
    const double dist = std::max(glm::length(c - cam.position) - 0.75 * texel * (w.tiles.N - 1), 1.0);
    return texel / dist / pixelAngle;  // pixels per texel
  };
  std::vector<Cand> leaves;
  for (int f = 0; f < 6; ++f) leaves.push_back({TileKey::make(f, 0, 0, 0), 0});
  for (auto& l : leaves) l.score = score(l.key);
  while (leaves.size() + 3 <= maxTiles) {
    auto it = std::max_element(leaves.begin(), leaves.end(),
                               [](const Cand& a, const Cand& b) { return a.score < b.score; });
    if (it->score <= pixelsPerTexel || it->key.level >= maxLevel) {
      // The best candidate needs no split (or cannot split): try the best splittable one.
      auto jt = std::max_element(leaves.begin(), leaves.end(), [&](const Cand& a, const Cand& b) {
        const double sa = a.key.level < maxLevel ? a.score : -1, sb = b.key.level < maxLevel ? b.score : -1;
        return sa < sb;
      });
      if (jt->key.level >= maxLevel || jt->score <= pixelsPerTexel) break;
      it = jt;
    }
    const TileKey k = it->key;
    leaves.erase(it);
    for (int q = 0; q < 4; ++q) {
      const TileKey c = k.child(q);
      leaves.push_back({c, score(c)});
    }
  }
  std::vector<TileKey> keys;
  for (const auto& l : leaves) keys.push_back(l.key);
  return keys;
}

namespace {

std::vector<std::uint32_t> compileReference(const terrain::Body& body) {
  // The double march (raymarch64.comp) with the graph in place of the tiles, compiled from the
  // sources built into the library and the generated graph: no files are read or written.
  GlslSources sources = shippedShaderSources();
  sources["reference_graph.glsl"] = generateReferenceGlsl(body);
  std::string src = sources.at("raymarch64.comp");
  const auto eol = src.find('\n');
  src.insert(eol + 1, "#define REGOLITH_REFERENCE 1\n");
  return compileGlsl(src, "raymarch.comp (reference)", VK_SHADER_STAGE_COMPUTE_BIT, {}, sources);
}

}  // namespace

// Page table: nodes 0..5 are the face roots; walks the key's path, adding nodes as needed, and
// puts the atlas layer on the key's node.
// The float nearest each coordinate. Through memory on purpose: GCC 12 at -O3 was seen to keep
// glm::vec3(dvec3) in double registers here, which made the remainder 0 (and the GPU camera
// off by up to half a float ulp of the radius: 0.25 m on the Earth).
static float nearestFloat(double x) {
  volatile float f = static_cast<float>(x);
  return f;
}
static glm::vec3 splitHigh(const glm::dvec3& p) { return {nearestFloat(p.x), nearestFloat(p.y), nearestFloat(p.z)}; }

static void insertPageNode(std::vector<gpu::PageNode>& nodes, const TileKey& k, int layer) {
  int node = k.face;
  for (int l = 1; l <= k.level; ++l) {
    const int shift = k.level - l;
    const int q = int((k.x >> shift) & 1u) + 2 * int((k.y >> shift) & 1u);
    if (nodes[std::size_t(node)].child.at(q) < 0) {
      const int fresh = int(nodes.size());
      nodes.push_back({{-1, -1, -1, -1}, {-1, node, -1, 0}});  // may reallocate: index, not pointer
      nodes[std::size_t(node)].child.at(q) = fresh;
    }
    node = nodes[std::size_t(node)].child.at(q);
  }
  nodes[std::size_t(node)].tile.x = layer;
}

// The deepest tile at or above each node (tile.z) and its level (tile.w), parents before
// children: nodes are appended after their parent, so one pass in index order does it.
static void inheritTiles(std::vector<gpu::PageNode>& nodes) {
  std::vector<int> level(nodes.size(), 0);
  for (std::size_t n = 0; n < nodes.size(); ++n) {
    gpu::PageNode& v = nodes[n];
    const int parent = v.tile.y;
    if (parent >= 0) level[n] = level[std::size_t(parent)] + 1;
    if (v.tile.x >= 0) {
      v.tile.z = v.tile.x;
      v.tile.w = level[n];
    } else if (parent >= 0) {
      v.tile.z = nodes[std::size_t(parent)].tile.z;
      v.tile.w = nodes[std::size_t(parent)].tile.w;
    } else {
      v.tile.z = -1;
      v.tile.w = 0;
    }
  }
}

struct Renderer::Impl {
  std::unique_ptr<ComputePipeline> pipeline;
  ComputePipelineDesc desc;                 // the pipeline's; kStreamed set per mode
  std::vector<std::uint32_t> generated;     // the reference's SPIR-V (desc.spirv points here)
  bool streamed = false;                    // the pipeline's kStreamed
  static constexpr std::size_t kStreamedConstant = 5;  // constant_id of kStreamed (raymarch.glsl)
  // Fixed and streamed tiles are pipelines of their own: switch (compiled now, warmed at bindAll).
  void usePipeline(const Context& ctx, bool streamedTiles) {
    if (streamed == streamedTiles) return;
    desc.specialization[kStreamedConstant] = streamedTiles ? 1u : 0u;
    makePipelines(ctx);
    streamed = streamedTiles;
    warmed = false;
  }
  // The march, and with supersampling its two passes (kSupersample = 1: the edge list, 2: the
  // extra rays; constant 13).
  std::unique_ptr<ComputePipeline> listEdges, supersample;
  bool antialias = false;
  static constexpr std::size_t kSupersampleConstant = 13;
  void makePipelines(const Context& ctx) {
    desc.specialization[kSupersampleConstant] = 0u;
    pipeline = std::make_unique<ComputePipeline>(ctx, desc);
    if (antialias) {
      ComputePipelineDesc d2 = desc;
      d2.specialization[kSupersampleConstant] = 1u;
      listEdges = std::make_unique<ComputePipeline>(ctx, d2);
      d2.specialization[kSupersampleConstant] = 2u;
      supersample = std::make_unique<ComputePipeline>(ctx, d2);
    }
  }
  Buffer frame, tiles, pages, color, aux, steps, radiance, display, edges;
  engine::Image atlas;
  VkSampler sampler = VK_NULL_HANDLE;
  std::unique_ptr<GpuTimer> timer;
  std::size_t tileCount = 0;
  double lambda = 1, rmin = 0, rmax = 0, bakeMs = 0, uploadMs = 0;
  int maxLevel = 0;  // deepest level in the page table
  int width = 0, height = 0;
  bool warmed = false;
  // Streaming.
  terrain::TileStreamer* streamer = nullptr;
  GpuStreamSettings gs;
  Buffer staging;
  struct GpuTile {
    std::uint32_t layer;
    std::uint64_t appeared;  // frame the tile was uploaded
    std::uint64_t lastUsed;
    std::shared_ptr<const terrain::HermiteTile> tile;
  };
  std::unordered_map<std::uint64_t, GpuTile> gpu;
  std::vector<std::uint32_t> freeLayers;
  std::vector<std::uint64_t> drawn;  // keys in the last page table
  std::uint64_t frameNo = 0;
  // Temporal accumulation (RenderSettings::accumulate): the last frame's camera and sun, whether
  // the drawn tiles changed since, and how many frames the running mean holds before this one.
  bool haveLast = false, sceneChanged = true;
  Camera lastCam;
  glm::dvec3 lastSun{0.0};
  int accumFrames = 0;
  double bias = 0;
  GpuStreamStats last;
  std::unique_ptr<LookResources> look;
  glm::dvec3 sun{1, 0, 0};
};

Renderer::Renderer(const Context& ctx, const terrain::Body& body, const RenderSettings& s)
    : ctx_(ctx), body_(body), settings_(s), impl_(std::make_unique<Impl>()) {
  requireRange("image width", s.width, 1, 8192);
  requireRange("image height", s.height, 1, 8192);
  requireRange("max steps", s.maxSteps, 1, 4096);
  requireRange("relaxation", s.relaxation, 1.0, 1.99);
  requireRange("shadow steps", s.shadowSteps, 1, 512);
  const auto& t = body.desc().tiles;
  if (s.method != RenderMethod::Reference &&
      t.pad < terrain::requiredPad(terrain::SampleMethod(int(s.method))))
    throw Error(std::string("method ") + toString(s.method) + " needs tile padding >= " +
                std::to_string(terrain::requiredPad(terrain::SampleMethod(int(s.method)))));
  ComputePipelineDesc& d = impl_->desc;
  if (s.method == RenderMethod::Reference) {
    // Only the layers this world declares: the graph becomes code, compiled now (at load, never
    // mid-frame) into a pipeline of its own.
    impl_->generated = compileReference(body);
    d.spirv = impl_->generated.data();
    d.words = impl_->generated.size();
  } else if (s.precision == MarchPrecision::Float64) {
    d.spirv = raymarch64_comp_spv;
    d.words = sizeof(raymarch64_comp_spv) / sizeof(std::uint32_t);
  } else {
    d.spirv = raymarch_comp_spv;
    d.words = sizeof(raymarch_comp_spv) / sizeof(std::uint32_t);
  }
  if ((s.method == RenderMethod::Reference || s.precision == MarchPrecision::Float64) &&
      !ctx.supportsFloat64())
    throw Error(std::string("this Vulkan device (") + ctx.deviceName() + ") has no shaderFloat64: " +
                (s.method == RenderMethod::Reference ? "the reference method" : "the fp64 march") +
                " needs it (the fp32 march does not)");
  d.bindings = {VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER, VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER,
                VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,  VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,
                VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,  VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,
                VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,  VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER,
                VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER,
                VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER,
                VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,
                VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER};
  // The look: its LUTs are built now (compute passes), and each part it needs is a constant.
  const bool full = s.look == Look::Full;
  impl_->look = std::make_unique<LookResources>(ctx, body.desc(), body.referenceRadius(), full);
  impl_->sun = body.desc().sunDirection;
  // Shadows march the tiles in fp32 (sunVisibility); the double march has none.
  const bool shadows = full && s.shadows && s.method != RenderMethod::Reference &&
                       s.precision == MarchPrecision::Float32;
  // Constant ids 1 and 2 (N, padding) are unused: the shader reads them from FrameParams.tileParams,
  // so renderers of different N share their pipelines.
  d.specialization = {std::uint32_t(s.method), 0u, 0u,
                      std::uint32_t(t.projection == terrain::Projection::Gnomonic ? 0 : 1),
                      std::uint32_t(body.desc().seaLevelMeters ? 1 : 0), 0u,
                      std::uint32_t(terrain::MarchRule::kRefineMax),
                      std::bit_cast<std::uint32_t>(float(terrain::MarchRule::kRefineWidth)),
                      full ? 1u : 0u, impl_->look->atmosphere() ? 1u : 0u, shadows ? 1u : 0u,
                      std::uint32_t(impl_->look->materials()), std::uint32_t(s.shadowSteps), 0u,
                      std::bit_cast<std::uint32_t>(float(kEdgeContrast)), s.accumulate ? 1u : 0u,
                      std::uint32_t(impl_->look->materialNoises()),
                      std::uint32_t(impl_->look->diffuseOrder())};
  impl_->antialias = full && s.antialias;
  impl_->makePipelines(ctx);
  VkSamplerCreateInfo si{VK_STRUCTURE_TYPE_SAMPLER_CREATE_INFO};
  si.magFilter = si.minFilter = VK_FILTER_NEAREST;
  si.addressModeU = si.addressModeV = si.addressModeW = VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE;
  if (vkCreateSampler(ctx.device(), &si, nullptr, &impl_->sampler) != VK_SUCCESS)
    throw Error("vkCreateSampler failed");
  impl_->frame = createBuffer(ctx, sizeof(gpu::FrameParams), VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT, true);
  impl_->look->makeView(s.width, s.height, impl_->frame);
  const std::size_t px = std::size_t(s.width) * s.height;
  impl_->color = createBuffer(ctx, px * 4,
                              VK_BUFFER_USAGE_STORAGE_BUFFER_BIT | VK_BUFFER_USAGE_TRANSFER_SRC_BIT, true);
  impl_->aux = createBuffer(ctx, s.aux ? px * 16 : 16, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
  impl_->radiance = createBuffer(ctx, s.radiance ? px * 16 : 16, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
  // The first pass's display colour (supersampling), or the running mean (accumulation).
  impl_->display = createBuffer(ctx, impl_->antialias || s.accumulate ? px * 16 : 16, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, false);
  impl_->edges = createBuffer(ctx, impl_->antialias ? (px + 1) * 4 : 16, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, false);
  impl_->steps = createBuffer(ctx, px * 4, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
  impl_->timer = std::make_unique<GpuTimer>(ctx, 1);
  impl_->width = s.width;
  impl_->height = s.height;
}

const Buffer& Renderer::colorBuffer() const { return impl_->color; }

void Renderer::setSun(const glm::dvec3& towardsSun) {
  for (int k = 0; k < 3; ++k) requireFinite("sun direction", towardsSun[k]);
  // Scaled by its largest component first, so no square overflows or underflows.
  const double m = std::max({std::abs(towardsSun.x), std::abs(towardsSun.y), std::abs(towardsSun.z)});
  if (!(m > 0)) throw Error("sun direction: must not be the zero vector");
  const glm::dvec3 sun = glm::normalize(towardsSun / m);
  if (sun != impl_->sun) impl_->sceneChanged = true;
  impl_->sun = sun;
}

glm::dvec2 accumulationJitter(int k) {
  if (k <= 0) return {0.0, 0.0};
  // R2: the plastic number g (g^3 = g + 1), steps 1/g and 1/g^2 (Roberts 2018).
  constexpr double g = 1.32471795724474602596;
  const double x = 0.5 + double(k) / g, y = 0.5 + double(k) / (g * g);
  return {x - std::floor(x) - 0.5, y - std::floor(y) - 0.5};
}

const glm::dvec3& Renderer::sun() const { return impl_->sun; }

int Renderer::accumulated() const { return impl_->haveLast ? impl_->accumFrames + 1 : 0; }

Renderer::~Renderer() {
  if (impl_ && impl_->sampler) vkDestroySampler(ctx_.device(), impl_->sampler, nullptr);
}

void Renderer::setTiles(const std::vector<TileKey>& keys) {
  if (keys.empty()) throw Error("setTiles: no tiles");
  impl_->sceneChanged = true;
  using clock = std::chrono::steady_clock;
  const auto t0 = clock::now();
  const auto& ts = body_.desc().tiles;
  const int stride = ts.N + 2 * ts.pad;
  std::vector<std::shared_ptr<const terrain::HermiteTile>> baked(keys.size());
  // Bake in parallel through the body's cache (each bake is itself parallel over rows).
  for (std::size_t i = 0; i < keys.size(); ++i) baked[i] = body_.tile(keys[i]);
  const auto t1 = clock::now();

  // Page table: 6 roots, then nodes as needed.
  std::vector<gpu::PageNode> nodes(6);
  for (auto& n : nodes) n = {{-1, -1, -1, -1}, {-1, -1, -1, 0}};
  std::vector<gpu::TileInfo> info(keys.size());
  double maxSlope = 0, lo = 1e300, hi = -1e300;
  impl_->maxLevel = 0;
  for (std::size_t i = 0; i < keys.size(); ++i) {
    const TileKey& k = keys[i];
    const auto& t = *baked[i];
    info[i].key = {k.face, k.level, std::int32_t(k.x), std::int32_t(k.y)};
    info[i].heights = {float(t.heightRef), float(t.minHeight), float(t.maxHeight), float(t.maxSlopeRad)};
    info[i].extra = {1.0f, float(t.heightRef - double(nearestFloat(t.heightRef))), 0, 0};
    maxSlope = std::max(maxSlope, t.maxSlopeRad);
    lo = std::min(lo, t.minHeight);
    hi = std::max(hi, t.maxHeight);
    impl_->maxLevel = std::max(impl_->maxLevel, k.level);
    insertPageNode(nodes, k, int(i));
  }
  inheritTiles(nodes);
  for (int f = 0; f < 6; ++f) {
    const gpu::ivec4& c = nodes[f].child;
    if (nodes[f].tile.x < 0 && c.x < 0 && c.y < 0 && c.z < 0 && c.w < 0)
      throw Error("setTiles: face " + std::to_string(f) + " has no tiles");
  }
  const double R = body_.referenceRadius();
  const double margin = 0.02 * (hi - lo) + 1e-3 * R * 1e-3;
  impl_->rmin = R + lo - margin;
  impl_->rmax = R + hi + margin;
  // Slope bound over the resident tiles, 25 % margin for the reconstruction between nodes.
  const double m = 1.25 * maxSlope * R / impl_->rmin;
  impl_->lambda = std::sqrt(1.0 + m * m);

  impl_->atlas = createImage2DArray(ctx_, std::uint32_t(stride), std::uint32_t(stride),
                                    std::uint32_t(keys.size()), VK_FORMAT_R32G32B32A32_SFLOAT,
                                    VK_IMAGE_USAGE_SAMPLED_BIT | VK_IMAGE_USAGE_TRANSFER_DST_BIT);
  for (std::size_t i = 0; i < keys.size(); ++i)
    uploadImageLayer(ctx_, impl_->atlas, std::uint32_t(i), baked[i]->texels.data(), baked[i]->bytes());
  impl_->tiles = createBuffer(ctx_, info.size() * sizeof(gpu::TileInfo), VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
  uploadBuffer(ctx_, impl_->tiles, info.data(), info.size() * sizeof(gpu::TileInfo));
  impl_->pages = createBuffer(ctx_, nodes.size() * sizeof(gpu::PageNode), VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
  uploadBuffer(ctx_, impl_->pages, nodes.data(), nodes.size() * sizeof(gpu::PageNode));
  impl_->tileCount = keys.size();
  impl_->streamer = nullptr;
  impl_->usePipeline(ctx_, false);
  bindAll();
  const auto t2 = clock::now();
  impl_->bakeMs = std::chrono::duration<double, std::milli>(t1 - t0).count();
  impl_->uploadMs = std::chrono::duration<double, std::milli>(t2 - t1).count();
}

void Renderer::bindAll() {
  bindPipeline(*impl_->pipeline);
  if (impl_->supersample) {
    bindPipeline(*impl_->listEdges);
    bindPipeline(*impl_->supersample);
  }
  if (!impl_->warmed) {
    // lavapipe compiles a pipeline's machine code at its first dispatch: do that now, at load,
    // with an empty image (every invocation returns at once), so no frame pays for it.
    gpu::FrameParams f{};
    uploadBuffer(ctx_, impl_->frame, &f, sizeof f);
    ctx_.submitAndWait([&](VkCommandBuffer cb) {
      impl_->pipeline->dispatch(cb, 1, 1, 1);
      if (impl_->supersample) {
        vkCmdFillBuffer(cb, impl_->edges.buffer, 0, 4, 0);
        computeBarrier(cb);
        impl_->listEdges->dispatch(cb, 1, 1, 1);
        impl_->supersample->dispatch(cb, 1, 1, 1);
      }
    });
    impl_->warmed = true;
  }
}

void Renderer::bindPipeline(ComputePipeline& p) {
  p.bindBuffer(0, impl_->frame);
  p.bindImage(1, impl_->atlas, impl_->sampler);
  p.bindBuffer(2, impl_->tiles);
  p.bindBuffer(3, impl_->pages);
  p.bindBuffer(4, impl_->color);
  p.bindBuffer(5, impl_->aux);
  p.bindBuffer(6, impl_->steps);
  p.bindBuffer(7, impl_->look->buffer());
  p.bindImage(8, impl_->look->transmittance(), impl_->look->sampler());
  p.bindImage(9, impl_->look->multiScattering(), impl_->look->sampler());
  p.bindImage(10, impl_->look->irradiance(), impl_->look->sampler());
  p.bindImage(11, impl_->look->viewInscatter(), impl_->look->sampler());
  p.bindImage(12, impl_->look->viewTransmittance(), impl_->look->sampler());
  p.bindBuffer(13, impl_->radiance);
  p.bindBuffer(14, impl_->display);
  p.bindBuffer(15, impl_->edges);
}

void Renderer::setStreamer(terrain::TileStreamer& streamer, const GpuStreamSettings& g) {
  impl_->sceneChanged = true;
  if (&streamer.body() != &body_) throw Error("setStreamer: the streamer serves another body");
  if (g.atlasLayers < 6) throw Error("setStreamer: the atlas pool needs at least 6 layers");
  requireRange("uploads per frame", g.uploadsPerFrame, 6, 4096);
  requireRange("fade frames", g.fadeFrames, 0, 1000);
  const auto& ts = body_.desc().tiles;
  const std::uint32_t stride = std::uint32_t(ts.N + 2 * ts.pad);
  impl_->streamer = &streamer;
  impl_->gs = g;
  impl_->usePipeline(ctx_, true);
  impl_->atlas = createImage2DArray(ctx_, stride, stride, g.atlasLayers, VK_FORMAT_R32G32B32A32_SFLOAT,
                                    VK_IMAGE_USAGE_SAMPLED_BIT | VK_IMAGE_USAGE_TRANSFER_DST_BIT);
  const std::size_t layerBytes = std::size_t(stride) * stride * 16;
  impl_->staging = createBuffer(ctx_, layerBytes * std::size_t(g.uploadsPerFrame),
                                VK_BUFFER_USAGE_TRANSFER_SRC_BIT, true);
  impl_->tiles = createBuffer(ctx_, g.atlasLayers * sizeof(gpu::TileInfo), VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
  // An ancestor-closed tree of at most atlasLayers tiles has at most that many nodes.
  impl_->pages = createBuffer(ctx_, (g.atlasLayers + 6) * sizeof(gpu::PageNode), VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
  std::memset(impl_->tiles.mapped, 0, g.atlasLayers * sizeof(gpu::TileInfo));
  impl_->gpu.clear();
  impl_->drawn.clear();
  impl_->freeLayers.clear();
  for (std::uint32_t l = g.atlasLayers; l-- > 0;) impl_->freeLayers.push_back(l);
  impl_->tileCount = 0;
  impl_->last = {};
  impl_->last.atlasLayers = g.atlasLayers;
  impl_->last.atlasBytes = layerBytes * g.atlasLayers;
  bindAll();
}

void Renderer::integrate(const Camera& cam, RenderStats* stats) {
  using clock = std::chrono::steady_clock;
  auto& I = *impl_;
  const auto t0 = clock::now();
  terrain::View v;
  v.position = cam.position;
  v.forward = cam.forward;
  v.up = cam.up;
  v.fovYDeg = cam.fovYDeg;
  v.width = I.width;
  v.height = I.height;
  const terrain::Selection& sel = I.streamer->update(v);
  // The face roots stand in for everything: on the first frame wait for them, so no frame
  // draws a hole.
  for (int f = 0; f < 6; ++f)
    if (!I.streamer->find(TileKey::make(f, 0, 0, 0))) {
      I.streamer->waitIdle();
      if (!I.streamer->find(TileKey::make(f, 0, 0, 0)))
        throw Error("streaming: the root tile of face " + std::to_string(f) + " could not be produced");
    }
  const auto t1 = clock::now();
  ++I.frameNo;
  I.bias = sel.bias;
  // What the page table holds: selected tiles that are CPU-resident and either already on the
  // GPU or uploaded now, each only when its parent is in (coarse first: sel.tiles is ordered).
  std::unordered_set<std::uint64_t> in;
  std::vector<std::uint64_t> order;
  std::vector<std::uint32_t> uploadLayers;
  std::vector<std::shared_ptr<const terrain::HermiteTile>> uploadTiles;
  std::size_t waiting = 0;
  for (const TileKey& k : sel.tiles) {
    const std::uint64_t id = k.pack();
    if (k.level > 0 && !in.count(k.parent().pack())) {
      ++waiting;
      continue;
    }
    auto it = I.gpu.find(id);
    if (it == I.gpu.end()) {
      auto t = I.streamer->find(k);
      if (!t || uploadTiles.size() >= std::size_t(I.gs.uploadsPerFrame)) {
        ++waiting;
        continue;
      }
      if (I.freeLayers.empty()) {
        // Evict the least recently used GPU tile that this frame does not use.
        std::uint64_t victim = 0, oldest = ~std::uint64_t(0);
        bool found = false;
        for (const auto& [vid, g] : I.gpu)
          if (g.lastUsed < I.frameNo && !in.count(vid) && g.lastUsed < oldest) {
            oldest = g.lastUsed;
            victim = vid;
            found = true;
          }
        if (!found) {
          ++waiting;
          continue;  // the pool is full of tiles in use: the parent keeps standing in
        }
        I.freeLayers.push_back(I.gpu[victim].layer);
        I.gpu.erase(victim);
      }
      const std::uint32_t layer = I.freeLayers.back();
      I.freeLayers.pop_back();
      it = I.gpu.emplace(id, Impl::GpuTile{layer, I.frameNo, I.frameNo, t}).first;
      uploadLayers.push_back(layer);
      uploadTiles.push_back(std::move(t));
    }
    it->second.lastUsed = I.frameNo;
    in.insert(id);
    order.push_back(id);
  }
  if (!uploadLayers.empty()) {
    const std::size_t lb = uploadTiles[0]->bytes();
    auto* dst = static_cast<std::byte*>(I.staging.mapped);
    for (std::size_t i = 0; i < uploadTiles.size(); ++i)
      std::memcpy(dst + i * lb, uploadTiles[i]->texels.data(), lb);
    uploadImageLayers(ctx_, I.atlas, I.staging, uploadLayers);
  }
  // Page table and tile records of the drawn set.
  std::vector<gpu::PageNode> nodes(6);
  for (auto& n : nodes) n = {{-1, -1, -1, -1}, {-1, -1, -1, 0}};
  auto* info = static_cast<gpu::TileInfo*>(I.tiles.mapped);
  double maxSlope = 0, lo = 1e300, hi = -1e300;
  int maxLevel = 0;
  std::size_t fading = 0;
  const double fadeFrames = I.gs.fadeFrames;
  for (std::uint64_t id : order) {
    const auto& g = I.gpu.at(id);
    const auto& t = *g.tile;
    const TileKey& k = t.key;
    const double age = double(I.frameNo - g.appeared);
    const float fade = fadeFrames <= 0 ? 1.0f : float(std::min(1.0, age / fadeFrames));
    if (fade < 1.0f) ++fading;
    gpu::TileInfo& ti = info[g.layer];
    ti.key = {k.face, k.level, std::int32_t(k.x), std::int32_t(k.y)};
    ti.heights = {float(t.heightRef), float(t.minHeight), float(t.maxHeight), float(t.maxSlopeRad)};
    ti.extra = {fade, float(t.heightRef - double(nearestFloat(t.heightRef))), 0, 0};
    maxSlope = std::max(maxSlope, t.maxSlopeRad);
    lo = std::min(lo, t.minHeight);
    hi = std::max(hi, t.maxHeight);
    maxLevel = std::max(maxLevel, k.level);
    insertPageNode(nodes, k, int(g.layer));
  }
  inheritTiles(nodes);
  I.maxLevel = maxLevel;
  for (int f = 0; f < 6; ++f)
    if (nodes[f].tile.x < 0) throw Error("streaming: the root tile of face " + std::to_string(f) + " is not resident");
  std::memcpy(I.pages.mapped, nodes.data(), nodes.size() * sizeof(gpu::PageNode));
  const double R = body_.referenceRadius();
  const double margin = 0.02 * (hi - lo) + 1e-3 * R * 1e-3;
  I.rmin = R + lo - margin;
  I.rmax = R + hi + margin;
  const double m = 1.25 * maxSlope * R / I.rmin;
  I.lambda = std::sqrt(1.0 + m * m);
  I.tileCount = order.size();
  if (!uploadLayers.empty() || fading > 0 || order != I.drawn) I.sceneChanged = true;
  I.drawn = std::move(order);
  const auto t2 = clock::now();
  GpuStreamStats& st = I.last;
  st.gpuResident = I.tileCount;
  st.uploaded = uploadLayers.size();
  st.waiting = waiting;
  st.fading = fading;
  st.updateMs = std::chrono::duration<double, std::milli>(t1 - t0).count();
  st.integrateMs = std::chrono::duration<double, std::milli>(t2 - t1).count();
  st.cpu = I.streamer->stats();
  if (stats) {
    stats->streaming = true;
    stats->stream = st;
  }
}

const GpuStreamStats& Renderer::streamStats() const { return impl_->last; }

terrain::ResidentSurface Renderer::residentSurface() const {
  terrain::ResidentSurface rs(body_, impl_->bias, impl_->streamer ? impl_->streamer->settings().lod.blendStart : 0.5);
  const double fadeFrames = impl_->gs.fadeFrames;
  for (std::uint64_t id : impl_->drawn) {
    const auto& g = impl_->gpu.at(id);
    const double age = double(impl_->frameNo - g.appeared);
    rs.add(g.tile, fadeFrames <= 0 ? 1.0f : float(std::min(1.0, age / fadeFrames)));
  }
  return rs;
}

RenderImage Renderer::render(const Camera& cam, RenderStats* stats) {
  if (impl_->tileCount == 0 && !impl_->streamer) throw Error("render: call setTiles or setStreamer first");
  for (int k = 0; k < 3; ++k) {
    requireFinite("camera position", cam.position[k]);
    requireFinite("camera forward", cam.forward[k]);
  }
  requireRange("camera field of view", cam.fovYDeg, 1e-3, 179.0);
  if (impl_->streamer) integrate(cam, stats);
  // Temporal accumulation goes on while nothing drawn has changed since the last frame.
  const bool same = settings_.accumulate && impl_->haveLast && !impl_->sceneChanged &&
                    cam.position == impl_->lastCam.position && cam.forward == impl_->lastCam.forward &&
                    cam.up == impl_->lastCam.up && cam.fovYDeg == impl_->lastCam.fovYDeg &&
                    impl_->sun == impl_->lastSun;
  impl_->accumFrames = same ? std::min(impl_->accumFrames + 1, kMaxAccumulatedFrames - 1) : 0;
  impl_->lastCam = cam;
  impl_->lastSun = impl_->sun;
  impl_->haveLast = true;
  impl_->sceneChanged = false;
  const int accumulated = impl_->accumFrames + 1;  // frames in this image's mean
  const auto& w = body_.desc();
  gpu::FrameParams f{};
  {
    const glm::dvec2 j = accumulationJitter(impl_->accumFrames);
    f.accum = {float(j.x), float(j.y), float(1.0 / accumulated), 0.0f};
  }
  // Camera = hi + lo exactly: hi the float nearest each coordinate, lo the (float) remainder.
  const glm::vec3 hi = splitHigh(cam.position);
  const glm::dvec3 lo = cam.position - glm::dvec3(hi);
  const glm::dvec3 fw = glm::normalize(cam.forward);
  const glm::dvec3 right = glm::normalize(glm::cross(fw, cam.up));
  const glm::dvec3 up = glm::cross(right, fw);
  const double tanY = std::tan(0.5 * cam.fovYDeg * std::numbers::pi / 180.0);
  const double aspect = double(impl_->width) / impl_->height;
  f.cameraHi = {hi.x, hi.y, hi.z, 0};
  f.cameraLo = {float(lo.x), float(lo.y), float(lo.z), 0};
  f.right = {float(right.x), float(right.y), float(right.z), float(tanY * aspect)};
  f.up = {float(up.x), float(up.y), float(up.z), float(tanY)};
  f.forward = {float(fw.x), float(fw.y), float(fw.z), float(2.0 * tanY / impl_->height)};
  f.sun = {float(impl_->sun.x), float(impl_->sun.y), float(impl_->sun.z), 0.08f};
  const double R = body_.referenceRadius();
  f.body = {float(R), float(impl_->rmin), float(impl_->rmax),
            w.seaLevelMeters ? float(*w.seaLevelMeters) : -1e30f};
  // w: the slope bound m (tan of the steepest normal-to-radial angle, with the margin Lambda has).
  f.march = {float(impl_->lambda), float(settings_.maxSteps), float(settings_.hitFraction),
             settings_.boundAlongRay ? float(std::sqrt(std::max(impl_->lambda * impl_->lambda - 1.0, 0.0))) : -1.0f};
  // The sea follows the base ellipsoid (a sphere for spheres and shape models).
  const bool ell = w.shape.kind == terrain::ShapeKind::Ellipsoid;
  const double ea = ell ? w.shape.equatorialMeters : R, ec = ell ? ea * (1.0 - w.shape.flattening) : R;
  f.shapeParams = {ell ? 1.0f : 0.0f, float(ea), float(ec),
                   float(w.tiles.projection == terrain::Projection::Gnomonic ? 0 : 1)};
  f.tileParams = {float(w.tiles.N), float(w.tiles.pad), float(w.tiles.N + 2 * w.tiles.pad),
                  float(impl_->tileCount)};
  f.size = {impl_->width, impl_->height,
            (settings_.aux ? 1 : 0) | (settings_.bgra ? 2 : 0) | (settings_.radiance ? 4 : 0) |
                (impl_->antialias ? 8 : 0),
            0};
  f.lod = {0.0f, 0.0f, 0.0f, float(settings_.relaxation)};
  if (impl_->streamer)
    f.lod = {0.0f, float(impl_->bias), float(impl_->streamer->settings().lod.blendStart),
             float(settings_.relaxation)};
  // Camera-relative constants of the fp32 march, in double here and rounded once.
  {
    const glm::dvec3 C = cam.position;
    const double Cn = glm::length(C);
    const glm::dvec3 cd = Cn > 0 ? C / Cn : glm::dvec3(0, 0, 1);
    f.camDir = {float(cd.x), float(cd.y), float(cd.z), float(Cn)};
    const double sa = w.seaLevelMeters ? ea + *w.seaLevelMeters : ea;
    const double sc = w.seaLevelMeters ? ec + *w.seaLevelMeters : ec;
    const float hc = nearestFloat(Cn - R);
    const double Rc = R + double(hc);
    // The sea is part of the marched surface: the shell must hold it.
    const double shell = w.seaLevelMeters ? std::max(impl_->rmax, sa * (1.0 + 1e-7)) : impl_->rmax;
    f.body.z = float(shell);
    f.camAlt = {float((Cn - Rc) * (Cn + Rc)), hc, float((Cn - shell) * (Cn + shell)), 0.0f};
    f.seaK = {float(sa - R - double(hc)), float(sa * sa / (sc * sc) - 1.0), float(sa),
              w.seaLevelMeters ? 1.0f : 0.0f};
    f.levels = {std::min(impl_->maxLevel, 28), settings_.precision == MarchPrecision::Float64 ? 1 : 0, 0, 0};
    const terrain::Projection pr = w.tiles.projection;
    for (int face = 0; face < 6; ++face) {
      const terrain::FaceFrame& F = terrain::faceFrame(face);
      const double m = glm::dot(C, F.major);
      // The reference point: the camera's own projection on this face's plane (clamped to the
      // face), so A_s = A_t = 0 there; the face centre for faces the camera is behind.
      const double u0 = m > 0 ? std::clamp(glm::dot(C, F.s) / m, -1.0, 1.0) : 0.0;
      const double v0 = m > 0 ? std::clamp(glm::dot(C, F.t) / m, -1.0, 1.0) : 0.0;
      const glm::dvec3 as = F.s - u0 * F.major, at = F.t - v0 * F.major;
      const double f0s = 0.5 * (terrain::projectionFromPlane(pr, u0) + 1.0);
      const double f0t = 0.5 * (terrain::projectionFromPlane(pr, v0) + 1.0);
      const float hs = nearestFloat(f0s), ht = nearestFloat(f0t);
      gpu::vec4* q = &f.faces[5 * face];
      // (a_s, a_t and e_m themselves the shader forms from the face's axes and u0, v0.)
      q[0] = {0, 0, 0, float(glm::dot(as, C))};
      q[1] = {0, 0, 0, float(glm::dot(at, C))};
      q[2] = {0, 0, 0, float(m)};
      q[3] = {float(u0), float(v0), hs, ht};
      q[4] = {float(f0s - double(hs)), float(f0t - double(ht)), 0, 0};
    }
  }
  uploadBuffer(ctx_, impl_->frame, &f, sizeof f);
  const std::uint32_t gx = std::uint32_t((impl_->width + 7) / 8), gy = std::uint32_t((impl_->height + 7) / 8);
  ctx_.submitAndWait([&](VkCommandBuffer cb) {
    impl_->timer->begin(cb, 0);
    impl_->look->recordView(cb);  // the atmosphere's view volume (nothing without one)
    impl_->pipeline->dispatch(cb, gx, gy, 1);
    if (impl_->supersample && accumulated == 1) {  // (an accumulating image is its own antialiasing)
      vkCmdFillBuffer(cb, impl_->edges.buffer, 0, 4, 0);  // the edge count
      computeBarrier(cb);
      impl_->listEdges->dispatch(cb, gx, gy, 1);
      computeBarrier(cb);
      impl_->supersample->dispatch(cb, gx, gy, 1);
    }
    impl_->timer->end(cb, 0);
  });
  RenderImage img;
  img.width = impl_->width;
  img.height = impl_->height;
  const std::size_t n = std::size_t(img.width) * img.height;
  img.rgba.resize(n);
  img.steps.resize(n);
  downloadBuffer(ctx_, impl_->color, img.rgba.data(), n * 4);
  downloadBuffer(ctx_, impl_->steps, img.steps.data(), n * 4);
  if (settings_.aux) {
    img.aux.resize(n);
    downloadBuffer(ctx_, impl_->aux, img.aux.data(), n * 16);
  }
  if (settings_.radiance) {
    img.radiance.resize(n);
    downloadBuffer(ctx_, impl_->radiance, img.radiance.data(), n * 16);
  }
  if (stats) {
    stats->accumulated = accumulated;
    stats->gpuMs = impl_->timer->milliseconds(0);
    std::vector<std::uint32_t> s = img.steps;
    double sum = 0;
    for (auto v : s) sum += v;
    stats->stepsMean = sum / double(n);
    {
      double vsum = 0;
      std::size_t groups = 0;
      for (int y = 0; y < img.height; ++y)
        for (int x0 = 0; x0 < img.width; x0 += 8, ++groups) {
          std::uint32_t m = 0;
          for (int x = x0; x < std::min(x0 + 8, img.width); ++x) m = std::max(m, s[std::size_t(y) * img.width + x]);
          vsum += m;
        }
      stats->stepsVectorMean = vsum / double(groups);
    }
    stats->stepsMax = *std::max_element(s.begin(), s.end());
    auto p95 = s.begin() + std::ptrdiff_t(std::min(n - 1, std::size_t(0.95 * double(n))));
    std::nth_element(s.begin(), p95, s.end());  // linear, not a full sort
    stats->stepsP95 = *p95;
    stats->tiles = impl_->tileCount;
    stats->bakeMs = impl_->bakeMs;
    stats->uploadMs = impl_->uploadMs;
    stats->lutMs = impl_->look->lutMs();
    stats->lambda = impl_->lambda;
    stats->shellMin = impl_->rmin;
    stats->shellMax = impl_->rmax;
    if (impl_->streamer) {
      stats->streaming = true;
      stats->stream = impl_->last;
    }
  }
  return img;
}

}  // namespace regolith::engine
