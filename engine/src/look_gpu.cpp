// The look buffer and the atmosphere's LUTs (look_gpu.hpp).
#include "look_gpu.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstring>

#include "atmosphere_lut.comp.h"
#include "atmosphere_view.comp.h"
#include "regolith/engine/atmosphere.hpp"
#include "regolith/terrain/error.hpp"

namespace regolith::engine {

namespace {
gpu::vec4 v4(const glm::dvec3& v, double w) { return {float(v.x), float(v.y), float(v.z), float(w)}; }
// The sun's angular radius seen from 1 AU (rad): the disc drawn in the sky and the penumbra.
constexpr double kSunAngularRadius = 0.004652;
}  // namespace

int noiseSlots(const terrain::LookDesc& L, float* wavelengths) {
  std::vector<float> slots;
  for (std::size_t i = 0; i < L.materials.size() && i < REGOLITH_MAX_MATERIALS; ++i) {
    const terrain::MaterialRule& m = L.materials[i];
    const float wl = float(m.noiseWavelength);  // the value the look buffer holds
    if (m.noise > 0 && std::find(slots.begin(), slots.end(), wl) == slots.end()) slots.push_back(wl);
  }
  if (slots.size() > 4) return LookResources::kNoisePerRule;
  if (wavelengths)
    for (std::size_t j = 0; j < 4; ++j) wavelengths[j] = j < slots.size() ? slots[j] : 1.0f;
  return int(slots.size());
}

gpu::LookParams packLook(const terrain::WorldDesc& w, double R) {
  gpu::LookParams p{};
  const terrain::LookDesc& L = w.look;
  const bool ell = w.shape.kind == terrain::ShapeKind::Ellipsoid;
  const double zScale = ell ? 1.0 / (1.0 - w.shape.flattening) : 1.0;
  if (L.atmosphere) {
    const terrain::AtmosphereDesc& a = *L.atmosphere;
    p.radii = {float(R), float(R + a.thicknessMeters), float(zScale), float(a.mieG)};
    p.rayleigh = v4(a.rayleighScattering, a.rayleighScaleHeight);
    p.mieScattering = v4(a.mieScattering, a.mieScaleHeight);
    p.mieExtinction = v4(a.mieScattering + a.mieAbsorption, a.ozoneCentreMeters);
    p.ozone = v4(a.ozoneAbsorption, a.ozoneHalfWidthMeters);
    p.groundAlbedo = v4(a.groundAlbedo, 0);
  } else {
    p.radii = {float(R), float(R), float(zScale), 0};
  }
  // Exposure (Lagarde and de Rousiers 2014, the saturation-based sensitivity):
  // 1 / (1.2 * 2^EV100); EV100 = 15 renders a sunlit white diffuse surface near 1.
  const double exposure = 1.0 / (1.2 * std::exp2(L.exposureEv100));
  p.sun = v4(glm::dvec3(L.sunIlluminanceLux * exposure), kSunAngularRadius);
  p.misc = {float(L.materials.size()), L.atmosphere ? 0.0f : 0.002f, 0, 0};
  p.waterShallow = v4(L.water.shallow, L.water.depthScale);
  p.waterDeep = v4(L.water.deep, L.water.roughness);
  p.waterShore = {float(L.water.shoreWidth), 0, 0, 0};
  float wl[4] = {1, 1, 1, 1};
  noiseSlots(L, wl);
  p.noiseWavelengths = {wl[0], wl[1], wl[2], wl[3]};
  for (std::size_t i = 0; i < L.materials.size() && i < REGOLITH_MAX_MATERIALS; ++i) {
    const terrain::MaterialRule& m = L.materials[i];
    auto lim = [](double x) { return std::clamp(x, -1e9, 1e9); };
    p.materials[i].albedo = v4(m.albedo, m.roughness);
    p.materials[i].height = {float(lim(m.heightLo)), float(lim(m.heightHi)), float(m.heightFade), float(m.latitudeLift)};
    p.materials[i].slope = {float(m.slopeLo), float(m.slopeHi), float(m.slopeFade), float(m.noise)};
    p.materials[i].latitude = {float(m.latitudeLo), float(m.latitudeHi), float(m.latitudeFade), float(m.noiseWavelength)};
  }
  return p;
}

LookResources::LookResources(const Context& ctx, const terrain::WorldDesc& w, double R, bool full) : ctx_(ctx) {
  const gpu::LookParams params = packLook(w, R);
  look_ = createBuffer(ctx, sizeof params, VK_BUFFER_USAGE_UNIFORM_BUFFER_BIT, true);
  uploadBuffer(ctx, look_, &params, sizeof params);
  materials_ = full ? int(std::min<std::size_t>(w.look.materials.size(), REGOLITH_MAX_MATERIALS)) : 0;
  materialNoises_ = full ? noiseSlots(w.look, nullptr) : 0;
  atmosphere_ = full && w.look.atmosphere.has_value();
  if (atmosphere_) diffuseOrder_ = w.look.atmosphere->diffuseOrder;
  VkSamplerCreateInfo si{VK_STRUCTURE_TYPE_SAMPLER_CREATE_INFO};
  si.magFilter = si.minFilter = VK_FILTER_LINEAR;
  si.addressModeU = si.addressModeV = si.addressModeW = VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE;
  check(vkCreateSampler(ctx.device(), &si, nullptr, &sampler_), "vkCreateSampler (LUTs)");
  const AtmosphereLutSizes z = atmosphereLutSizes();
  const std::uint32_t sizes[3][2] = {{std::uint32_t(z.transmittanceW), std::uint32_t(z.transmittanceH)},
                                     {std::uint32_t(z.multiScattering), std::uint32_t(z.multiScattering)},
                                     {std::uint32_t(z.irradianceW), std::uint32_t(z.irradianceH)}};
  VkFormatProperties fp{};
  vkGetPhysicalDeviceFormatProperties(ctx.physicalDevice(), VK_FORMAT_R32G32B32A32_SFLOAT, &fp);
  const VkFormatFeatureFlags need = VK_FORMAT_FEATURE_STORAGE_IMAGE_BIT | VK_FORMAT_FEATURE_SAMPLED_IMAGE_FILTER_LINEAR_BIT;
  if (atmosphere_ && (fp.optimalTilingFeatures & need) != need)
    throw Error("this Vulkan device (" + ctx.deviceName() +
                ") cannot filter RGBA32F storage images linearly, which the atmosphere's LUTs need; "
                "render with --look plain");
  // The diffuse field has one layer per SH coefficient (a placeholder too: shaders read them all).
  const std::uint32_t layers[3] = {1, std::uint32_t(z.multiScatteringLayers), 1};
  for (int i = 0; i < 3; ++i)
    lut_[i] = createImage2DArray(ctx, atmosphere_ ? sizes[i][0] : 1, atmosphere_ ? sizes[i][1] : 1, layers[i],
                                 VK_FORMAT_R32G32B32A32_SFLOAT,
                                 VK_IMAGE_USAGE_SAMPLED_BIT | VK_IMAGE_USAGE_STORAGE_BIT);
  if (!atmosphere_) {
    const float zero[4] = {0, 0, 0, 0};
    for (auto& img : lut_)
      for (std::uint32_t l = 0; l < img.layers; ++l) uploadImageLayer(ctx, img, l, zero, sizeof zero);
    return;
  }
  const auto t0 = std::chrono::steady_clock::now();
  // In order: the transmittance; the diffuse field's isotropic start (Psi_ms, reading the
  // transmittance); kFieldIterations iterations of the field, each reading the one before, in two
  // images taken in turn so that the last lands in lut_[1]; the sky irradiance (reading the
  // transmittance and the field). Placeholders fill the bindings a pass does not read.
  Image none = createImage2DArray(ctx, 1, 1, layers[1], VK_FORMAT_R32G32B32A32_SFLOAT, VK_IMAGE_USAGE_SAMPLED_BIT);
  const float zero[4] = {0, 0, 0, 0};
  for (std::uint32_t l = 0; l < layers[1]; ++l) uploadImageLayer(ctx, none, l, zero, sizeof zero);
  Image other = createImage2DArray(ctx, sizes[1][0], sizes[1][1], layers[1], VK_FORMAT_R32G32B32A32_SFLOAT,
                                   VK_IMAGE_USAGE_SAMPLED_BIT | VK_IMAGE_USAGE_STORAGE_BIT);
  const int iterations = z.fieldIterations;
  // The field image written by step j (0: the start, 1..iterations): the last is lut_[1].
  auto field = [&](int j) -> const Image& { return (iterations - j) % 2 == 0 ? lut_[1] : other; };
  struct Step {
    std::uint32_t pass;
    const Image* read;   // binding 2
    const Image* write;  // binding 3
    int size;            // index into sizes
  };
  std::vector<Step> steps = {{0, &none, &lut_[0], 0}, {1, &none, &field(0), 1}};
  for (int j = 1; j <= iterations; ++j) steps.push_back({3, &field(j - 1), &field(j), 1});
  steps.push_back({2, &lut_[1], &lut_[2], 2});
  std::vector<std::unique_ptr<ComputePipeline>> passes;
  for (const Step& st : steps) {
    ComputePipelineDesc d;
    d.spirv = atmosphere_lut_comp_spv;
    d.words = sizeof(atmosphere_lut_comp_spv) / sizeof(std::uint32_t);
    d.bindings = {VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER, VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER,
                  VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE};
    d.specialization = {st.pass};
    auto p = std::make_unique<ComputePipeline>(ctx, d);
    p->bindBuffer(0, look_);
    p->bindImage(1, st.pass >= 1 ? lut_[0] : none, sampler_);
    p->bindImage(2, *st.read, sampler_);
    p->bindImage(3, *st.write);
    passes.push_back(std::move(p));
  }
  for (std::size_t i = 0; i < steps.size(); ++i)
    ctx.submitAndWait([&](VkCommandBuffer cb) {
      const int k = steps[i].size;
      passes[i]->dispatch(cb, (sizes[k][0] + 7) / 8, (sizes[k][1] + 7) / 8, 1);
      computeBarrier(cb);  // this LUT is complete before any later read
    });
  lutMs_ = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

void LookResources::makeView(int width, int height, const Buffer& frame) {
  const AtmosphereLutSizes z = atmosphereLutSizes();
  const std::uint32_t px = std::uint32_t(z.viewColumnPixels);
  const std::uint32_t w = atmosphere_ ? (std::uint32_t(width) + px - 1) / px : 1;
  const std::uint32_t h = atmosphere_ ? (std::uint32_t(height) + px - 1) / px : 1;
  const std::uint32_t layers = atmosphere_ ? std::uint32_t(z.viewSlices) : 1;
  for (auto& img : view_)
    img = createImage2DArray(ctx_, w, h, layers, VK_FORMAT_R32G32B32A32_SFLOAT,
                             VK_IMAGE_USAGE_SAMPLED_BIT | VK_IMAGE_USAGE_STORAGE_BIT);
  if (!atmosphere_) {
    const float zero[4] = {0, 0, 0, 0};
    for (auto& img : view_) uploadImageLayer(ctx_, img, 0, zero, sizeof zero);
    return;
  }
  ComputePipelineDesc d;
  d.spirv = atmosphere_view_comp_spv;
  d.words = sizeof(atmosphere_view_comp_spv) / sizeof(std::uint32_t);
  d.specialization = {std::uint32_t(diffuseOrder_)};
  d.bindings = {VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER, VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER,
                VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER,
                VK_DESCRIPTOR_TYPE_STORAGE_IMAGE, VK_DESCRIPTOR_TYPE_STORAGE_IMAGE};
  viewPass_ = std::make_unique<ComputePipeline>(ctx_, d);
  viewPass_->bindBuffer(0, frame);
  viewPass_->bindBuffer(1, look_);
  viewPass_->bindImage(2, lut_[0], sampler_);
  viewPass_->bindImage(3, lut_[1], sampler_);
  viewPass_->bindImage(4, view_[0]);
  viewPass_->bindImage(5, view_[1]);
  viewGroups_[0] = (w + 7) / 8;
  viewGroups_[1] = (h + 7) / 8;
  // Compiled now (lavapipe compiles at the first dispatch): no frame pays for it.
  ctx_.submitAndWait([&](VkCommandBuffer cb) { viewPass_->dispatch(cb, 1, 1, 1); });
}

void LookResources::recordView(VkCommandBuffer cb) const {
  if (!viewPass_) return;
  viewPass_->dispatch(cb, viewGroups_[0], viewGroups_[1], 1);
  computeBarrier(cb);
}

LookResources::~LookResources() {
  if (sampler_) vkDestroySampler(ctx_.device(), sampler_, nullptr);
}

std::vector<float> LookResources::download(int which) const {
  const Image& img = lut_[which];
  const VkDeviceSize bytes = VkDeviceSize(img.width) * img.height * img.layers * 16;
  Buffer b = createBuffer(ctx_, bytes, VK_BUFFER_USAGE_TRANSFER_DST_BIT, true);
  ctx_.submitAndWait([&](VkCommandBuffer cb) {
    // To TRANSFER_SRC_OPTIMAL for the copy and back to GENERAL, where the LUTs live.
    auto layout = [&](VkImageLayout from, VkImageLayout to) {
      VkImageMemoryBarrier2 ib{VK_STRUCTURE_TYPE_IMAGE_MEMORY_BARRIER_2};
      ib.srcStageMask = ib.dstStageMask = VK_PIPELINE_STAGE_2_ALL_COMMANDS_BIT;
      ib.srcAccessMask = ib.dstAccessMask = VK_ACCESS_2_MEMORY_READ_BIT | VK_ACCESS_2_MEMORY_WRITE_BIT;
      ib.oldLayout = from;
      ib.newLayout = to;
      ib.srcQueueFamilyIndex = ib.dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED;
      ib.image = img.image;
      ib.subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, img.layers};
      VkDependencyInfo dep{VK_STRUCTURE_TYPE_DEPENDENCY_INFO};
      dep.imageMemoryBarrierCount = 1;
      dep.pImageMemoryBarriers = &ib;
      vkCmdPipelineBarrier2(cb, &dep);
    };
    layout(VK_IMAGE_LAYOUT_GENERAL, VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL);
    VkBufferImageCopy r{};
    r.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, img.layers};
    r.imageExtent = {img.width, img.height, 1};
    vkCmdCopyImageToBuffer(cb, img.image, VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, b.buffer, 1, &r);
    layout(VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, VK_IMAGE_LAYOUT_GENERAL);
  });
  std::vector<float> out(std::size_t(bytes / 4));
  std::memcpy(out.data(), b.mapped, bytes);
  return out;
}

}  // namespace regolith::engine
