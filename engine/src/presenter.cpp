#include "regolith/engine/presenter.hpp"

#include <algorithm>

#include "regolith/terrain/error.hpp"

namespace regolith::engine {

Presenter::Presenter(const Context& ctx, VkSurfaceKHR surface, std::uint32_t w, std::uint32_t h,
                     VkPresentModeKHR preferred)
    : ctx_(ctx), surface_(surface), preferred_(preferred) {
  VkBool32 ok = VK_FALSE;
  check(vkGetPhysicalDeviceSurfaceSupportKHR(ctx.physicalDevice(), ctx.queueFamily(), surface, &ok),
        "vkGetPhysicalDeviceSurfaceSupportKHR");
  if (!ok) throw Error("the Vulkan queue of " + ctx.deviceName() + " cannot present to this surface");
  extent_ = {w, h};
  VkCommandPoolCreateInfo pi{VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO};
  pi.flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT;
  pi.queueFamilyIndex = ctx.queueFamily();
  check(vkCreateCommandPool(ctx.device(), &pi, nullptr, &pool_), "vkCreateCommandPool");
  VkCommandBufferAllocateInfo ai{VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO};
  ai.commandPool = pool_;
  ai.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
  ai.commandBufferCount = 1;
  check(vkAllocateCommandBuffers(ctx.device(), &ai, &cmd_), "vkAllocateCommandBuffers");
  VkSemaphoreCreateInfo si{VK_STRUCTURE_TYPE_SEMAPHORE_CREATE_INFO};
  check(vkCreateSemaphore(ctx.device(), &si, nullptr, &acquired_), "vkCreateSemaphore");
  VkFenceCreateInfo fi{VK_STRUCTURE_TYPE_FENCE_CREATE_INFO};
  check(vkCreateFence(ctx.device(), &fi, nullptr, &fence_), "vkCreateFence");
  create();
}

Presenter::~Presenter() {
  vkDeviceWaitIdle(ctx_.device());
  destroy();
  vkDestroyFence(ctx_.device(), fence_, nullptr);
  vkDestroySemaphore(ctx_.device(), acquired_, nullptr);
  vkDestroyCommandPool(ctx_.device(), pool_, nullptr);
}

void Presenter::create() {
  VkPhysicalDevice pd = ctx_.physicalDevice();
  VkSurfaceCapabilitiesKHR caps;
  check(vkGetPhysicalDeviceSurfaceCapabilitiesKHR(pd, surface_, &caps),
        "vkGetPhysicalDeviceSurfaceCapabilitiesKHR");
  if (!(caps.supportedUsageFlags & VK_IMAGE_USAGE_TRANSFER_DST_BIT))
    throw Error("the surface's swapchain images do not support TRANSFER_DST");
  std::uint32_t n = 0;
  vkGetPhysicalDeviceSurfaceFormatsKHR(pd, surface_, &n, nullptr);
  std::vector<VkSurfaceFormatKHR> formats(n);
  vkGetPhysicalDeviceSurfaceFormatsKHR(pd, surface_, &n, formats.data());
  format_ = VK_FORMAT_UNDEFINED;
  VkColorSpaceKHR space = VK_COLOR_SPACE_SRGB_NONLINEAR_KHR;
  for (VkFormat want : {VK_FORMAT_B8G8R8A8_UNORM, VK_FORMAT_R8G8B8A8_UNORM})
    for (const auto& f : formats)
      if (format_ == VK_FORMAT_UNDEFINED && f.format == want) {
        format_ = f.format;
        space = f.colorSpace;
      }
  if (format_ == VK_FORMAT_UNDEFINED)
    throw Error("the surface offers no B8G8R8A8_UNORM or R8G8B8A8_UNORM format");
  bgra_ = format_ == VK_FORMAT_B8G8R8A8_UNORM;
  vkGetPhysicalDeviceSurfacePresentModesKHR(pd, surface_, &n, nullptr);
  modes_.resize(n);
  vkGetPhysicalDeviceSurfacePresentModesKHR(pd, surface_, &n, modes_.data());
  mode_ = std::find(modes_.begin(), modes_.end(), preferred_) != modes_.end()
              ? preferred_
              : VK_PRESENT_MODE_FIFO_KHR;
  if (caps.currentExtent.width != 0xFFFFFFFFu) extent_ = caps.currentExtent;
  extent_.width = std::clamp(extent_.width, caps.minImageExtent.width, caps.maxImageExtent.width);
  extent_.height = std::clamp(extent_.height, caps.minImageExtent.height, caps.maxImageExtent.height);
  VkSwapchainCreateInfoKHR ci{VK_STRUCTURE_TYPE_SWAPCHAIN_CREATE_INFO_KHR};
  ci.surface = surface_;
  ci.minImageCount = std::max(caps.minImageCount, 2u);
  if (caps.maxImageCount) ci.minImageCount = std::min(ci.minImageCount + 1, caps.maxImageCount);
  ci.imageFormat = format_;
  ci.imageColorSpace = space;
  ci.imageExtent = extent_;
  ci.imageArrayLayers = 1;
  ci.imageUsage = VK_IMAGE_USAGE_TRANSFER_DST_BIT;
  ci.imageSharingMode = VK_SHARING_MODE_EXCLUSIVE;
  ci.preTransform = caps.currentTransform;
  ci.compositeAlpha = VK_COMPOSITE_ALPHA_OPAQUE_BIT_KHR;
  ci.presentMode = mode_;
  ci.clipped = VK_TRUE;
  check(vkCreateSwapchainKHR(ctx_.device(), &ci, nullptr, &swapchain_), "vkCreateSwapchainKHR");
  vkGetSwapchainImagesKHR(ctx_.device(), swapchain_, &n, nullptr);
  images_.resize(n);
  vkGetSwapchainImagesKHR(ctx_.device(), swapchain_, &n, images_.data());
}

void Presenter::destroy() {
  if (swapchain_) vkDestroySwapchainKHR(ctx_.device(), swapchain_, nullptr);
  swapchain_ = VK_NULL_HANDLE;
  images_.clear();
}

void Presenter::resize(std::uint32_t w, std::uint32_t h) {
  vkDeviceWaitIdle(ctx_.device());
  destroy();
  extent_ = {w, h};
  create();
}

bool Presenter::present(const Renderer& r) {
  if (std::uint32_t(r.settings().width) != extent_.width ||
      std::uint32_t(r.settings().height) != extent_.height)
    throw Error("present: the renderer's image is " + std::to_string(r.settings().width) + "x" +
                std::to_string(r.settings().height) + ", the swapchain " +
                std::to_string(extent_.width) + "x" + std::to_string(extent_.height));
  std::uint32_t index = 0;
  VkResult res = vkAcquireNextImageKHR(ctx_.device(), swapchain_, UINT64_MAX, acquired_,
                                       VK_NULL_HANDLE, &index);
  if (res == VK_ERROR_OUT_OF_DATE_KHR) return false;
  if (res != VK_SUBOPTIMAL_KHR) check(res, "vkAcquireNextImageKHR");
  check(vkResetCommandBuffer(cmd_, 0), "vkResetCommandBuffer");
  VkCommandBufferBeginInfo bi{VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
  bi.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
  check(vkBeginCommandBuffer(cmd_, &bi), "vkBeginCommandBuffer");
  VkImageMemoryBarrier b{VK_STRUCTURE_TYPE_IMAGE_MEMORY_BARRIER};
  b.srcAccessMask = 0;
  b.dstAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT;
  b.oldLayout = VK_IMAGE_LAYOUT_UNDEFINED;
  b.newLayout = VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL;
  b.srcQueueFamilyIndex = b.dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED;
  b.image = images_[index];
  b.subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
  vkCmdPipelineBarrier(cmd_, VK_PIPELINE_STAGE_TOP_OF_PIPE_BIT, VK_PIPELINE_STAGE_TRANSFER_BIT, 0,
                       0, nullptr, 0, nullptr, 1, &b);
  VkBufferImageCopy copy{};
  copy.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
  copy.imageExtent = {extent_.width, extent_.height, 1};
  vkCmdCopyBufferToImage(cmd_, r.colorBuffer().buffer, images_[index],
                         VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 1, &copy);
  b.srcAccessMask = VK_ACCESS_TRANSFER_WRITE_BIT;
  b.dstAccessMask = 0;
  b.oldLayout = VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL;
  b.newLayout = VK_IMAGE_LAYOUT_PRESENT_SRC_KHR;
  vkCmdPipelineBarrier(cmd_, VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_BOTTOM_OF_PIPE_BIT,
                       0, 0, nullptr, 0, nullptr, 1, &b);
  check(vkEndCommandBuffer(cmd_), "vkEndCommandBuffer");
  const VkPipelineStageFlags wait = VK_PIPELINE_STAGE_TRANSFER_BIT;
  VkSubmitInfo si{VK_STRUCTURE_TYPE_SUBMIT_INFO};
  si.waitSemaphoreCount = 1;
  si.pWaitSemaphores = &acquired_;
  si.pWaitDstStageMask = &wait;
  si.commandBufferCount = 1;
  si.pCommandBuffers = &cmd_;
  check(vkResetFences(ctx_.device(), 1, &fence_), "vkResetFences");
  check(vkQueueSubmit(ctx_.queue(), 1, &si, fence_), "vkQueueSubmit");
  // The copy must finish before presenting; waiting on the fence also keeps one frame in flight.
  check(vkWaitForFences(ctx_.device(), 1, &fence_, VK_TRUE, UINT64_MAX), "vkWaitForFences");
  VkPresentInfoKHR pr{VK_STRUCTURE_TYPE_PRESENT_INFO_KHR};
  pr.swapchainCount = 1;
  pr.pSwapchains = &swapchain_;
  pr.pImageIndices = &index;
  res = vkQueuePresentKHR(ctx_.queue(), &pr);
  if (res == VK_ERROR_OUT_OF_DATE_KHR || res == VK_SUBOPTIMAL_KHR) return false;
  check(res, "vkQueuePresentKHR");
  return true;
}

}  // namespace regolith::engine
