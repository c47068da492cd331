#pragma once
// The GPU side of the look (terrain/look.hpp): the look buffer the raymarcher reads and the
// atmosphere's LUTs, built in compute passes (atmosphere_lut.comp) when the renderer is made.
#include <memory>

#include "gpu_types.h"
#include "regolith/engine/context.hpp"
#include "regolith/terrain/world.hpp"

namespace regolith::engine {

class LookResources {
 public:
  // full: the full look (Look::Full); otherwise only the bindings (1 x 1 placeholders) are made.
  LookResources(const Context& ctx, const terrain::WorldDesc& world, double referenceRadius, bool full);
  ~LookResources();
  LookResources(const LookResources&) = delete;
  LookResources& operator=(const LookResources&) = delete;

  const Buffer& buffer() const { return look_; }
  const Image& transmittance() const { return lut_[0]; }
  const Image& multiScattering() const { return lut_[1]; }
  const Image& irradiance() const { return lut_[2]; }
  // The view volume (atmosphere_view.comp): made for an image size, bound to the renderer's
  // frame buffer, recorded before each frame's march. Placeholders without an atmosphere.
  void makeView(int width, int height, const Buffer& frame);
  void recordView(VkCommandBuffer cb) const;
  const Image& viewInscatter() const { return view_[0]; }
  const Image& viewTransmittance() const { return view_[1]; }
  VkSampler sampler() const { return sampler_; }
  bool atmosphere() const { return atmosphere_; }
  // The diffuse field's SH bands that view rays read (AtmosphereDesc::diffuseOrder; 4 without air).
  int diffuseOrder() const { return diffuseOrder_; }
  int materials() const { return materials_; }
  // The material rules' distinct noise wavelengths, each evaluated once per pixel (0: no rule has
  // noise; kNoisePerRule: more than the look buffer's 4 slots, each rule evaluates its own).
  int materialNoises() const { return materialNoises_; }
  static constexpr int kNoisePerRule = 5;
  double lutMs() const { return lutMs_; }
  // The LUTs back on the CPU (for tests), rows of RGBA floats.
  std::vector<float> download(int which) const;

 private:
  const Context& ctx_;
  Buffer look_;
  Image lut_[3];
  Image view_[2];
  std::unique_ptr<ComputePipeline> viewPass_;
  std::uint32_t viewGroups_[2] = {0, 0};
  VkSampler sampler_ = VK_NULL_HANDLE;
  bool atmosphere_ = false;
  int diffuseOrder_ = 4;
  int materials_ = 0;
  int materialNoises_ = 0;
  double lutMs_ = 0;
};

// The look buffer's contents for a world (exposure folded into the sun's illuminance).
gpu::LookParams packLook(const terrain::WorldDesc& world, double referenceRadius);
// The distinct noise wavelengths of a look's material rules (those with noise > 0), in rule order,
// into wavelengths[0..3] when given (unused slots 1); their count, or kNoisePerRule above 4.
int noiseSlots(const terrain::LookDesc& look, float* wavelengths);

}  // namespace regolith::engine
