#pragma once
// Vulkan 1.3 context and the small RAII layer the renderer is built from: buffers, 2D-array
// images, compute pipelines and GPU timers. No window code: a surface and the instance/device
// extensions it needs come from outside (ContextOptions). Errors for a bad environment or bad
// arguments are regolith::Error with a readable message; Vulkan failures are regolith::Error
// naming the call and the VkResult.
//
// Threading: a Context may be shared between threads for submitAndWait() and the message
// accessors (both are internally synchronised). Everything else (recording into a command buffer,
// bindBuffer/bindImage, GpuTimer::begin/end) is single-threaded per object. Code that submits to
// queue() directly must not race submitAndWait() (Vulkan requires external queue sync).
#include <vulkan/vulkan.h>

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

namespace regolith::engine {

struct ContextOptions {
  // Enable VK_LAYER_KHRONOS_validation when installed (silently off if not installed; see
  // Context::validationEnabled()).
  bool validation = true;
  std::vector<std::string> instanceExtensions;  // e.g. surface extensions handed in by an app
  std::vector<std::string> deviceExtensions;    // e.g. VK_KHR_swapchain
  // Pick discrete > integrated > virtual > CPU (lavapipe). When false, the first suitable device
  // in enumeration order is taken.
  bool preferDiscrete = true;
};

class Context {
 public:
  // Throws regolith::Error when the loader, the requested extensions or a Vulkan 1.3 device with a
  // graphics+compute queue family are missing; the message lists the devices seen.
  explicit Context(const ContextOptions& options = {});
  ~Context();
  Context(const Context&) = delete;
  Context& operator=(const Context&) = delete;
  // Movable (a moved-from Context may only be destroyed or assigned to). Objects made from a
  // Context (Buffer, Image, ComputePipeline, GpuTimer) keep its VkDevice: destroy them first.
  Context(Context&&) noexcept;
  Context& operator=(Context&&) noexcept;

  VkInstance instance() const;
  VkPhysicalDevice physicalDevice() const;
  VkDevice device() const;
  VkQueue queue() const;
  uint32_t queueFamily() const;
  const VkPhysicalDeviceProperties& properties() const;
  const VkPhysicalDeviceMemoryProperties& memoryProperties() const;

  std::string deviceName() const;
  bool isCpuDevice() const;          // VK_PHYSICAL_DEVICE_TYPE_CPU (lavapipe)
  double timestampPeriodNs() const;  // limits.timestampPeriod
  uint32_t timestampValidBits() const;  // of queueFamily(); 0 = no timestamps
  bool validationEnabled() const;

  // Optional features, enabled when the device has them.
  bool supportsFloat64() const;            // shaderFloat64
  bool supportsInt64() const;              // shaderInt64
  bool supportsScalarBlockLayout() const;  // Vulkan12 scalarBlockLayout
  bool supportsBufferDeviceAddress() const;

  // Debug-utils (validation) messages of severity warning or error since creation or since
  // clearMessages(), each as "[ERROR|WARNING] <id name>: <text>".
  std::size_t messageCount() const;
  std::vector<std::string> messages() const;
  void clearMessages();

  // One-shot submission: allocates a primary command buffer, records fn into it (plus a final
  // device -> host memory barrier, so host-visible buffers can be read afterwards), submits it to
  // queue() and waits on a fence. Exceptions from fn propagate (nothing is submitted).
  void submitAndWait(const std::function<void(VkCommandBuffer)>& fn) const;

  // Index of a memory type allowed by typeBits that has all of `required`, preferring one that
  // also has `preferred`; throws Error when none has `required`.
  uint32_t findMemoryType(uint32_t typeBits, VkMemoryPropertyFlags required,
                          VkMemoryPropertyFlags preferred = 0) const;

  // Compute pipelines compiled, and those served from the compiled ones still alive: a
  // ComputePipeline whose SPIR-V, bindings, push-constant size, specialization constants and entry
  // point equal those of a live one shares its compiled pipeline (lavapipe keeps no pipeline
  // cache of its own, and compiling is where its LLVM JIT runs).
  std::size_t pipelinesCompiled() const;
  std::size_t pipelinesShared() const;

 private:
  friend class ComputePipeline;
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

struct CompiledPipeline;  // a shader module, its layouts and the compiled pipeline (context.cpp)

// Throws regolith::Error("<what> failed: VK_...") when r is not VK_SUCCESS.
void check(VkResult r, const char* what);
const char* resultName(VkResult r);

// A full execution + memory barrier between compute dispatches (and transfers): every write
// before it is visible to every read after it. Use between dependent dispatches in one command
// buffer.
void computeBarrier(VkCommandBuffer cmd);

// RAII buffer. Host-visible buffers are HOST_VISIBLE|HOST_COHERENT and stay mapped (`mapped`).
// Device-local buffers always get TRANSFER_SRC|TRANSFER_DST added to their usage so that
// uploadBuffer/downloadBuffer can go through staging.
struct Buffer {
  VkDevice device = VK_NULL_HANDLE;
  VkBuffer buffer = VK_NULL_HANDLE;
  VkDeviceMemory memory = VK_NULL_HANDLE;
  VkDeviceSize size = 0;
  void* mapped = nullptr;  // non-null exactly when host-visible

  Buffer() = default;
  ~Buffer();
  Buffer(const Buffer&) = delete;
  Buffer& operator=(const Buffer&) = delete;
  Buffer(Buffer&& o) noexcept;
  Buffer& operator=(Buffer&& o) noexcept;
  explicit operator bool() const { return buffer != VK_NULL_HANDLE; }
  void reset();
};

// size > 0. With VK_BUFFER_USAGE_SHADER_DEVICE_ADDRESS_BIT the memory is allocated with the
// device-address flag (needs supportsBufferDeviceAddress()).
Buffer createBuffer(const Context& ctx, VkDeviceSize size, VkBufferUsageFlags usage,
                    bool hostVisible);
// memcpy into the mapping when host-visible, otherwise through a staging buffer and
// vkCmdCopyBuffer (waits). offset + size must fit in dst.
void uploadBuffer(const Context& ctx, Buffer& dst, const void* data, VkDeviceSize size,
                  VkDeviceSize offset = 0);
// The reverse; call after the work that wrote src has completed (e.g. after submitAndWait).
void downloadBuffer(const Context& ctx, const Buffer& src, void* data, VkDeviceSize size,
                    VkDeviceSize offset = 0);

// RAII 2D-array image (one mip level, colour aspect) with a VK_IMAGE_VIEW_TYPE_2D_ARRAY view over
// all layers. Lives in VK_IMAGE_LAYOUT_GENERAL.
struct Image {
  VkDevice device = VK_NULL_HANDLE;
  VkImage image = VK_NULL_HANDLE;
  VkDeviceMemory memory = VK_NULL_HANDLE;
  VkImageView view = VK_NULL_HANDLE;
  VkFormat format = VK_FORMAT_UNDEFINED;
  uint32_t width = 0, height = 0, layers = 0;

  Image() = default;
  ~Image();
  Image(const Image&) = delete;
  Image& operator=(const Image&) = delete;
  Image(Image&& o) noexcept;
  Image& operator=(Image&& o) noexcept;
  explicit operator bool() const { return image != VK_NULL_HANDLE; }
  void reset();
};

// Bytes per texel of the uncompressed colour formats uploadImageLayer understands (8/16/32-bit
// UNORM/SNORM/UINT/SINT/SFLOAT/SRGB with 1-4 channels, B10G11R11, A2B10G10R10); 0 for others.
uint32_t formatTexelBytes(VkFormat format);

// TRANSFER_DST and TRANSFER_SRC are added to usage. Checks the format supports the usage (and
// the size limits) and throws Error otherwise. The image is in VK_IMAGE_LAYOUT_GENERAL on return.
Image createImage2DArray(const Context& ctx, uint32_t width, uint32_t height, uint32_t layers,
                         VkFormat format, VkImageUsageFlags usage);
// Tightly packed rows; bytes must be width * height * formatTexelBytes(format). Staging + copy,
// ordered after earlier work on the image; the image stays in GENERAL. Waits.
void uploadImageLayer(const Context& ctx, Image& img, uint32_t layer, const void* data,
                      VkDeviceSize bytes);

// Many layers in one submission: layer i of `layers` gets the bytes at staging offset i * layer
// size (tightly packed rows); staging is host-visible with TRANSFER_SRC usage. Waits.
void uploadImageLayers(const Context& ctx, Image& img, const Buffer& staging,
                       const std::vector<uint32_t>& layers);

struct ComputePipelineDesc {
  const uint32_t* spirv = nullptr;
  std::size_t words = 0;
  std::vector<VkDescriptorType> bindings;  // binding i has type bindings[i], compute stage, count 1
  uint32_t pushConstantBytes = 0;          // multiple of 4, <= maxPushConstantsSize
  std::vector<uint32_t> specialization;    // constant_id i = specialization[i] (32-bit each)
  const char* entryPoint = "main";
};

// RAII compute pipeline with its shader module, descriptor set layout, pipeline layout and a
// descriptor pool holding one set. Creation compiles the pipeline (on lavapipe this is where the
// LLVM JIT runs), so there is no separate warm-up call: construct pipelines before timing. A
// pipeline equal to a live one (Context::pipelinesShared) shares its compiled part and has a
// descriptor set of its own.
// Bindings are written immediately (no update-after-bind): bind before recording a dispatch, and
// do not rebind while a command buffer using the set is pending. Every binding must be bound
// before dispatch() records.
class ComputePipeline {
 public:
  ComputePipeline(const Context& ctx, const ComputePipelineDesc& desc);
  ~ComputePipeline();
  ComputePipeline(const ComputePipeline&) = delete;
  ComputePipeline& operator=(const ComputePipeline&) = delete;
  ComputePipeline(ComputePipeline&&) noexcept;
  ComputePipeline& operator=(ComputePipeline&&) noexcept;

  // STORAGE_BUFFER/UNIFORM_BUFFER(_DYNAMIC) bindings; the whole buffer.
  void bindBuffer(uint32_t binding, const Buffer& buffer);
  // STORAGE_IMAGE, SAMPLED_IMAGE or COMBINED_IMAGE_SAMPLER (sampler required) bindings, in
  // VK_IMAGE_LAYOUT_GENERAL.
  void bindImage(uint32_t binding, const Image& image, VkSampler sampler = VK_NULL_HANDLE);
  // Binds pipeline + set, pushes `push` (pushConstantBytes of it; required when > 0), dispatches.
  void dispatch(VkCommandBuffer cmd, uint32_t gx, uint32_t gy, uint32_t gz,
                const void* push = nullptr) const;

  VkPipeline pipeline() const { return pipeline_; }
  VkPipelineLayout layout() const { return layout_; }
  VkDescriptorSet descriptorSet() const { return set_; }

 private:
  void destroy() noexcept;
  VkDevice device_ = VK_NULL_HANDLE;
  std::shared_ptr<const CompiledPipeline> compiled_;  // owns the module, layouts and pipeline
  VkDescriptorSetLayout setLayout_ = VK_NULL_HANDLE;  // compiled_'s, not owned
  VkPipelineLayout layout_ = VK_NULL_HANDLE;          // compiled_'s, not owned
  VkPipeline pipeline_ = VK_NULL_HANDLE;              // compiled_'s, not owned
  VkDescriptorPool pool_ = VK_NULL_HANDLE;
  VkDescriptorSet set_ = VK_NULL_HANDLE;
  std::vector<VkDescriptorType> bindings_;
  std::vector<bool> bound_;
  uint32_t pushBytes_ = 0;
  uint32_t maxGroups_[3] = {0, 0, 0};
  uint64_t maxStorageRange_ = 0;
  uint64_t maxUniformRange_ = 0;
};

// Timestamp query pool with 2 * pairs queries. begin()/end() record timestamps (after all
// earlier commands complete, ALL_COMMANDS stage) around the commands to time; begin() also resets
// the pair's queries in the command buffer, so a pair can be reused across submissions.
// milliseconds() waits (up to 30 s, then throws) for the results of the last submission of that
// pair; the command buffer must have been submitted.
class GpuTimer {
 public:
  explicit GpuTimer(const Context& ctx, uint32_t pairs = 8);
  ~GpuTimer();
  GpuTimer(const GpuTimer&) = delete;
  GpuTimer& operator=(const GpuTimer&) = delete;
  GpuTimer(GpuTimer&&) noexcept;
  GpuTimer& operator=(GpuTimer&&) noexcept;

  void begin(VkCommandBuffer cmd, uint32_t pair);
  void end(VkCommandBuffer cmd, uint32_t pair);
  double milliseconds(uint32_t pair) const;
  uint32_t pairs() const { return pairs_; }

 private:
  void checkPair(uint32_t pair, const char* what) const;
  VkDevice device_ = VK_NULL_HANDLE;
  VkQueryPool pool_ = VK_NULL_HANDLE;
  uint32_t pairs_ = 0;
  double periodNs_ = 1.0;
  uint64_t mask_ = ~uint64_t{0};
  std::vector<uint8_t> state_;  // per pair: 0 unused, 1 begun, 2 ended
};

}  // namespace regolith::engine
