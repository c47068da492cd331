#include "regolith/engine/context.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <mutex>
#include <sstream>
#include <thread>
#include <utility>

#include "regolith/terrain/error.hpp"

namespace regolith::engine {

// ---------------------------------------------------------------------------------------------
// Results and small helpers

const char* resultName(VkResult r) {
  switch (r) {
#define REGOLITH_CASE(x) \
  case x: return #x;
    REGOLITH_CASE(VK_SUCCESS)
    REGOLITH_CASE(VK_NOT_READY)
    REGOLITH_CASE(VK_TIMEOUT)
    REGOLITH_CASE(VK_EVENT_SET)
    REGOLITH_CASE(VK_EVENT_RESET)
    REGOLITH_CASE(VK_INCOMPLETE)
    REGOLITH_CASE(VK_ERROR_OUT_OF_HOST_MEMORY)
    REGOLITH_CASE(VK_ERROR_OUT_OF_DEVICE_MEMORY)
    REGOLITH_CASE(VK_ERROR_INITIALIZATION_FAILED)
    REGOLITH_CASE(VK_ERROR_DEVICE_LOST)
    REGOLITH_CASE(VK_ERROR_MEMORY_MAP_FAILED)
    REGOLITH_CASE(VK_ERROR_LAYER_NOT_PRESENT)
    REGOLITH_CASE(VK_ERROR_EXTENSION_NOT_PRESENT)
    REGOLITH_CASE(VK_ERROR_FEATURE_NOT_PRESENT)
    REGOLITH_CASE(VK_ERROR_INCOMPATIBLE_DRIVER)
    REGOLITH_CASE(VK_ERROR_TOO_MANY_OBJECTS)
    REGOLITH_CASE(VK_ERROR_FORMAT_NOT_SUPPORTED)
    REGOLITH_CASE(VK_ERROR_FRAGMENTED_POOL)
    REGOLITH_CASE(VK_ERROR_UNKNOWN)
    REGOLITH_CASE(VK_ERROR_OUT_OF_POOL_MEMORY)
    REGOLITH_CASE(VK_ERROR_INVALID_EXTERNAL_HANDLE)
    REGOLITH_CASE(VK_ERROR_FRAGMENTATION)
    REGOLITH_CASE(VK_ERROR_INVALID_OPAQUE_CAPTURE_ADDRESS)
    REGOLITH_CASE(VK_PIPELINE_COMPILE_REQUIRED)
    REGOLITH_CASE(VK_ERROR_SURFACE_LOST_KHR)
    REGOLITH_CASE(VK_ERROR_NATIVE_WINDOW_IN_USE_KHR)
    REGOLITH_CASE(VK_SUBOPTIMAL_KHR)
    REGOLITH_CASE(VK_ERROR_OUT_OF_DATE_KHR)
    REGOLITH_CASE(VK_ERROR_VALIDATION_FAILED_EXT)
#undef REGOLITH_CASE
    default: return "VK_RESULT_UNKNOWN";
  }
}

void check(VkResult r, const char* what) {
  if (r != VK_SUCCESS) {
    throw Error(std::string(what) + " failed: " + resultName(r) + " (" +
                std::to_string(static_cast<int>(r)) + ")");
  }
}

namespace {

std::string versionString(uint32_t v) {
  return std::to_string(VK_API_VERSION_MAJOR(v)) + "." + std::to_string(VK_API_VERSION_MINOR(v)) +
         "." + std::to_string(VK_API_VERSION_PATCH(v));
}

const char* deviceTypeName(VkPhysicalDeviceType t) {
  switch (t) {
    case VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU: return "discrete GPU";
    case VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU: return "integrated GPU";
    case VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU: return "virtual GPU";
    case VK_PHYSICAL_DEVICE_TYPE_CPU: return "CPU";
    default: return "other";
  }
}

int typeRank(VkPhysicalDeviceType t) {
  switch (t) {
    case VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU: return 0;
    case VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU: return 1;
    case VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU: return 2;
    case VK_PHYSICAL_DEVICE_TYPE_CPU: return 3;
    default: return 4;
  }
}

bool hasName(const std::vector<std::string>& names, const std::string& n) {
  return std::find(names.begin(), names.end(), n) != names.end();
}

void addUnique(std::vector<std::string>& names, const std::string& n) {
  if (!hasName(names, n)) names.push_back(n);
}

std::string joinNames(const std::vector<std::string>& names) {
  std::string s;
  for (std::size_t i = 0; i < names.size(); ++i) s += (i ? ", " : "") + names[i];
  return s;
}

std::vector<const char*> cStrings(const std::vector<std::string>& names) {
  std::vector<const char*> out;
  out.reserve(names.size());
  for (const auto& n : names) out.push_back(n.c_str());
  return out;
}

std::vector<std::string> instanceExtensionNames(const char* layer) {
  uint32_t n = 0;
  check(vkEnumerateInstanceExtensionProperties(layer, &n, nullptr),
        "vkEnumerateInstanceExtensionProperties");
  std::vector<VkExtensionProperties> props(n);
  check(vkEnumerateInstanceExtensionProperties(layer, &n, props.data()),
        "vkEnumerateInstanceExtensionProperties");
  std::vector<std::string> out;
  for (uint32_t i = 0; i < n; ++i) out.emplace_back(props[i].extensionName);
  return out;
}

std::vector<std::string> deviceExtensionNames(VkPhysicalDevice pd) {
  uint32_t n = 0;
  check(vkEnumerateDeviceExtensionProperties(pd, nullptr, &n, nullptr),
        "vkEnumerateDeviceExtensionProperties");
  std::vector<VkExtensionProperties> props(n);
  check(vkEnumerateDeviceExtensionProperties(pd, nullptr, &n, props.data()),
        "vkEnumerateDeviceExtensionProperties");
  std::vector<std::string> out;
  for (uint32_t i = 0; i < n; ++i) out.emplace_back(props[i].extensionName);
  return out;
}

constexpr const char* kValidationLayer = "VK_LAYER_KHRONOS_validation";
constexpr const char* kLavapipeHint =
    "Without a GPU driver, install the CPU implementation lavapipe (Debian/Ubuntu: "
    "apt-get install mesa-vulkan-drivers libvulkan1).";

struct DeviceFeatures {
  VkPhysicalDeviceFeatures2 core{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2};
  VkPhysicalDeviceVulkan12Features v12{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_2_FEATURES};
  VkPhysicalDeviceVulkan13Features v13{VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_VULKAN_1_3_FEATURES};
  DeviceFeatures() {
    core.pNext = &v12;
    v12.pNext = &v13;
  }
  DeviceFeatures(const DeviceFeatures&) = delete;
  DeviceFeatures& operator=(const DeviceFeatures&) = delete;
};

}  // namespace

// ---------------------------------------------------------------------------------------------
// Context

struct Context::Impl {
  VkInstance instance = VK_NULL_HANDLE;
  VkDebugUtilsMessengerEXT messenger = VK_NULL_HANDLE;
  VkPhysicalDevice physical = VK_NULL_HANDLE;
  VkDevice device = VK_NULL_HANDLE;
  VkQueue queue = VK_NULL_HANDLE;
  uint32_t family = 0;
  uint32_t timestampBits = 0;
  VkPhysicalDeviceProperties props{};
  VkPhysicalDeviceMemoryProperties memProps{};
  bool validation = false;
  bool float64 = false, int64 = false, scalarBlock = false, bda = false;

  // submitAndWait state
  mutable std::mutex submitMutex;
  VkCommandPool pool = VK_NULL_HANDLE;
  VkFence fence = VK_NULL_HANDLE;

  // debug-utils messages
  mutable std::mutex msgMutex;
  std::vector<std::string> msgs;

  // Compiled pipelines still in use, by their description (ComputePipeline shares them).
  mutable std::mutex pipelineMutex;
  std::vector<std::weak_ptr<const CompiledPipeline>> pipelines;
  std::size_t compiled = 0, shared = 0;

  static VKAPI_ATTR VkBool32 VKAPI_CALL onMessage(
      VkDebugUtilsMessageSeverityFlagBitsEXT severity, VkDebugUtilsMessageTypeFlagsEXT,
      const VkDebugUtilsMessengerCallbackDataEXT* data, void* user) {
    auto* self = static_cast<Impl*>(user);
    std::string m = (severity & VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT) ? "[ERROR] "
                                                                                 : "[WARNING] ";
    if (data && data->pMessageIdName) m += std::string(data->pMessageIdName) + ": ";
    if (data && data->pMessage) m += data->pMessage;
    std::lock_guard lock(self->msgMutex);
    self->msgs.push_back(std::move(m));
    return VK_FALSE;
  }

  // Messages that arrive while tearing down (leaked objects are reported by vkDestroyDevice)
  // can no longer be read through the Context, so they go to stderr.
  void destroy() noexcept {
    std::size_t before = 0;
    {
      std::lock_guard lock(msgMutex);
      before = msgs.size();
    }
    if (device) {
      vkDeviceWaitIdle(device);
      if (fence) vkDestroyFence(device, fence, nullptr);
      if (pool) vkDestroyCommandPool(device, pool, nullptr);
      vkDestroyDevice(device, nullptr);
    }
    if (messenger) {
      auto destroyFn = reinterpret_cast<PFN_vkDestroyDebugUtilsMessengerEXT>(
          vkGetInstanceProcAddr(instance, "vkDestroyDebugUtilsMessengerEXT"));
      if (destroyFn) destroyFn(instance, messenger, nullptr);
    }
    if (instance) vkDestroyInstance(instance, nullptr);
    {
      std::lock_guard lock(msgMutex);
      for (std::size_t i = before; i < msgs.size(); ++i) {
        std::fprintf(stderr, "regolith::engine: during Context destruction: %s\n", msgs[i].c_str());
      }
    }
    device = VK_NULL_HANDLE;
    messenger = VK_NULL_HANDLE;
    instance = VK_NULL_HANDLE;
  }

  void createInstance(const ContextOptions& opt);
  void pickDevice(const ContextOptions& opt, std::vector<std::string>& deviceExts);
  void createDevice(const std::vector<std::string>& deviceExts);
};

void Context::Impl::createInstance(const ContextOptions& opt) {
  uint32_t loaderVersion = VK_API_VERSION_1_0;
  auto enumerateVersion = reinterpret_cast<PFN_vkEnumerateInstanceVersion>(
      vkGetInstanceProcAddr(VK_NULL_HANDLE, "vkEnumerateInstanceVersion"));
  if (enumerateVersion) check(enumerateVersion(&loaderVersion), "vkEnumerateInstanceVersion");
  if (loaderVersion < VK_API_VERSION_1_3) {
    throw Error("regolith::engine needs a Vulkan 1.3 loader, found " + versionString(loaderVersion) +
                ". Install a newer Vulkan loader (Debian: apt-get install libvulkan1).");
  }

  uint32_t nLayers = 0;
  check(vkEnumerateInstanceLayerProperties(&nLayers, nullptr), "vkEnumerateInstanceLayerProperties");
  std::vector<VkLayerProperties> layers(nLayers);
  check(vkEnumerateInstanceLayerProperties(&nLayers, layers.data()),
        "vkEnumerateInstanceLayerProperties");
  bool haveLayer = false;
  for (const auto& l : layers) haveLayer |= std::strcmp(l.layerName, kValidationLayer) == 0;

  std::vector<std::string> available = instanceExtensionNames(nullptr);
  validation = opt.validation && haveLayer;
  if (validation) {
    for (const auto& e : instanceExtensionNames(kValidationLayer)) addUnique(available, e);
  }
  const bool debugUtils = validation && hasName(available, VK_EXT_DEBUG_UTILS_EXTENSION_NAME);

  std::vector<std::string> exts;
  std::vector<std::string> missing;
  for (const auto& e : opt.instanceExtensions) {
    if (hasName(available, e)) {
      addUnique(exts, e);
    } else {
      addUnique(missing, e);
    }
  }
  if (!missing.empty()) {
    throw Error("Vulkan instance extension(s) not available: " + joinNames(missing) +
                " (ContextOptions::instanceExtensions). Available: " + joinNames(available));
  }
  if (debugUtils) addUnique(exts, VK_EXT_DEBUG_UTILS_EXTENSION_NAME);
  VkInstanceCreateFlags flags = 0;
  if (hasName(available, "VK_KHR_portability_enumeration")) {
    addUnique(exts, "VK_KHR_portability_enumeration");  // lists MoltenVK-style devices too
    flags |= 0x00000001;  // VK_INSTANCE_CREATE_ENUMERATE_PORTABILITY_BIT_KHR
  }

  VkApplicationInfo app{VK_STRUCTURE_TYPE_APPLICATION_INFO};
  app.pApplicationName = "regolith";
  app.applicationVersion = VK_MAKE_API_VERSION(0, 0, 1, 0);
  app.pEngineName = "regolith::engine";
  app.engineVersion = VK_MAKE_API_VERSION(0, 0, 1, 0);
  app.apiVersion = VK_API_VERSION_1_3;

  VkDebugUtilsMessengerCreateInfoEXT dbg{VK_STRUCTURE_TYPE_DEBUG_UTILS_MESSENGER_CREATE_INFO_EXT};
  dbg.messageSeverity = VK_DEBUG_UTILS_MESSAGE_SEVERITY_WARNING_BIT_EXT |
                        VK_DEBUG_UTILS_MESSAGE_SEVERITY_ERROR_BIT_EXT;
  dbg.messageType = VK_DEBUG_UTILS_MESSAGE_TYPE_GENERAL_BIT_EXT |
                    VK_DEBUG_UTILS_MESSAGE_TYPE_VALIDATION_BIT_EXT |
                    VK_DEBUG_UTILS_MESSAGE_TYPE_PERFORMANCE_BIT_EXT;
  dbg.pfnUserCallback = &Impl::onMessage;
  dbg.pUserData = this;

  const std::vector<const char*> extPtrs = cStrings(exts);
  const char* layerName = kValidationLayer;
  VkInstanceCreateInfo ci{VK_STRUCTURE_TYPE_INSTANCE_CREATE_INFO};
  ci.pNext = debugUtils ? &dbg : nullptr;  // also catches messages from vkCreate/DestroyInstance
  ci.flags = flags;
  ci.pApplicationInfo = &app;
  ci.enabledLayerCount = validation ? 1u : 0u;
  ci.ppEnabledLayerNames = validation ? &layerName : nullptr;
  ci.enabledExtensionCount = static_cast<uint32_t>(extPtrs.size());
  ci.ppEnabledExtensionNames = extPtrs.data();
  const VkResult r = vkCreateInstance(&ci, nullptr, &instance);
  if (r == VK_ERROR_INCOMPATIBLE_DRIVER) {
    instance = VK_NULL_HANDLE;
    throw Error(std::string("vkCreateInstance found no Vulkan driver (VK_ERROR_INCOMPATIBLE_DRIVER); "
                            "regolith::engine needs a Vulkan 1.3 device with a compute queue. ") +
                kLavapipeHint);
  }
  if (r != VK_SUCCESS) instance = VK_NULL_HANDLE;
  check(r, "vkCreateInstance");

  if (debugUtils) {
    auto createFn = reinterpret_cast<PFN_vkCreateDebugUtilsMessengerEXT>(
        vkGetInstanceProcAddr(instance, "vkCreateDebugUtilsMessengerEXT"));
    if (createFn) check(createFn(instance, &dbg, nullptr, &messenger), "vkCreateDebugUtilsMessengerEXT");
  }
}

void Context::Impl::pickDevice(const ContextOptions& opt, std::vector<std::string>& deviceExts) {
  // A loader whose drivers all fail to start reports VK_ERROR_INITIALIZATION_FAILED here: that
  // is "no device" too, and gets the same message.
  std::string seen;
  uint32_t n = 0;
  VkResult er = vkEnumeratePhysicalDevices(instance, &n, nullptr);
  std::vector<VkPhysicalDevice> devices(er == VK_SUCCESS ? n : 0);
  if (er == VK_SUCCESS && n) er = vkEnumeratePhysicalDevices(instance, &n, devices.data());
  if (er != VK_SUCCESS && er != VK_INCOMPLETE) {
    seen = std::string("none (vkEnumeratePhysicalDevices returned ") + resultName(er) + ")";
    n = 0;
  }
  n = std::min(n, static_cast<uint32_t>(devices.size()));

  int bestRank = 1 << 30;
  for (uint32_t i = 0; i < n; ++i) {
    VkPhysicalDevice pd = devices[i];
    VkPhysicalDeviceProperties p{};
    vkGetPhysicalDeviceProperties(pd, &p);
    std::vector<std::string> why;
    if (p.apiVersion < VK_API_VERSION_1_3) why.push_back("API version below 1.3");

    uint32_t nq = 0;
    vkGetPhysicalDeviceQueueFamilyProperties(pd, &nq, nullptr);
    std::vector<VkQueueFamilyProperties> qf(nq);
    vkGetPhysicalDeviceQueueFamilyProperties(pd, &nq, qf.data());
    int fam = -1;
    const VkQueueFlags want = VK_QUEUE_GRAPHICS_BIT | VK_QUEUE_COMPUTE_BIT;
    for (uint32_t q = 0; q < nq && fam < 0; ++q) {
      if ((qf[q].queueFlags & want) == want && qf[q].queueCount > 0) fam = static_cast<int>(q);
    }
    if (fam < 0) why.push_back("no graphics+compute queue family");

    std::vector<std::string> exts = deviceExtensionNames(pd);
    std::vector<std::string> missing;
    for (const auto& e : opt.deviceExtensions) {
      if (!hasName(exts, e)) addUnique(missing, e);
    }
    if (!missing.empty()) why.push_back("missing device extension(s) " + joinNames(missing));

    if (p.apiVersion >= VK_API_VERSION_1_3) {
      DeviceFeatures f;
      vkGetPhysicalDeviceFeatures2(pd, &f.core);
      std::vector<std::string> feats;
      if (!f.v13.synchronization2) feats.emplace_back("synchronization2");
      if (!f.v13.maintenance4) feats.emplace_back("maintenance4");
      if (!f.v12.hostQueryReset) feats.emplace_back("hostQueryReset");
      if (!feats.empty()) why.push_back("missing feature(s) " + joinNames(feats));
    }

    seen += std::string(seen.empty() ? "" : "; ") + "'" + p.deviceName + "' (" +
            deviceTypeName(p.deviceType) + ", Vulkan " + versionString(p.apiVersion) + ")" +
            (why.empty() ? "" : ": " + joinNames(why));
    if (!why.empty()) continue;
    const int rank = opt.preferDiscrete ? typeRank(p.deviceType) : 0;
    if (rank < bestRank) {
      bestRank = rank;
      physical = pd;
      family = static_cast<uint32_t>(fam);
      timestampBits = qf[static_cast<uint32_t>(fam)].timestampValidBits;
      props = p;
      deviceExts.clear();
      for (const auto& e : opt.deviceExtensions) addUnique(deviceExts, e);
      if (hasName(exts, "VK_KHR_portability_subset")) addUnique(deviceExts, "VK_KHR_portability_subset");
    }
  }
  if (!physical) {
    std::string what = "no suitable Vulkan device: regolith::engine looks for a Vulkan 1.3 device "
                       "with a graphics+compute queue family (features synchronization2, maintenance4, "
                       "hostQueryReset";
    if (!opt.deviceExtensions.empty()) what += "; extensions " + joinNames(opt.deviceExtensions);
    what += "). Devices seen: " + (seen.empty() ? std::string("none") : seen) + ". " + kLavapipeHint;
    throw Error(what);
  }
  vkGetPhysicalDeviceMemoryProperties(physical, &memProps);
}

void Context::Impl::createDevice(const std::vector<std::string>& deviceExts) {
  DeviceFeatures have;
  vkGetPhysicalDeviceFeatures2(physical, &have.core);

  DeviceFeatures on;
  on.v13.synchronization2 = VK_TRUE;
  on.v13.maintenance4 = VK_TRUE;  // glslang's LocalSizeId under SPIR-V 1.6 needs it
  on.v12.hostQueryReset = VK_TRUE;
  on.v12.scalarBlockLayout = have.v12.scalarBlockLayout;
  on.v12.bufferDeviceAddress = have.v12.bufferDeviceAddress;
  on.core.features.shaderFloat64 = have.core.features.shaderFloat64;
  on.core.features.shaderInt64 = have.core.features.shaderInt64;
  scalarBlock = have.v12.scalarBlockLayout == VK_TRUE;
  bda = have.v12.bufferDeviceAddress == VK_TRUE;
  float64 = have.core.features.shaderFloat64 == VK_TRUE;
  int64 = have.core.features.shaderInt64 == VK_TRUE;

  const float priority = 1.0f;
  VkDeviceQueueCreateInfo qci{VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO};
  qci.queueFamilyIndex = family;
  qci.queueCount = 1;
  qci.pQueuePriorities = &priority;

  const std::vector<const char*> extPtrs = cStrings(deviceExts);
  VkDeviceCreateInfo ci{VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO};
  ci.pNext = &on.core;
  ci.queueCreateInfoCount = 1;
  ci.pQueueCreateInfos = &qci;
  ci.enabledExtensionCount = static_cast<uint32_t>(extPtrs.size());
  ci.ppEnabledExtensionNames = extPtrs.data();
  const VkResult r = vkCreateDevice(physical, &ci, nullptr, &device);
  if (r != VK_SUCCESS) device = VK_NULL_HANDLE;
  check(r, "vkCreateDevice");
  vkGetDeviceQueue(device, family, 0, &queue);

  VkCommandPoolCreateInfo pci{VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO};
  pci.flags = VK_COMMAND_POOL_CREATE_TRANSIENT_BIT | VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT;
  pci.queueFamilyIndex = family;
  check(vkCreateCommandPool(device, &pci, nullptr, &pool), "vkCreateCommandPool");
  VkFenceCreateInfo fci{VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
  check(vkCreateFence(device, &fci, nullptr, &fence), "vkCreateFence");
}

Context::Context(const ContextOptions& options) : impl_(std::make_unique<Impl>()) {
  try {
    impl_->createInstance(options);
    std::vector<std::string> deviceExts;
    impl_->pickDevice(options, deviceExts);
    impl_->createDevice(deviceExts);
  } catch (...) {
    impl_->destroy();
    throw;
  }
}

Context::~Context() {
  if (impl_) impl_->destroy();
}
Context::Context(Context&&) noexcept = default;
Context& Context::operator=(Context&& o) noexcept {
  if (this != &o) {
    if (impl_) impl_->destroy();
    impl_ = std::move(o.impl_);
  }
  return *this;
}

VkInstance Context::instance() const { return impl_->instance; }
VkPhysicalDevice Context::physicalDevice() const { return impl_->physical; }
VkDevice Context::device() const { return impl_->device; }
VkQueue Context::queue() const { return impl_->queue; }
uint32_t Context::queueFamily() const { return impl_->family; }
const VkPhysicalDeviceProperties& Context::properties() const { return impl_->props; }
const VkPhysicalDeviceMemoryProperties& Context::memoryProperties() const { return impl_->memProps; }
std::string Context::deviceName() const { return impl_->props.deviceName; }
bool Context::isCpuDevice() const { return impl_->props.deviceType == VK_PHYSICAL_DEVICE_TYPE_CPU; }
double Context::timestampPeriodNs() const { return impl_->props.limits.timestampPeriod; }
uint32_t Context::timestampValidBits() const { return impl_->timestampBits; }
bool Context::validationEnabled() const { return impl_->validation; }
bool Context::supportsFloat64() const { return impl_->float64; }
bool Context::supportsInt64() const { return impl_->int64; }
bool Context::supportsScalarBlockLayout() const { return impl_->scalarBlock; }
bool Context::supportsBufferDeviceAddress() const { return impl_->bda; }

std::size_t Context::messageCount() const {
  std::lock_guard lock(impl_->msgMutex);
  return impl_->msgs.size();
}
std::vector<std::string> Context::messages() const {
  std::lock_guard lock(impl_->msgMutex);
  return impl_->msgs;
}
void Context::clearMessages() {
  std::lock_guard lock(impl_->msgMutex);
  impl_->msgs.clear();
}

uint32_t Context::findMemoryType(uint32_t typeBits, VkMemoryPropertyFlags required,
                                 VkMemoryPropertyFlags preferred) const {
  const auto& mp = impl_->memProps;
  for (int pass = 0; pass < 2; ++pass) {
    const VkMemoryPropertyFlags want = pass == 0 ? (required | preferred) : required;
    for (uint32_t i = 0; i < mp.memoryTypeCount; ++i) {
      if ((typeBits & (1u << i)) && (mp.memoryTypes[i].propertyFlags & want) == want) return i;
    }
  }
  std::ostringstream os;
  os << "no Vulkan memory type with property flags 0x" << std::hex << required
     << " among the allowed types 0x" << typeBits << " on '" << deviceName() << "'";
  throw Error(os.str());
}

void Context::submitAndWait(const std::function<void(VkCommandBuffer)>& fn) const {
  Impl& s = *impl_;
  std::lock_guard lock(s.submitMutex);
  VkCommandBufferAllocateInfo ai{VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO};
  ai.commandPool = s.pool;
  ai.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
  ai.commandBufferCount = 1;
  VkCommandBuffer cmd = VK_NULL_HANDLE;
  check(vkAllocateCommandBuffers(s.device, &ai, &cmd), "vkAllocateCommandBuffers");
  struct Free {
    VkDevice d;
    VkCommandPool p;
    VkCommandBuffer c;
    ~Free() { vkFreeCommandBuffers(d, p, 1, &c); }
  } guard{s.device, s.pool, cmd};

  VkCommandBufferBeginInfo bi{VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
  bi.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
  check(vkBeginCommandBuffer(cmd, &bi), "vkBeginCommandBuffer");

  // Everything earlier on the queue (previous submissions) happens-before and is visible to this
  // one; everything in this one is visible to the host after the fence wait.
  VkMemoryBarrier2 mb{VK_STRUCTURE_TYPE_MEMORY_BARRIER_2};
  mb.srcStageMask = VK_PIPELINE_STAGE_2_ALL_COMMANDS_BIT;
  mb.srcAccessMask = VK_ACCESS_2_MEMORY_WRITE_BIT;
  mb.dstStageMask = VK_PIPELINE_STAGE_2_ALL_COMMANDS_BIT;
  mb.dstAccessMask = VK_ACCESS_2_MEMORY_READ_BIT | VK_ACCESS_2_MEMORY_WRITE_BIT;
  VkDependencyInfo dep{VK_STRUCTURE_TYPE_DEPENDENCY_INFO};
  dep.memoryBarrierCount = 1;
  dep.pMemoryBarriers = &mb;
  vkCmdPipelineBarrier2(cmd, &dep);

  fn(cmd);

  mb.dstStageMask = VK_PIPELINE_STAGE_2_HOST_BIT;
  mb.dstAccessMask = VK_ACCESS_2_HOST_READ_BIT;
  vkCmdPipelineBarrier2(cmd, &dep);
  check(vkEndCommandBuffer(cmd), "vkEndCommandBuffer");

  VkCommandBufferSubmitInfo cbi{VK_STRUCTURE_TYPE_COMMAND_BUFFER_SUBMIT_INFO};
  cbi.commandBuffer = cmd;
  VkSubmitInfo2 si{VK_STRUCTURE_TYPE_SUBMIT_INFO_2};
  si.commandBufferInfoCount = 1;
  si.pCommandBufferInfos = &cbi;
  check(vkResetFences(s.device, 1, &s.fence), "vkResetFences");
  check(vkQueueSubmit2(s.queue, 1, &si, s.fence), "vkQueueSubmit2");
  check(vkWaitForFences(s.device, 1, &s.fence, VK_TRUE, UINT64_MAX), "vkWaitForFences");
}

void computeBarrier(VkCommandBuffer cmd) {
  VkMemoryBarrier2 mb{VK_STRUCTURE_TYPE_MEMORY_BARRIER_2};
  mb.srcStageMask = VK_PIPELINE_STAGE_2_COMPUTE_SHADER_BIT | VK_PIPELINE_STAGE_2_ALL_TRANSFER_BIT;
  mb.srcAccessMask = VK_ACCESS_2_SHADER_WRITE_BIT | VK_ACCESS_2_TRANSFER_WRITE_BIT;
  mb.dstStageMask = VK_PIPELINE_STAGE_2_COMPUTE_SHADER_BIT | VK_PIPELINE_STAGE_2_ALL_TRANSFER_BIT;
  mb.dstAccessMask = VK_ACCESS_2_SHADER_READ_BIT | VK_ACCESS_2_SHADER_WRITE_BIT |
                     VK_ACCESS_2_TRANSFER_READ_BIT | VK_ACCESS_2_TRANSFER_WRITE_BIT;
  VkDependencyInfo dep{VK_STRUCTURE_TYPE_DEPENDENCY_INFO};
  dep.memoryBarrierCount = 1;
  dep.pMemoryBarriers = &mb;
  vkCmdPipelineBarrier2(cmd, &dep);
}

// ---------------------------------------------------------------------------------------------
// Buffer

Buffer::~Buffer() { reset(); }
Buffer::Buffer(Buffer&& o) noexcept
    : device(std::exchange(o.device, VK_NULL_HANDLE)),
      buffer(std::exchange(o.buffer, VK_NULL_HANDLE)),
      memory(std::exchange(o.memory, VK_NULL_HANDLE)),
      size(std::exchange(o.size, 0)),
      mapped(std::exchange(o.mapped, nullptr)) {}
Buffer& Buffer::operator=(Buffer&& o) noexcept {
  if (this != &o) {
    reset();
    device = std::exchange(o.device, VK_NULL_HANDLE);
    buffer = std::exchange(o.buffer, VK_NULL_HANDLE);
    memory = std::exchange(o.memory, VK_NULL_HANDLE);
    size = std::exchange(o.size, 0);
    mapped = std::exchange(o.mapped, nullptr);
  }
  return *this;
}
void Buffer::reset() {
  if (device) {
    if (buffer) vkDestroyBuffer(device, buffer, nullptr);
    if (memory) vkFreeMemory(device, memory, nullptr);  // unmaps implicitly
  }
  device = VK_NULL_HANDLE;
  buffer = VK_NULL_HANDLE;
  memory = VK_NULL_HANDLE;
  size = 0;
  mapped = nullptr;
}

Buffer createBuffer(const Context& ctx, VkDeviceSize size, VkBufferUsageFlags usage,
                    bool hostVisible) {
  if (size == 0) throw Error("createBuffer: size must be > 0, got 0");
  const bool wantAddress = (usage & VK_BUFFER_USAGE_SHADER_DEVICE_ADDRESS_BIT) != 0;
  if (wantAddress && !ctx.supportsBufferDeviceAddress()) {
    throw Error("createBuffer: VK_BUFFER_USAGE_SHADER_DEVICE_ADDRESS_BIT needs bufferDeviceAddress, "
                "which '" + ctx.deviceName() + "' does not support");
  }
  if (!hostVisible) usage |= VK_BUFFER_USAGE_TRANSFER_SRC_BIT | VK_BUFFER_USAGE_TRANSFER_DST_BIT;

  Buffer b;
  b.device = ctx.device();
  b.size = size;
  VkBufferCreateInfo ci{VK_STRUCTURE_TYPE_BUFFER_CREATE_INFO};
  ci.size = size;
  ci.usage = usage;
  ci.sharingMode = VK_SHARING_MODE_EXCLUSIVE;
  check(vkCreateBuffer(b.device, &ci, nullptr, &b.buffer), "vkCreateBuffer");

  VkMemoryRequirements req{};
  vkGetBufferMemoryRequirements(b.device, b.buffer, &req);
  VkMemoryAllocateInfo ai{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO};
  ai.allocationSize = req.size;
  ai.memoryTypeIndex =
      hostVisible
          ? ctx.findMemoryType(req.memoryTypeBits,
                               VK_MEMORY_PROPERTY_HOST_VISIBLE_BIT | VK_MEMORY_PROPERTY_HOST_COHERENT_BIT,
                               VK_MEMORY_PROPERTY_HOST_CACHED_BIT)
          : ctx.findMemoryType(req.memoryTypeBits, VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT);
  VkMemoryAllocateFlagsInfo fi{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_FLAGS_INFO};
  fi.flags = VK_MEMORY_ALLOCATE_DEVICE_ADDRESS_BIT;
  if (wantAddress) ai.pNext = &fi;
  const VkResult r = vkAllocateMemory(b.device, &ai, nullptr, &b.memory);
  if (r != VK_SUCCESS) {
    b.memory = VK_NULL_HANDLE;
    throw Error("createBuffer: cannot allocate " + std::to_string(size) + " bytes of " +
                (hostVisible ? "host-visible" : "device-local") + " memory on '" + ctx.deviceName() +
                "': " + resultName(r));
  }
  check(vkBindBufferMemory(b.device, b.buffer, b.memory, 0), "vkBindBufferMemory");
  if (hostVisible) check(vkMapMemory(b.device, b.memory, 0, VK_WHOLE_SIZE, 0, &b.mapped), "vkMapMemory");
  return b;
}

namespace {
void checkRange(const char* fn, const Buffer& b, const void* data, VkDeviceSize size,
                VkDeviceSize offset) {
  if (!b) throw Error(std::string(fn) + ": the buffer is empty (moved-from or default-constructed)");
  if (!data && size) throw Error(std::string(fn) + ": data is null");
  if (offset > b.size || size > b.size - offset) {
    throw Error(std::string(fn) + ": offset + size must be <= buffer size " + std::to_string(b.size) +
                ", got " + std::to_string(offset) + " + " + std::to_string(size));
  }
}
}  // namespace

void uploadBuffer(const Context& ctx, Buffer& dst, const void* data, VkDeviceSize size,
                  VkDeviceSize offset) {
  checkRange("uploadBuffer", dst, data, size, offset);
  if (size == 0) return;
  if (dst.mapped) {
    std::memcpy(static_cast<char*>(dst.mapped) + offset, data, size);
    return;
  }
  Buffer staging = createBuffer(ctx, size, VK_BUFFER_USAGE_TRANSFER_SRC_BIT, true);
  std::memcpy(staging.mapped, data, size);
  ctx.submitAndWait([&](VkCommandBuffer cmd) {
    VkBufferCopy region{0, offset, size};
    vkCmdCopyBuffer(cmd, staging.buffer, dst.buffer, 1, &region);
  });
}

void downloadBuffer(const Context& ctx, const Buffer& src, void* data, VkDeviceSize size,
                    VkDeviceSize offset) {
  checkRange("downloadBuffer", src, data, size, offset);
  if (size == 0) return;
  if (src.mapped) {
    std::memcpy(data, static_cast<const char*>(src.mapped) + offset, size);
    return;
  }
  Buffer staging = createBuffer(ctx, size, VK_BUFFER_USAGE_TRANSFER_DST_BIT, true);
  ctx.submitAndWait([&](VkCommandBuffer cmd) {
    VkBufferCopy region{offset, 0, size};
    vkCmdCopyBuffer(cmd, src.buffer, staging.buffer, 1, &region);
  });
  std::memcpy(data, staging.mapped, size);
}

// ---------------------------------------------------------------------------------------------
// Image

Image::~Image() { reset(); }
Image::Image(Image&& o) noexcept
    : device(std::exchange(o.device, VK_NULL_HANDLE)),
      image(std::exchange(o.image, VK_NULL_HANDLE)),
      memory(std::exchange(o.memory, VK_NULL_HANDLE)),
      view(std::exchange(o.view, VK_NULL_HANDLE)),
      format(std::exchange(o.format, VK_FORMAT_UNDEFINED)),
      width(std::exchange(o.width, 0)),
      height(std::exchange(o.height, 0)),
      layers(std::exchange(o.layers, 0)) {}
Image& Image::operator=(Image&& o) noexcept {
  if (this != &o) {
    reset();
    device = std::exchange(o.device, VK_NULL_HANDLE);
    image = std::exchange(o.image, VK_NULL_HANDLE);
    memory = std::exchange(o.memory, VK_NULL_HANDLE);
    view = std::exchange(o.view, VK_NULL_HANDLE);
    format = std::exchange(o.format, VK_FORMAT_UNDEFINED);
    width = std::exchange(o.width, 0);
    height = std::exchange(o.height, 0);
    layers = std::exchange(o.layers, 0);
  }
  return *this;
}
void Image::reset() {
  if (device) {
    if (view) vkDestroyImageView(device, view, nullptr);
    if (image) vkDestroyImage(device, image, nullptr);
    if (memory) vkFreeMemory(device, memory, nullptr);
  }
  device = VK_NULL_HANDLE;
  image = VK_NULL_HANDLE;
  memory = VK_NULL_HANDLE;
  view = VK_NULL_HANDLE;
  format = VK_FORMAT_UNDEFINED;
  width = height = layers = 0;
}

uint32_t formatTexelBytes(VkFormat f) {
  switch (f) {
    case VK_FORMAT_R8_UNORM: case VK_FORMAT_R8_SNORM: case VK_FORMAT_R8_UINT:
    case VK_FORMAT_R8_SINT: case VK_FORMAT_R8_SRGB:
      return 1;
    case VK_FORMAT_R8G8_UNORM: case VK_FORMAT_R8G8_SNORM: case VK_FORMAT_R8G8_UINT:
    case VK_FORMAT_R8G8_SINT: case VK_FORMAT_R8G8_SRGB:
    case VK_FORMAT_R16_UNORM: case VK_FORMAT_R16_SNORM: case VK_FORMAT_R16_UINT:
    case VK_FORMAT_R16_SINT: case VK_FORMAT_R16_SFLOAT:
      return 2;
    case VK_FORMAT_R8G8B8A8_UNORM: case VK_FORMAT_R8G8B8A8_SNORM: case VK_FORMAT_R8G8B8A8_UINT:
    case VK_FORMAT_R8G8B8A8_SINT: case VK_FORMAT_R8G8B8A8_SRGB:
    case VK_FORMAT_B8G8R8A8_UNORM: case VK_FORMAT_B8G8R8A8_SRGB:
    case VK_FORMAT_R16G16_UNORM: case VK_FORMAT_R16G16_SNORM: case VK_FORMAT_R16G16_UINT:
    case VK_FORMAT_R16G16_SINT: case VK_FORMAT_R16G16_SFLOAT:
    case VK_FORMAT_R32_UINT: case VK_FORMAT_R32_SINT: case VK_FORMAT_R32_SFLOAT:
    case VK_FORMAT_B10G11R11_UFLOAT_PACK32: case VK_FORMAT_A2B10G10R10_UNORM_PACK32:
    case VK_FORMAT_A2B10G10R10_UINT_PACK32:
      return 4;
    case VK_FORMAT_R16G16B16A16_UNORM: case VK_FORMAT_R16G16B16A16_SNORM:
    case VK_FORMAT_R16G16B16A16_UINT: case VK_FORMAT_R16G16B16A16_SINT:
    case VK_FORMAT_R16G16B16A16_SFLOAT:
    case VK_FORMAT_R32G32_UINT: case VK_FORMAT_R32G32_SINT: case VK_FORMAT_R32G32_SFLOAT:
      return 8;
    case VK_FORMAT_R32G32B32A32_UINT: case VK_FORMAT_R32G32B32A32_SINT:
    case VK_FORMAT_R32G32B32A32_SFLOAT:
      return 16;
    default:
      return 0;
  }
}

namespace {
// Layout transition of layers [firstLayer, firstLayer + layerCount) of the colour aspect.
void imageBarrier(VkCommandBuffer cmd, VkImage image, VkImageLayout from, VkImageLayout to,
                  VkPipelineStageFlags2 srcStage, VkAccessFlags2 srcAccess,
                  VkPipelineStageFlags2 dstStage, VkAccessFlags2 dstAccess,
                  uint32_t firstLayer = 0, uint32_t layerCount = VK_REMAINING_ARRAY_LAYERS) {
  VkImageMemoryBarrier2 b{VK_STRUCTURE_TYPE_IMAGE_MEMORY_BARRIER_2};
  b.srcStageMask = srcStage;
  b.srcAccessMask = srcAccess;
  b.dstStageMask = dstStage;
  b.dstAccessMask = dstAccess;
  b.oldLayout = from;
  b.newLayout = to;
  b.srcQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED;
  b.dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED;
  b.image = image;
  b.subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, firstLayer, layerCount};
  VkDependencyInfo dep{VK_STRUCTURE_TYPE_DEPENDENCY_INFO};
  dep.imageMemoryBarrierCount = 1;
  dep.pImageMemoryBarriers = &b;
  vkCmdPipelineBarrier2(cmd, &dep);
}
}  // namespace

Image createImage2DArray(const Context& ctx, uint32_t width, uint32_t height, uint32_t layers,
                         VkFormat format, VkImageUsageFlags usage) {
  const auto& lim = ctx.properties().limits;
  requireRange("createImage2DArray width", width, 1u, lim.maxImageDimension2D);
  requireRange("createImage2DArray height", height, 1u, lim.maxImageDimension2D);
  requireRange("createImage2DArray layers", layers, 1u, lim.maxImageArrayLayers);
  usage |= VK_IMAGE_USAGE_TRANSFER_DST_BIT | VK_IMAGE_USAGE_TRANSFER_SRC_BIT;

  VkImageFormatProperties fp{};
  const VkResult fr = vkGetPhysicalDeviceImageFormatProperties(
      ctx.physicalDevice(), format, VK_IMAGE_TYPE_2D, VK_IMAGE_TILING_OPTIMAL, usage, 0, &fp);
  if (fr != VK_SUCCESS) {
    std::ostringstream os;
    os << "createImage2DArray: VkFormat " << static_cast<int>(format) << " with usage 0x" << std::hex
       << usage << " is not supported for optimal-tiling 2D images on '" << ctx.deviceName()
       << "' (" << resultName(fr) << ")";
    throw Error(os.str());
  }
  if (width > fp.maxExtent.width || height > fp.maxExtent.height || layers > fp.maxArrayLayers) {
    throw Error("createImage2DArray: " + std::to_string(width) + "x" + std::to_string(height) + "x" +
                std::to_string(layers) + " exceeds the format's limit " +
                std::to_string(fp.maxExtent.width) + "x" + std::to_string(fp.maxExtent.height) + "x" +
                std::to_string(fp.maxArrayLayers) + " on '" + ctx.deviceName() + "'");
  }

  Image img;
  img.device = ctx.device();
  img.format = format;
  img.width = width;
  img.height = height;
  img.layers = layers;
  VkImageCreateInfo ci{VK_STRUCTURE_TYPE_IMAGE_CREATE_INFO};
  ci.imageType = VK_IMAGE_TYPE_2D;
  ci.format = format;
  ci.extent = {width, height, 1};
  ci.mipLevels = 1;
  ci.arrayLayers = layers;
  ci.samples = VK_SAMPLE_COUNT_1_BIT;
  ci.tiling = VK_IMAGE_TILING_OPTIMAL;
  ci.usage = usage;
  ci.sharingMode = VK_SHARING_MODE_EXCLUSIVE;
  ci.initialLayout = VK_IMAGE_LAYOUT_UNDEFINED;
  check(vkCreateImage(img.device, &ci, nullptr, &img.image), "vkCreateImage");

  VkMemoryRequirements req{};
  vkGetImageMemoryRequirements(img.device, img.image, &req);
  VkMemoryAllocateInfo ai{VK_STRUCTURE_TYPE_MEMORY_ALLOCATE_INFO};
  ai.allocationSize = req.size;
  ai.memoryTypeIndex = ctx.findMemoryType(req.memoryTypeBits, VK_MEMORY_PROPERTY_DEVICE_LOCAL_BIT);
  const VkResult r = vkAllocateMemory(img.device, &ai, nullptr, &img.memory);
  if (r != VK_SUCCESS) {
    img.memory = VK_NULL_HANDLE;
    throw Error("createImage2DArray: cannot allocate " + std::to_string(req.size) +
                " bytes of device memory on '" + ctx.deviceName() + "': " + resultName(r));
  }
  check(vkBindImageMemory(img.device, img.image, img.memory, 0), "vkBindImageMemory");

  VkImageViewCreateInfo vi{VK_STRUCTURE_TYPE_IMAGE_VIEW_CREATE_INFO};
  vi.image = img.image;
  vi.viewType = VK_IMAGE_VIEW_TYPE_2D_ARRAY;
  vi.format = format;
  vi.subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, layers};
  check(vkCreateImageView(img.device, &vi, nullptr, &img.view), "vkCreateImageView");

  ctx.submitAndWait([&](VkCommandBuffer cmd) {
    imageBarrier(cmd, img.image, VK_IMAGE_LAYOUT_UNDEFINED, VK_IMAGE_LAYOUT_GENERAL,
                 VK_PIPELINE_STAGE_2_NONE, 0,
                 VK_PIPELINE_STAGE_2_ALL_COMMANDS_BIT,
                 VK_ACCESS_2_MEMORY_READ_BIT | VK_ACCESS_2_MEMORY_WRITE_BIT);
  });
  return img;
}

void uploadImageLayer(const Context& ctx, Image& img, uint32_t layer, const void* data,
                      VkDeviceSize bytes) {
  if (!img) throw Error("uploadImageLayer: the image is empty (moved-from or default-constructed)");
  if (!img.layers) throw Error("uploadImageLayer: the image has no layers");
  requireRange("uploadImageLayer layer", layer, 0u, img.layers - 1);
  const uint32_t texel = formatTexelBytes(img.format);
  if (texel == 0) {
    throw Error("uploadImageLayer: VkFormat " + std::to_string(static_cast<int>(img.format)) +
                " is not an uncompressed colour format it knows the texel size of");
  }
  const VkDeviceSize expect = VkDeviceSize{img.width} * img.height * texel;
  if (bytes != expect) {
    throw Error("uploadImageLayer: bytes must be width * height * texel size = " +
                std::to_string(img.width) + " * " + std::to_string(img.height) + " * " +
                std::to_string(texel) + " = " + std::to_string(expect) + ", got " +
                std::to_string(bytes));
  }
  if (!data) throw Error("uploadImageLayer: data is null");

  Buffer staging = createBuffer(ctx, bytes, VK_BUFFER_USAGE_TRANSFER_SRC_BIT, true);
  std::memcpy(staging.mapped, data, bytes);
  // GENERAL -> TRANSFER_DST_OPTIMAL for the copy (the layer keeps its contents; the validation
  // layer flags copies into GENERAL as a performance warning) and back to GENERAL.
  ctx.submitAndWait([&](VkCommandBuffer cmd) {
    imageBarrier(cmd, img.image, VK_IMAGE_LAYOUT_GENERAL, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
                 VK_PIPELINE_STAGE_2_ALL_COMMANDS_BIT,
                 VK_ACCESS_2_MEMORY_READ_BIT | VK_ACCESS_2_MEMORY_WRITE_BIT,
                 VK_PIPELINE_STAGE_2_COPY_BIT, VK_ACCESS_2_TRANSFER_WRITE_BIT, layer, 1);
    VkBufferImageCopy region{};
    region.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, layer, 1};
    region.imageExtent = {img.width, img.height, 1};
    vkCmdCopyBufferToImage(cmd, staging.buffer, img.image, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 1,
                           &region);
    imageBarrier(cmd, img.image, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, VK_IMAGE_LAYOUT_GENERAL,
                 VK_PIPELINE_STAGE_2_COPY_BIT, VK_ACCESS_2_TRANSFER_WRITE_BIT,
                 VK_PIPELINE_STAGE_2_ALL_COMMANDS_BIT,
                 VK_ACCESS_2_MEMORY_READ_BIT | VK_ACCESS_2_MEMORY_WRITE_BIT, layer, 1);
  });
}

void uploadImageLayers(const Context& ctx, Image& img, const Buffer& staging,
                       const std::vector<uint32_t>& layers) {
  if (layers.empty()) return;
  if (!img) throw Error("uploadImageLayers: the image is empty");
  const VkDeviceSize layerBytes = VkDeviceSize{img.width} * img.height * formatTexelBytes(img.format);
  if (layerBytes == 0) throw Error("uploadImageLayers: unknown texel size for this format");
  if (staging.size < layerBytes * layers.size())
    throw Error("uploadImageLayers: the staging buffer holds fewer than " +
                std::to_string(layers.size()) + " layers");
  std::vector<VkBufferImageCopy> regions(layers.size());
  for (std::size_t i = 0; i < layers.size(); ++i) {
    requireRange("uploadImageLayers layer", layers[i], 0u, img.layers - 1);
    regions[i].bufferOffset = layerBytes * i;
    regions[i].imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, layers[i], 1};
    regions[i].imageExtent = {img.width, img.height, 1};
  }
  ctx.submitAndWait([&](VkCommandBuffer cmd) {
    imageBarrier(cmd, img.image, VK_IMAGE_LAYOUT_GENERAL, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
                 VK_PIPELINE_STAGE_2_ALL_COMMANDS_BIT,
                 VK_ACCESS_2_MEMORY_READ_BIT | VK_ACCESS_2_MEMORY_WRITE_BIT,
                 VK_PIPELINE_STAGE_2_COPY_BIT, VK_ACCESS_2_TRANSFER_WRITE_BIT, 0, img.layers);
    vkCmdCopyBufferToImage(cmd, staging.buffer, img.image, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
                           uint32_t(regions.size()), regions.data());
    imageBarrier(cmd, img.image, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, VK_IMAGE_LAYOUT_GENERAL,
                 VK_PIPELINE_STAGE_2_COPY_BIT, VK_ACCESS_2_TRANSFER_WRITE_BIT,
                 VK_PIPELINE_STAGE_2_ALL_COMMANDS_BIT,
                 VK_ACCESS_2_MEMORY_READ_BIT | VK_ACCESS_2_MEMORY_WRITE_BIT, 0, img.layers);
  });
}

// ---------------------------------------------------------------------------------------------
// ComputePipeline

// The compiled part of a ComputePipeline, shared by equal descriptions; it keeps what it was made
// from, so a description is compared in full, not by a hash.
struct CompiledPipeline {
  VkDevice device = VK_NULL_HANDLE;
  VkShaderModule module = VK_NULL_HANDLE;
  VkDescriptorSetLayout setLayout = VK_NULL_HANDLE;
  VkPipelineLayout layout = VK_NULL_HANDLE;
  VkPipeline pipeline = VK_NULL_HANDLE;
  std::vector<uint32_t> spirv, specialization;
  std::vector<VkDescriptorType> bindings;
  uint32_t pushBytes = 0;
  std::string entryPoint;

  CompiledPipeline() = default;
  CompiledPipeline(const CompiledPipeline&) = delete;
  CompiledPipeline& operator=(const CompiledPipeline&) = delete;
  ~CompiledPipeline() {
    if (pipeline) vkDestroyPipeline(device, pipeline, nullptr);
    if (layout) vkDestroyPipelineLayout(device, layout, nullptr);
    if (setLayout) vkDestroyDescriptorSetLayout(device, setLayout, nullptr);
    if (module) vkDestroyShaderModule(device, module, nullptr);
  }
  bool describes(const ComputePipelineDesc& d) const {
    const char* e = d.entryPoint ? d.entryPoint : "main";
    return d.words == spirv.size() && d.pushConstantBytes == pushBytes && entryPoint == e &&
           d.bindings == bindings && d.specialization == specialization &&
           std::equal(spirv.begin(), spirv.end(), d.spirv);
  }
};

namespace {

std::shared_ptr<const CompiledPipeline> compilePipeline(VkDevice device, const ComputePipelineDesc& desc) {
  auto c = std::make_shared<CompiledPipeline>();
  c->device = device;
  c->spirv.assign(desc.spirv, desc.spirv + desc.words);
  c->specialization = desc.specialization;
  c->bindings = desc.bindings;
  c->pushBytes = desc.pushConstantBytes;
  c->entryPoint = desc.entryPoint ? desc.entryPoint : "main";

  VkShaderModuleCreateInfo mi{VK_STRUCTURE_TYPE_SHADER_MODULE_CREATE_INFO};
  mi.codeSize = desc.words * sizeof(uint32_t);
  mi.pCode = desc.spirv;
  check(vkCreateShaderModule(device, &mi, nullptr, &c->module), "vkCreateShaderModule");

  std::vector<VkDescriptorSetLayoutBinding> lb(desc.bindings.size());
  for (std::size_t i = 0; i < desc.bindings.size(); ++i) {
    lb[i].binding = static_cast<uint32_t>(i);
    lb[i].descriptorType = desc.bindings[i];
    lb[i].descriptorCount = 1;
    lb[i].stageFlags = VK_SHADER_STAGE_COMPUTE_BIT;
  }
  VkDescriptorSetLayoutCreateInfo li{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_LAYOUT_CREATE_INFO};
  li.bindingCount = static_cast<uint32_t>(lb.size());
  li.pBindings = lb.data();
  check(vkCreateDescriptorSetLayout(device, &li, nullptr, &c->setLayout), "vkCreateDescriptorSetLayout");

  VkPushConstantRange pr{VK_SHADER_STAGE_COMPUTE_BIT, 0, desc.pushConstantBytes};
  VkPipelineLayoutCreateInfo pli{VK_STRUCTURE_TYPE_PIPELINE_LAYOUT_CREATE_INFO};
  pli.setLayoutCount = 1;
  pli.pSetLayouts = &c->setLayout;
  pli.pushConstantRangeCount = desc.pushConstantBytes ? 1u : 0u;
  pli.pPushConstantRanges = desc.pushConstantBytes ? &pr : nullptr;
  check(vkCreatePipelineLayout(device, &pli, nullptr, &c->layout), "vkCreatePipelineLayout");

  std::vector<VkSpecializationMapEntry> entries(desc.specialization.size());
  for (std::size_t i = 0; i < entries.size(); ++i) {
    entries[i] = {static_cast<uint32_t>(i), static_cast<uint32_t>(i * sizeof(uint32_t)),
                  sizeof(uint32_t)};
  }
  VkSpecializationInfo spec{};
  spec.mapEntryCount = static_cast<uint32_t>(entries.size());
  spec.pMapEntries = entries.data();
  spec.dataSize = desc.specialization.size() * sizeof(uint32_t);
  spec.pData = desc.specialization.data();

  VkComputePipelineCreateInfo ci{VK_STRUCTURE_TYPE_COMPUTE_PIPELINE_CREATE_INFO};
  ci.stage.sType = VK_STRUCTURE_TYPE_PIPELINE_SHADER_STAGE_CREATE_INFO;
  ci.stage.stage = VK_SHADER_STAGE_COMPUTE_BIT;
  ci.stage.module = c->module;
  ci.stage.pName = c->entryPoint.c_str();
  ci.stage.pSpecializationInfo = entries.empty() ? nullptr : &spec;
  ci.layout = c->layout;
  check(vkCreateComputePipelines(device, VK_NULL_HANDLE, 1, &ci, nullptr, &c->pipeline),
        "vkCreateComputePipelines");
  return c;
}

}  // namespace

std::size_t Context::pipelinesCompiled() const {
  std::lock_guard<std::mutex> lock(impl_->pipelineMutex);
  return impl_->compiled;
}

std::size_t Context::pipelinesShared() const {
  std::lock_guard<std::mutex> lock(impl_->pipelineMutex);
  return impl_->shared;
}

ComputePipeline::ComputePipeline(const Context& ctx, const ComputePipelineDesc& desc)
    : device_(ctx.device()),
      bindings_(desc.bindings),
      bound_(desc.bindings.size(), false),
      pushBytes_(desc.pushConstantBytes) {
  const auto& lim = ctx.properties().limits;
  if (!desc.spirv || desc.words == 0) throw Error("ComputePipeline: SPIR-V is empty");
  if (desc.spirv[0] != 0x07230203u) {
    std::ostringstream os;
    os << "ComputePipeline: not SPIR-V (first word 0x" << std::hex << desc.spirv[0]
       << ", expected the magic number 0x07230203)";
    throw Error(os.str());
  }
  if (desc.pushConstantBytes % 4 != 0 || desc.pushConstantBytes > lim.maxPushConstantsSize) {
    throw Error("ComputePipeline: pushConstantBytes must be a multiple of 4 in [0, " +
                std::to_string(lim.maxPushConstantsSize) + "], got " +
                std::to_string(desc.pushConstantBytes));
  }
  for (int i = 0; i < 3; ++i) maxGroups_[i] = lim.maxComputeWorkGroupCount[i];

  try {
    {
      // Held while compiling: two equal pipelines asked for at once compile once.
      Context::Impl& ci = *ctx.impl_;
      std::lock_guard<std::mutex> lock(ci.pipelineMutex);
      std::erase_if(ci.pipelines, [](const auto& w) { return w.expired(); });
      for (const auto& w : ci.pipelines)
        if (auto c = w.lock(); c && c->describes(desc)) {
          compiled_ = std::move(c);
          ++ci.shared;
          break;
        }
      if (!compiled_) {
        compiled_ = compilePipeline(device_, desc);
        ci.pipelines.push_back(compiled_);
        ++ci.compiled;
      }
    }
    setLayout_ = compiled_->setLayout;
    layout_ = compiled_->layout;
    pipeline_ = compiled_->pipeline;

    std::vector<VkDescriptorPoolSize> sizes;
    for (VkDescriptorType t : desc.bindings) {
      auto it = std::find_if(sizes.begin(), sizes.end(),
                             [&](const VkDescriptorPoolSize& p) { return p.type == t; });
      if (it == sizes.end()) {
        sizes.push_back({t, 1});
      } else {
        ++it->descriptorCount;
      }
    }
    if (!sizes.empty()) {
      VkDescriptorPoolCreateInfo dpi{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
      dpi.maxSets = 1;
      dpi.poolSizeCount = static_cast<uint32_t>(sizes.size());
      dpi.pPoolSizes = sizes.data();
      check(vkCreateDescriptorPool(device_, &dpi, nullptr, &pool_), "vkCreateDescriptorPool");
      VkDescriptorSetAllocateInfo ai{VK_STRUCTURE_TYPE_DESCRIPTOR_SET_ALLOCATE_INFO};
      ai.descriptorPool = pool_;
      ai.descriptorSetCount = 1;
      ai.pSetLayouts = &setLayout_;
      check(vkAllocateDescriptorSets(device_, &ai, &set_), "vkAllocateDescriptorSets");
    }
  } catch (...) {
    destroy();
    throw;
  }
  maxStorageRange_ = lim.maxStorageBufferRange;
  maxUniformRange_ = lim.maxUniformBufferRange;
}

void ComputePipeline::destroy() noexcept {
  if (device_ && pool_) vkDestroyDescriptorPool(device_, pool_, nullptr);  // frees set_
  pool_ = VK_NULL_HANDLE;
  set_ = VK_NULL_HANDLE;
  compiled_.reset();  // the last user of a compiled pipeline destroys it
  pipeline_ = VK_NULL_HANDLE;
  layout_ = VK_NULL_HANDLE;
  setLayout_ = VK_NULL_HANDLE;
}

ComputePipeline::~ComputePipeline() { destroy(); }

ComputePipeline::ComputePipeline(ComputePipeline&& o) noexcept { *this = std::move(o); }

ComputePipeline& ComputePipeline::operator=(ComputePipeline&& o) noexcept {
  if (this != &o) {
    destroy();
    device_ = std::exchange(o.device_, VK_NULL_HANDLE);
    compiled_ = std::move(o.compiled_);
    setLayout_ = std::exchange(o.setLayout_, VK_NULL_HANDLE);
    layout_ = std::exchange(o.layout_, VK_NULL_HANDLE);
    pipeline_ = std::exchange(o.pipeline_, VK_NULL_HANDLE);
    pool_ = std::exchange(o.pool_, VK_NULL_HANDLE);
    set_ = std::exchange(o.set_, VK_NULL_HANDLE);
    bindings_ = std::move(o.bindings_);
    bound_ = std::move(o.bound_);
    pushBytes_ = std::exchange(o.pushBytes_, 0);
    for (int i = 0; i < 3; ++i) maxGroups_[i] = o.maxGroups_[i];
    maxStorageRange_ = o.maxStorageRange_;
    maxUniformRange_ = o.maxUniformRange_;
  }
  return *this;
}

void ComputePipeline::bindBuffer(uint32_t binding, const Buffer& buffer) {
  if (binding >= bindings_.size()) {
    throw Error("ComputePipeline::bindBuffer: binding must be in [0, " +
                std::to_string(bindings_.size()) + "), got " + std::to_string(binding));
  }
  const VkDescriptorType t = bindings_[binding];
  const bool storage = t == VK_DESCRIPTOR_TYPE_STORAGE_BUFFER || t == VK_DESCRIPTOR_TYPE_STORAGE_BUFFER_DYNAMIC;
  const bool uniform = t == VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER || t == VK_DESCRIPTOR_TYPE_UNIFORM_BUFFER_DYNAMIC;
  if (!storage && !uniform) {
    throw Error("ComputePipeline::bindBuffer: binding " + std::to_string(binding) +
                " is not a buffer binding (VkDescriptorType " + std::to_string(static_cast<int>(t)) + ")");
  }
  if (!buffer) throw Error("ComputePipeline::bindBuffer: the buffer is empty");
  const uint64_t limit = storage ? maxStorageRange_ : maxUniformRange_;
  if (buffer.size > limit) {
    throw Error("ComputePipeline::bindBuffer: binding " + std::to_string(binding) + ": buffer size " +
                std::to_string(buffer.size) + " exceeds the device's max" +
                (storage ? "StorageBufferRange " : "UniformBufferRange ") + std::to_string(limit));
  }
  VkDescriptorBufferInfo bi{buffer.buffer, 0, VK_WHOLE_SIZE};
  VkWriteDescriptorSet w{VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET};
  w.dstSet = set_;
  w.dstBinding = binding;
  w.descriptorCount = 1;
  w.descriptorType = t;
  w.pBufferInfo = &bi;
  vkUpdateDescriptorSets(device_, 1, &w, 0, nullptr);
  bound_[binding] = true;
}

void ComputePipeline::bindImage(uint32_t binding, const Image& image, VkSampler sampler) {
  if (binding >= bindings_.size()) {
    throw Error("ComputePipeline::bindImage: binding must be in [0, " +
                std::to_string(bindings_.size()) + "), got " + std::to_string(binding));
  }
  const VkDescriptorType t = bindings_[binding];
  if (t != VK_DESCRIPTOR_TYPE_STORAGE_IMAGE && t != VK_DESCRIPTOR_TYPE_SAMPLED_IMAGE &&
      t != VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER) {
    throw Error("ComputePipeline::bindImage: binding " + std::to_string(binding) +
                " is not an image binding (VkDescriptorType " + std::to_string(static_cast<int>(t)) + ")");
  }
  if (t == VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER && sampler == VK_NULL_HANDLE) {
    throw Error("ComputePipeline::bindImage: binding " + std::to_string(binding) +
                " is a combined image sampler and needs a VkSampler");
  }
  if (!image) throw Error("ComputePipeline::bindImage: the image is empty");
  VkDescriptorImageInfo ii{};
  ii.sampler = t == VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER ? sampler : VK_NULL_HANDLE;
  ii.imageView = image.view;
  ii.imageLayout = VK_IMAGE_LAYOUT_GENERAL;
  VkWriteDescriptorSet w{VK_STRUCTURE_TYPE_WRITE_DESCRIPTOR_SET};
  w.dstSet = set_;
  w.dstBinding = binding;
  w.descriptorCount = 1;
  w.descriptorType = t;
  w.pImageInfo = &ii;
  vkUpdateDescriptorSets(device_, 1, &w, 0, nullptr);
  bound_[binding] = true;
}

void ComputePipeline::dispatch(VkCommandBuffer cmd, uint32_t gx, uint32_t gy, uint32_t gz,
                               const void* push) const {
  if (!pipeline_) throw Error("ComputePipeline::dispatch: the pipeline is empty (moved-from)");
  for (std::size_t i = 0; i < bound_.size(); ++i) {
    if (!bound_[i]) {
      throw Error("ComputePipeline::dispatch: binding " + std::to_string(i) +
                  " has not been bound (bindBuffer/bindImage)");
    }
  }
  const uint32_t g[3] = {gx, gy, gz};
  for (int i = 0; i < 3; ++i) {
    if (g[i] > maxGroups_[i]) {
      throw Error("ComputePipeline::dispatch: group count " + std::string(1, "xyz"[i]) +
                  " must be <= maxComputeWorkGroupCount " + std::to_string(maxGroups_[i]) +
                  ", got " + std::to_string(g[i]));
    }
  }
  if (pushBytes_ && !push) {
    throw Error("ComputePipeline::dispatch: the pipeline has " + std::to_string(pushBytes_) +
                " bytes of push constants but push is null");
  }
  vkCmdBindPipeline(cmd, VK_PIPELINE_BIND_POINT_COMPUTE, pipeline_);
  if (set_) {
    vkCmdBindDescriptorSets(cmd, VK_PIPELINE_BIND_POINT_COMPUTE, layout_, 0, 1, &set_, 0, nullptr);
  }
  if (pushBytes_) vkCmdPushConstants(cmd, layout_, VK_SHADER_STAGE_COMPUTE_BIT, 0, pushBytes_, push);
  vkCmdDispatch(cmd, gx, gy, gz);
}

// ---------------------------------------------------------------------------------------------
// GpuTimer

GpuTimer::GpuTimer(const Context& ctx, uint32_t pairs)
    : device_(ctx.device()), pairs_(pairs), periodNs_(ctx.timestampPeriodNs()), state_(pairs, 0) {
  requireRange("GpuTimer pairs", pairs, 1u, 1u << 16);
  const uint32_t bits = ctx.timestampValidBits();
  if (bits == 0 || !ctx.properties().limits.timestampComputeAndGraphics) {
    throw Error("GpuTimer: '" + ctx.deviceName() +
                "' has no timestamps on its graphics+compute queue (timestampValidBits = " +
                std::to_string(bits) + ")");
  }
  mask_ = bits >= 64 ? ~uint64_t{0} : ((uint64_t{1} << bits) - 1);
  VkQueryPoolCreateInfo ci{VK_STRUCTURE_TYPE_QUERY_POOL_CREATE_INFO};
  ci.queryType = VK_QUERY_TYPE_TIMESTAMP;
  ci.queryCount = 2 * pairs;
  check(vkCreateQueryPool(device_, &ci, nullptr, &pool_), "vkCreateQueryPool");
  vkResetQueryPool(device_, pool_, 0, 2 * pairs);  // hostQueryReset
}

GpuTimer::~GpuTimer() {
  if (device_ && pool_) vkDestroyQueryPool(device_, pool_, nullptr);
}
GpuTimer::GpuTimer(GpuTimer&& o) noexcept
    : device_(std::exchange(o.device_, VK_NULL_HANDLE)),
      pool_(std::exchange(o.pool_, VK_NULL_HANDLE)),
      pairs_(std::exchange(o.pairs_, 0)),
      periodNs_(o.periodNs_),
      mask_(o.mask_),
      state_(std::move(o.state_)) {}
GpuTimer& GpuTimer::operator=(GpuTimer&& o) noexcept {
  if (this != &o) {
    if (device_ && pool_) vkDestroyQueryPool(device_, pool_, nullptr);
    device_ = std::exchange(o.device_, VK_NULL_HANDLE);
    pool_ = std::exchange(o.pool_, VK_NULL_HANDLE);
    pairs_ = std::exchange(o.pairs_, 0);
    periodNs_ = o.periodNs_;
    mask_ = o.mask_;
    state_ = std::move(o.state_);
  }
  return *this;
}

void GpuTimer::checkPair(uint32_t pair, const char* what) const {
  if (!pool_) throw Error(std::string("GpuTimer::") + what + ": the timer is empty (moved-from)");
  if (pair >= pairs_) {
    throw Error(std::string("GpuTimer::") + what + ": pair must be in [0, " + std::to_string(pairs_) +
                "), got " + std::to_string(pair));
  }
}

void GpuTimer::begin(VkCommandBuffer cmd, uint32_t pair) {
  checkPair(pair, "begin");
  // Host reset: the pair's previous use must have completed (its submission waited for).
  vkResetQueryPool(device_, pool_, 2 * pair, 2);
  vkCmdWriteTimestamp2(cmd, VK_PIPELINE_STAGE_2_ALL_COMMANDS_BIT, pool_, 2 * pair);
  state_[pair] = 1;
}

void GpuTimer::end(VkCommandBuffer cmd, uint32_t pair) {
  checkPair(pair, "end");
  if (state_[pair] != 1) {
    throw Error("GpuTimer::end: pair " + std::to_string(pair) + " was not begun");
  }
  vkCmdWriteTimestamp2(cmd, VK_PIPELINE_STAGE_2_ALL_COMMANDS_BIT, pool_, 2 * pair + 1);
  state_[pair] = 2;
}

double GpuTimer::milliseconds(uint32_t pair) const {
  checkPair(pair, "milliseconds");
  if (state_[pair] != 2) {
    throw Error("GpuTimer::milliseconds: pair " + std::to_string(pair) +
                " has not been recorded with begin() and end()");
  }
  uint64_t data[4] = {0, 0, 0, 0};  // (value, availability) x 2
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  for (;;) {
    const VkResult r = vkGetQueryPoolResults(
        device_, pool_, 2 * pair, 2, sizeof(data), data, 2 * sizeof(uint64_t),
        VK_QUERY_RESULT_64_BIT | VK_QUERY_RESULT_WITH_AVAILABILITY_BIT);
    if (r == VK_SUCCESS && data[1] && data[3]) break;
    if (r != VK_SUCCESS && r != VK_NOT_READY) check(r, "vkGetQueryPoolResults");
    if (std::chrono::steady_clock::now() > deadline) {
      throw Error("GpuTimer::milliseconds: pair " + std::to_string(pair) +
                  " had no results after 30 s (was its command buffer submitted?)");
    }
    std::this_thread::sleep_for(std::chrono::microseconds(50));
  }
  const uint64_t ticks = (data[2] - data[0]) & mask_;
  return static_cast<double>(ticks) * periodNs_ * 1e-6;
}

}  // namespace regolith::engine
