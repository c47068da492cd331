// GPU tier: regolith::engine on lavapipe (or whatever Vulkan 1.3 device there is). Every test runs
// against one Context per process with the validation layer on, and checks in TearDown that the
// layer stayed silent (ctest runs each test in its own process, so each test checks its own work).
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "regolith/engine/context.hpp"
#include "regolith/engine/glsl.hpp"
#include "regolith/terrain/error.hpp"

// Build-time SPIR-V (regolith_add_shaders); the --vn headers need <cstdint> first.
#include "scale.comp.h"
#include "texel_fetch.comp.h"

namespace re = regolith::engine;

namespace {

// Vulkan programs want a private runtime dir (XDG_RUNTIME_DIR); scripts/test.sh sets one,
// a bare ctest run may not. Returns the folder it made ("" when XDG_RUNTIME_DIR was set).
std::string ensureRuntimeDir() {
  const char* d = std::getenv("XDG_RUNTIME_DIR");
  if (d && *d) return {};
  char tmpl[] = "/tmp/regolith-xdg-XXXXXX";
  const char* made = mkdtemp(tmpl);  // mode 0700
  if (!made) return {};
  setenv("XDG_RUNTIME_DIR", made, 1);
  return made;
}

std::string readFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream os;
  os << in.rdbuf();
  return os.str();
}

std::string join(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& m : v) s += "  " + m + "\n";
  return s;
}

struct ScalePush {
  float factor;
  uint32_t n;
};

constexpr uint32_t kCount = 100000;

std::vector<float> scaleInput() {
  std::vector<float> v(kCount);
  for (uint32_t i = 0; i < kCount; ++i) v[i] = static_cast<float>(i) * 0.37f - 1234.5f;
  return v;
}

class Gpu : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    madeRuntimeDir_ = ensureRuntimeDir();
    ctx_ = std::make_unique<re::Context>();
  }
  static void TearDownTestSuite() {
    ctx_.reset();
    if (!madeRuntimeDir_.empty()) {
      unsetenv("XDG_RUNTIME_DIR");
      std::filesystem::remove_all(madeRuntimeDir_);
    }
  }
  void SetUp() override { ctx_->clearMessages(); }
  void TearDown() override {
    EXPECT_EQ(ctx_->messageCount(), 0u) << "validation messages:\n" << join(ctx_->messages());
  }
  static re::Context& ctx() { return *ctx_; }

 private:
  static std::unique_ptr<re::Context> ctx_;
  static std::string madeRuntimeDir_;
};
std::unique_ptr<re::Context> Gpu::ctx_;
std::string Gpu::madeRuntimeDir_;

}  // namespace

TEST_F(Gpu, ContextCreatesOnVulkan13Device) {
  const auto& p = ctx().properties();
  std::cout << "device: " << ctx().deviceName() << " (Vulkan " << VK_API_VERSION_MAJOR(p.apiVersion)
            << "." << VK_API_VERSION_MINOR(p.apiVersion) << "." << VK_API_VERSION_PATCH(p.apiVersion)
            << ", " << (ctx().isCpuDevice() ? "CPU" : "GPU") << "), queue family "
            << ctx().queueFamily() << ", validation " << (ctx().validationEnabled() ? "on" : "off")
            << ", float64 " << ctx().supportsFloat64() << ", int64 " << ctx().supportsInt64()
            << ", scalarBlockLayout " << ctx().supportsScalarBlockLayout()
            << ", bufferDeviceAddress " << ctx().supportsBufferDeviceAddress() << "\n"
            << "limits: maxComputeWorkGroupInvocations "
            << p.limits.maxComputeWorkGroupInvocations << ", maxStorageBufferRange "
            << p.limits.maxStorageBufferRange << ", maxPushConstantsSize "
            << p.limits.maxPushConstantsSize << ", maxImageDimension2D "
            << p.limits.maxImageDimension2D << ", maxImageArrayLayers "
            << p.limits.maxImageArrayLayers << ", timestampPeriod " << ctx().timestampPeriodNs()
            << " ns, timestampValidBits " << ctx().timestampValidBits() << "\n";
  EXPECT_NE(ctx().instance(), VK_NULL_HANDLE);
  EXPECT_NE(ctx().physicalDevice(), VK_NULL_HANDLE);
  EXPECT_NE(ctx().device(), VK_NULL_HANDLE);
  EXPECT_NE(ctx().queue(), VK_NULL_HANDLE);
  EXPECT_GE(p.apiVersion, VK_API_VERSION_1_3);
  EXPECT_FALSE(ctx().deviceName().empty());
  EXPECT_GT(ctx().timestampPeriodNs(), 0.0);
  if (ctx().isCpuDevice()) {
    // lavapipe has both.
    EXPECT_TRUE(ctx().supportsFloat64());
    EXPECT_TRUE(ctx().supportsInt64());
  }
}

TEST_F(Gpu, ValidationLayerIsOnAndReportsErrors) {
  if (!ctx().validationEnabled()) GTEST_SKIP() << "VK_LAYER_KHRONOS_validation is not installed";
  // A deliberate misuse, so we know the messenger really collects: anisotropy without the
  // samplerAnisotropy feature (which the context does not enable). Drivers create it anyway.
  VkSamplerCreateInfo si{VK_STRUCTURE_TYPE_SAMPLER_CREATE_INFO};
  si.anisotropyEnable = VK_TRUE;
  si.maxAnisotropy = 4.0f;
  VkSampler sampler = VK_NULL_HANDLE;
  vkCreateSampler(ctx().device(), &si, nullptr, &sampler);
  if (sampler) vkDestroySampler(ctx().device(), sampler, nullptr);
  ASSERT_GE(ctx().messageCount(), 1u);
  bool named = false;
  for (const auto& m : ctx().messages()) named |= m.find("anisotropy") != std::string::npos;
  EXPECT_TRUE(named) << join(ctx().messages());
  ctx().clearMessages();
}

TEST_F(Gpu, MissingDeviceExtensionNamesDevicesAndLavapipe) {
  re::ContextOptions o;
  o.validation = false;
  o.deviceExtensions = {"VK_REGOLITH_no_such_extension"};
  try {
    re::Context c(o);
    FAIL() << "expected regolith::Error";
  } catch (const regolith::Error& e) {
    const std::string w = e.what();
    EXPECT_NE(w.find("Vulkan 1.3"), std::string::npos) << w;
    EXPECT_NE(w.find("VK_REGOLITH_no_such_extension"), std::string::npos) << w;
    EXPECT_NE(w.find(ctx().deviceName()), std::string::npos) << w;
    EXPECT_NE(w.find("apt-get install mesa-vulkan-drivers libvulkan1"), std::string::npos) << w;
  }
  re::ContextOptions bad;
  bad.instanceExtensions = {"VK_REGOLITH_no_such_instance_extension"};
  EXPECT_THROW(re::Context c(bad), regolith::Error);
}

TEST_F(Gpu, BuildTimeShaderScalesBufferExactly) {
  const std::vector<float> in = scaleInput();
  re::Buffer buf = re::createBuffer(ctx(), kCount * sizeof(float),
                                    VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, /*hostVisible=*/false);
  EXPECT_EQ(buf.mapped, nullptr);
  re::uploadBuffer(ctx(), buf, in.data(), buf.size);

  re::ComputePipelineDesc d;
  d.spirv = scale_comp_spv;
  d.words = sizeof(scale_comp_spv) / sizeof(uint32_t);
  d.bindings = {VK_DESCRIPTOR_TYPE_STORAGE_BUFFER};
  d.pushConstantBytes = sizeof(ScalePush);
  re::ComputePipeline pipe(ctx(), d);
  pipe.bindBuffer(0, buf);
  const ScalePush push{2.5f, kCount};
  ctx().submitAndWait([&](VkCommandBuffer cmd) { pipe.dispatch(cmd, (kCount + 63) / 64, 1, 1, &push); });

  std::vector<float> out(kCount);
  re::downloadBuffer(ctx(), buf, out.data(), buf.size);
  uint32_t bad = 0;
  for (uint32_t i = 0; i < kCount; ++i) bad += out[i] != in[i] * 2.5f;
  EXPECT_EQ(bad, 0u);
}

TEST_F(Gpu, RuntimeShaderWithIncludeAndSpecializationScalesExactly) {
  const std::string src = R"(#version 460
#include "scale_common.glsl"
layout(local_size_x = 128) in;
layout(constant_id = 0) const uint N = 1;
layout(std430, binding = 0) buffer Data { float v[]; };
layout(push_constant) uniform Push { float factor; } pc;
void main() {
  uint i = gl_GlobalInvocationID.x;
  if (i < N) v[i] = scaleValue(v[i], pc.factor);
}
)";
  const std::vector<uint32_t> spirv =
      re::compileGlsl(src, "runtime_scale.comp", VK_SHADER_STAGE_COMPUTE_BIT, {REGOLITH_GPU_SHADER_DIR});
  ASSERT_GT(spirv.size(), 5u);
  EXPECT_EQ(spirv[0], 0x07230203u);

  const std::vector<float> in = scaleInput();
  re::Buffer buf = re::createBuffer(ctx(), kCount * sizeof(float),
                                    VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, /*hostVisible=*/true);
  ASSERT_NE(buf.mapped, nullptr);
  re::uploadBuffer(ctx(), buf, in.data(), buf.size);

  re::ComputePipelineDesc d;
  d.spirv = spirv.data();
  d.words = spirv.size();
  d.bindings = {VK_DESCRIPTOR_TYPE_STORAGE_BUFFER};
  d.pushConstantBytes = sizeof(float);
  d.specialization = {kCount - 7};  // the last 7 values stay as they are
  re::ComputePipeline pipe(ctx(), d);
  pipe.bindBuffer(0, buf);
  const float factor = -0.75f;
  ctx().submitAndWait([&](VkCommandBuffer cmd) { pipe.dispatch(cmd, (kCount + 127) / 128, 1, 1, &factor); });

  std::vector<float> out(kCount);
  re::downloadBuffer(ctx(), buf, out.data(), buf.size);
  uint32_t bad = 0;
  for (uint32_t i = 0; i < kCount; ++i) bad += out[i] != (i < kCount - 7 ? in[i] * factor : in[i]);
  EXPECT_EQ(bad, 0u);
}

TEST_F(Gpu, RuntimeCompileMatchesGlslangValidator) {
  const std::string dir = REGOLITH_GPU_SHADER_DIR;
  const std::vector<uint32_t> spirv =
      re::compileGlsl(readFile(dir + "/scale.comp"), dir + "/scale.comp", VK_SHADER_STAGE_COMPUTE_BIT, {dir});
  const std::vector<uint32_t> built(std::begin(scale_comp_spv), std::end(scale_comp_spv));
  EXPECT_EQ(spirv, built);
}

TEST_F(Gpu, ImageArrayUploadThenTexelFetchIsExact) {
  constexpr uint32_t w = 37, h = 19, layers = 3;
  re::Image img = re::createImage2DArray(ctx(), w, h, layers, VK_FORMAT_R32G32B32A32_SFLOAT,
                                         VK_IMAGE_USAGE_SAMPLED_BIT);
  EXPECT_EQ(img.layers, layers);
  std::vector<float> all(std::size_t{w} * h * layers * 4);
  for (uint32_t l = 0; l < layers; ++l) {
    for (uint32_t y = 0; y < h; ++y) {
      for (uint32_t x = 0; x < w; ++x) {
        for (uint32_t c = 0; c < 4; ++c) {
          all[(((std::size_t{l} * h + y) * w + x) * 4) + c] =
              static_cast<float>(x) + 100.0f * static_cast<float>(y) +
              10000.0f * static_cast<float>(l) + 0.25f * static_cast<float>(c) - 7.125f;
        }
      }
    }
  }
  const std::size_t layerFloats = std::size_t{w} * h * 4;
  for (uint32_t l = 0; l < layers; ++l) {
    re::uploadImageLayer(ctx(), img, l, all.data() + l * layerFloats, layerFloats * sizeof(float));
  }
  EXPECT_THROW(re::uploadImageLayer(ctx(), img, layers, all.data(), layerFloats * sizeof(float)),
               regolith::Error);
  EXPECT_THROW(re::uploadImageLayer(ctx(), img, 0, all.data(), 16), regolith::Error);

  VkSamplerCreateInfo si{VK_STRUCTURE_TYPE_SAMPLER_CREATE_INFO};
  si.magFilter = VK_FILTER_NEAREST;
  si.minFilter = VK_FILTER_NEAREST;
  si.addressModeU = si.addressModeV = si.addressModeW = VK_SAMPLER_ADDRESS_MODE_CLAMP_TO_EDGE;
  VkSampler sampler = VK_NULL_HANDLE;
  re::check(vkCreateSampler(ctx().device(), &si, nullptr, &sampler), "vkCreateSampler");

  re::Buffer out = re::createBuffer(ctx(), all.size() * sizeof(float),
                                    VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, /*hostVisible=*/false);
  re::ComputePipelineDesc d;
  d.spirv = texel_fetch_comp_spv;
  d.words = sizeof(texel_fetch_comp_spv) / sizeof(uint32_t);
  d.bindings = {VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER};
  {
    re::ComputePipeline pipe(ctx(), d);
    EXPECT_THROW(pipe.bindImage(0, img), regolith::Error);  // combined sampler needs a sampler
    pipe.bindImage(0, img, sampler);
    EXPECT_THROW(ctx().submitAndWait([&](VkCommandBuffer cmd) { pipe.dispatch(cmd, 1, 1, 1); }),
                 regolith::Error);  // binding 1 not bound yet: nothing is submitted
    pipe.bindBuffer(1, out);
    ctx().submitAndWait([&](VkCommandBuffer cmd) { pipe.dispatch(cmd, (w + 7) / 8, (h + 7) / 8, layers); });
  }
  vkDestroySampler(ctx().device(), sampler, nullptr);

  std::vector<float> got(all.size());
  re::downloadBuffer(ctx(), out, got.data(), out.size);
  std::size_t bad = 0;
  for (std::size_t i = 0; i < all.size(); ++i) bad += got[i] != all[i];
  EXPECT_EQ(bad, 0u);
}

TEST_F(Gpu, GpuTimerGivesPositiveFiniteTime) {
  const std::vector<float> in = scaleInput();
  re::Buffer buf = re::createBuffer(ctx(), kCount * sizeof(float),
                                    VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, /*hostVisible=*/true);
  re::uploadBuffer(ctx(), buf, in.data(), buf.size);
  re::ComputePipelineDesc d;
  d.spirv = scale_comp_spv;
  d.words = sizeof(scale_comp_spv) / sizeof(uint32_t);
  d.bindings = {VK_DESCRIPTOR_TYPE_STORAGE_BUFFER};
  d.pushConstantBytes = sizeof(ScalePush);
  re::ComputePipeline pipe(ctx(), d);
  pipe.bindBuffer(0, buf);

  re::GpuTimer timer(ctx(), 2);
  EXPECT_THROW((void)timer.milliseconds(0), regolith::Error);  // nothing recorded yet
  const ScalePush push{1.0f, kCount};
  for (int round = 0; round < 2; ++round) {  // the second round reuses both pairs
    ctx().submitAndWait([&](VkCommandBuffer cmd) {
      timer.begin(cmd, 0);
      pipe.dispatch(cmd, (kCount + 63) / 64, 1, 1, &push);
      timer.end(cmd, 0);
      re::computeBarrier(cmd);
      timer.begin(cmd, 1);
      for (int k = 0; k < 4; ++k) {
        pipe.dispatch(cmd, (kCount + 63) / 64, 1, 1, &push);
        re::computeBarrier(cmd);
      }
      timer.end(cmd, 1);
    });
    const double one = timer.milliseconds(0), four = timer.milliseconds(1);
    std::cout << "round " << round << ": 1 dispatch " << one << " ms, 4 dispatches " << four << " ms\n";
    EXPECT_TRUE(std::isfinite(one));
    EXPECT_GT(one, 0.0);
    EXPECT_LT(one, 10000.0);
    EXPECT_TRUE(std::isfinite(four));
    EXPECT_GT(four, 0.0);
  }
  EXPECT_THROW(timer.begin(VK_NULL_HANDLE, 2), regolith::Error);
}

TEST_F(Gpu, CompileGlslBrokenSourceThrowsWithGlslangMessage) {
  const std::string src = "#version 460\nlayout(local_size_x = 1) in;\nvoid main() {\n  float x = undefinedThing;\n}\n";
  try {
    (void)re::compileGlsl(src, "broken.comp");
    FAIL() << "expected regolith::Error";
  } catch (const regolith::Error& e) {
    const std::string w = e.what();
    EXPECT_NE(w.find("broken.comp"), std::string::npos) << w;
    EXPECT_NE(w.find("undefinedThing"), std::string::npos) << w;
    EXPECT_NE(w.find("undeclared identifier"), std::string::npos) << w;
  }
  // A missing include names the file and the folders searched.
  try {
    (void)re::compileGlsl("#version 460\n#include \"nope.glsl\"\nvoid main() {}\n", "inc.comp",
                          VK_SHADER_STAGE_COMPUTE_BIT, {REGOLITH_GPU_SHADER_DIR});
    FAIL() << "expected regolith::Error";
  } catch (const regolith::Error& e) {
    const std::string w = e.what();
    EXPECT_NE(w.find("nope.glsl"), std::string::npos) << w;
  }
  EXPECT_THROW((void)re::compileGlsl(src, "x", VK_SHADER_STAGE_ALL), regolith::Error);
}

TEST_F(Gpu, CompileGlslIsThreadSafe) {
  const std::string src = readFile(std::string(REGOLITH_GPU_SHADER_DIR) + "/texel_fetch.comp");
  const std::vector<uint32_t> ref = re::compileGlsl(src, "texel_fetch.comp");
  std::vector<std::vector<uint32_t>> got(4);
  std::vector<std::thread> threads;
  for (std::size_t t = 0; t < got.size(); ++t) {
    threads.emplace_back([&, t] {
      for (int k = 0; k < 5; ++k) got[t] = re::compileGlsl(src, "texel_fetch.comp");
    });
  }
  for (auto& th : threads) th.join();
  for (const auto& g : got) EXPECT_EQ(g, ref);
  const std::vector<uint32_t> built(std::begin(texel_fetch_comp_spv), std::end(texel_fetch_comp_spv));
  EXPECT_EQ(ref, built);
}

TEST_F(Gpu, BadArgumentsThrowReadableErrors) {
  EXPECT_THROW(re::createBuffer(ctx(), 0, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true), regolith::Error);
  re::Buffer small = re::createBuffer(ctx(), 16, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
  float data[8] = {};
  try {
    re::uploadBuffer(ctx(), small, data, sizeof(data), 0);
    FAIL() << "expected regolith::Error";
  } catch (const regolith::Error& e) {
    EXPECT_NE(std::string(e.what()).find("buffer size 16"), std::string::npos) << e.what();
  }
  EXPECT_THROW(re::createImage2DArray(ctx(), 0, 4, 1, VK_FORMAT_R32_SFLOAT, VK_IMAGE_USAGE_SAMPLED_BIT),
               regolith::Error);
  const uint32_t notSpirv[4] = {1, 2, 3, 4};
  re::ComputePipelineDesc d;
  d.spirv = notSpirv;
  d.words = 4;
  EXPECT_THROW(re::ComputePipeline(ctx(), d), regolith::Error);
}
