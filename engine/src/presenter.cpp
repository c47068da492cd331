#include "regolith/engine/presenter.hpp"

#include <algorithm>

#include "regolith/terrain/error.hpp"

namespace regolith::engine {

Presenter::Presenter(const Context& ctx, VkSurfaceKHR surface, std::uint32_t w, std::uint32_t h,
                     PresenterOptions options)
    : ctx_(ctx), surface_(surface), opt_(options) {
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

  // Surface format (fixed for the window's life, so the render pass is made once).
  std::uint32_t n = 0;
  vkGetPhysicalDeviceSurfaceFormatsKHR(ctx.physicalDevice(), surface_, &n, nullptr);
  std::vector<VkSurfaceFormatKHR> formats(n);
  vkGetPhysicalDeviceSurfaceFormatsKHR(ctx.physicalDevice(), surface_, &n, formats.data());
  for (VkFormat want : {VK_FORMAT_B8G8R8A8_UNORM, VK_FORMAT_R8G8B8A8_UNORM})
    for (const auto& f : formats)
      if (format_ == VK_FORMAT_UNDEFINED && f.format == want) {
        format_ = f.format;
        space_ = f.colorSpace;
      }
  if (format_ == VK_FORMAT_UNDEFINED)
    throw Error("the surface offers no B8G8R8A8_UNORM or R8G8B8A8_UNORM format");
  bgra_ = format_ == VK_FORMAT_B8G8R8A8_UNORM;
  if (!opt_.overlay) {
    create();
    return;
  }

  // The overlay's render pass over the swapchain image (made once: the format is fixed).
  VkAttachmentDescription att{};
  att.format = format_;
  att.samples = VK_SAMPLE_COUNT_1_BIT;
  att.loadOp = VK_ATTACHMENT_LOAD_OP_LOAD;  // the frame is already there
  att.storeOp = VK_ATTACHMENT_STORE_OP_STORE;
  att.stencilLoadOp = VK_ATTACHMENT_LOAD_OP_DONT_CARE;
  att.stencilStoreOp = VK_ATTACHMENT_STORE_OP_DONT_CARE;
  att.initialLayout = VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL;
  att.finalLayout = VK_IMAGE_LAYOUT_PRESENT_SRC_KHR;
  VkAttachmentReference ref{0, VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL};
  VkSubpassDescription sub{};
  sub.pipelineBindPoint = VK_PIPELINE_BIND_POINT_GRAPHICS;
  sub.colorAttachmentCount = 1;
  sub.pColorAttachments = &ref;
  VkRenderPassCreateInfo rp{VK_STRUCTURE_TYPE_RENDER_PASS_CREATE_INFO};
  rp.attachmentCount = 1;
  rp.pAttachments = &att;
  rp.subpassCount = 1;
  rp.pSubpasses = &sub;
  check(vkCreateRenderPass(ctx.device(), &rp, nullptr, &renderPass_), "vkCreateRenderPass");
  create();
}

Presenter::~Presenter() {
  vkDeviceWaitIdle(ctx_.device());
  destroy();
  staging_.reset();
  vkDestroyRenderPass(ctx_.device(), renderPass_, nullptr);
  vkDestroyFence(ctx_.device(), fence_, nullptr);
  vkDestroySemaphore(ctx_.device(), acquired_, nullptr);
  vkDestroyCommandPool(ctx_.device(), pool_, nullptr);
}

void Presenter::create() {
  VkPhysicalDevice pd = ctx_.physicalDevice();
  VkSurfaceCapabilitiesKHR caps;
  check(vkGetPhysicalDeviceSurfaceCapabilitiesKHR(pd, surface_, &caps),
        "vkGetPhysicalDeviceSurfaceCapabilitiesKHR");
  const VkImageUsageFlags usage =
      VK_IMAGE_USAGE_TRANSFER_DST_BIT | (opt_.overlay ? VK_IMAGE_USAGE_COLOR_ATTACHMENT_BIT : 0);
  if ((caps.supportedUsageFlags & usage) != usage)
    throw Error(opt_.overlay ? "the surface's swapchain images do not support TRANSFER_DST and COLOR_ATTACHMENT"
                             : "the surface's swapchain images do not support TRANSFER_DST");
  std::uint32_t n = 0;
  vkGetPhysicalDeviceSurfacePresentModesKHR(pd, surface_, &n, nullptr);
  modes_.resize(n);
  vkGetPhysicalDeviceSurfacePresentModesKHR(pd, surface_, &n, modes_.data());
  mode_ = std::find(modes_.begin(), modes_.end(), opt_.preferred) != modes_.end()
              ? opt_.preferred
              : VK_PRESENT_MODE_FIFO_KHR;
  if (caps.currentExtent.width != 0xFFFFFFFFu) extent_ = caps.currentExtent;
  extent_.width = std::clamp(extent_.width, caps.minImageExtent.width, caps.maxImageExtent.width);
  extent_.height = std::clamp(extent_.height, caps.minImageExtent.height, caps.maxImageExtent.height);
  VkSwapchainCreateInfoKHR ci{VK_STRUCTURE_TYPE_SWAPCHAIN_CREATE_INFO_KHR};
  ci.surface = surface_;
  minImages_ = std::max(caps.minImageCount, 2u);
  ci.minImageCount = minImages_;
  if (caps.maxImageCount) ci.minImageCount = std::min(ci.minImageCount + 1, caps.maxImageCount);
  ci.imageFormat = format_;
  ci.imageColorSpace = space_;
  ci.imageExtent = extent_;
  ci.imageArrayLayers = 1;
  ci.imageUsage = usage;
  ci.imageSharingMode = VK_SHARING_MODE_EXCLUSIVE;
  ci.preTransform = caps.currentTransform;
  ci.compositeAlpha = VK_COMPOSITE_ALPHA_OPAQUE_BIT_KHR;
  ci.presentMode = mode_;
  ci.clipped = VK_TRUE;
  check(vkCreateSwapchainKHR(ctx_.device(), &ci, nullptr, &swapchain_), "vkCreateSwapchainKHR");
  vkGetSwapchainImagesKHR(ctx_.device(), swapchain_, &n, nullptr);
  images_.resize(n);
  vkGetSwapchainImagesKHR(ctx_.device(), swapchain_, &n, images_.data());
  if (!opt_.overlay) return;
  for (VkImage img : images_) {
    VkImageViewCreateInfo vi{VK_STRUCTURE_TYPE_IMAGE_VIEW_CREATE_INFO};
    vi.image = img;
    vi.viewType = VK_IMAGE_VIEW_TYPE_2D;
    vi.format = format_;
    vi.subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
    VkImageView v = VK_NULL_HANDLE;
    check(vkCreateImageView(ctx_.device(), &vi, nullptr, &v), "vkCreateImageView");
    views_.push_back(v);
    VkFramebufferCreateInfo fb{VK_STRUCTURE_TYPE_FRAMEBUFFER_CREATE_INFO};
    fb.renderPass = renderPass_;
    fb.attachmentCount = 1;
    fb.pAttachments = &v;
    fb.width = extent_.width;
    fb.height = extent_.height;
    fb.layers = 1;
    VkFramebuffer f = VK_NULL_HANDLE;
    check(vkCreateFramebuffer(ctx_.device(), &fb, nullptr, &f), "vkCreateFramebuffer");
    framebuffers_.push_back(f);
  }
}

void Presenter::destroy() {
  for (auto f : framebuffers_) vkDestroyFramebuffer(ctx_.device(), f, nullptr);
  for (auto v : views_) vkDestroyImageView(ctx_.device(), v, nullptr);
  framebuffers_.clear();
  views_.clear();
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

void Presenter::ensureStaging(std::uint32_t w, std::uint32_t h) {
  if (staging_ && staging_.width == w && staging_.height == h) return;
  vkDeviceWaitIdle(ctx_.device());
  // SAMPLED only so the engine's image view is valid; it is used as a transfer source/target.
  staging_ = createImage2DArray(ctx_, w, h, 1, format_, VK_IMAGE_USAGE_SAMPLED_BIT);
}

namespace {
void imageBarrier(VkCommandBuffer cmd, VkImage image, VkImageLayout from, VkImageLayout to,
                  VkAccessFlags srcAccess, VkAccessFlags dstAccess, VkPipelineStageFlags srcStage,
                  VkPipelineStageFlags dstStage) {
  VkImageMemoryBarrier b{VK_STRUCTURE_TYPE_IMAGE_MEMORY_BARRIER};
  b.srcAccessMask = srcAccess;
  b.dstAccessMask = dstAccess;
  b.oldLayout = from;
  b.newLayout = to;
  b.srcQueueFamilyIndex = b.dstQueueFamilyIndex = VK_QUEUE_FAMILY_IGNORED;
  b.image = image;
  b.subresourceRange = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
  vkCmdPipelineBarrier(cmd, srcStage, dstStage, 0, 0, nullptr, 0, nullptr, 1, &b);
}
}  // namespace

bool Presenter::present(const Renderer* r, const OverlayFn& overlay) {
  if (overlay && !opt_.overlay) throw Error("present: an overlay needs a Presenter made with options.overlay");
  const std::uint32_t rw = r ? std::uint32_t(r->settings().width) : 0;
  const std::uint32_t rh = r ? std::uint32_t(r->settings().height) : 0;
  const bool scaled = r && (rw != extent_.width || rh != extent_.height);
  if (scaled) ensureStaging(rw, rh);
  std::uint32_t index = 0;
  VkResult res = vkAcquireNextImageKHR(ctx_.device(), swapchain_, UINT64_MAX, acquired_,
                                       VK_NULL_HANDLE, &index);
  if (res == VK_ERROR_OUT_OF_DATE_KHR) return false;
  if (res != VK_SUBOPTIMAL_KHR) check(res, "vkAcquireNextImageKHR");
  check(vkResetCommandBuffer(cmd_, 0), "vkResetCommandBuffer");
  VkCommandBufferBeginInfo bi{VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO};
  bi.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
  check(vkBeginCommandBuffer(cmd_, &bi), "vkBeginCommandBuffer");
  // The renderer's compute writes (an earlier submission) -> our transfer reads.
  VkMemoryBarrier mb{VK_STRUCTURE_TYPE_MEMORY_BARRIER};
  mb.srcAccessMask = VK_ACCESS_SHADER_WRITE_BIT | VK_ACCESS_TRANSFER_WRITE_BIT;
  mb.dstAccessMask = VK_ACCESS_TRANSFER_READ_BIT | VK_ACCESS_TRANSFER_WRITE_BIT;
  vkCmdPipelineBarrier(cmd_, VK_PIPELINE_STAGE_COMPUTE_SHADER_BIT | VK_PIPELINE_STAGE_TRANSFER_BIT,
                       VK_PIPELINE_STAGE_TRANSFER_BIT, 0, 1, &mb, 0, nullptr, 0, nullptr);
  VkImage dst = images_[index];
  imageBarrier(cmd_, dst, VK_IMAGE_LAYOUT_UNDEFINED, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 0,
               VK_ACCESS_TRANSFER_WRITE_BIT, VK_PIPELINE_STAGE_TRANSFER_BIT,  // after the acquire wait
               VK_PIPELINE_STAGE_TRANSFER_BIT);
  if (!r) {
    const VkClearColorValue c{{0.08f, 0.08f, 0.1f, 1.0f}};
    const VkImageSubresourceRange range{VK_IMAGE_ASPECT_COLOR_BIT, 0, 1, 0, 1};
    vkCmdClearColorImage(cmd_, dst, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, &c, 1, &range);
  } else if (!scaled) {
    VkBufferImageCopy copy{};
    copy.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
    copy.imageExtent = {extent_.width, extent_.height, 1};
    vkCmdCopyBufferToImage(cmd_, r->colorBuffer().buffer, dst, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
                           1, &copy);
  } else {
    VkBufferImageCopy copy{};
    copy.imageSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
    copy.imageExtent = {rw, rh, 1};
    // The staging image is overwritten whole each frame: UNDEFINED -> TRANSFER_DST -> SRC.
    imageBarrier(cmd_, staging_.image, VK_IMAGE_LAYOUT_UNDEFINED,
                 VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, VK_ACCESS_TRANSFER_READ_BIT,
                 VK_ACCESS_TRANSFER_WRITE_BIT, VK_PIPELINE_STAGE_TRANSFER_BIT,
                 VK_PIPELINE_STAGE_TRANSFER_BIT);
    vkCmdCopyBufferToImage(cmd_, r->colorBuffer().buffer, staging_.image,
                           VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 1, &copy);
    imageBarrier(cmd_, staging_.image, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
                 VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, VK_ACCESS_TRANSFER_WRITE_BIT,
                 VK_ACCESS_TRANSFER_READ_BIT, VK_PIPELINE_STAGE_TRANSFER_BIT,
                 VK_PIPELINE_STAGE_TRANSFER_BIT);
    VkImageBlit blit{};
    blit.srcSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
    blit.srcOffsets[1] = {int32_t(rw), int32_t(rh), 1};
    blit.dstSubresource = {VK_IMAGE_ASPECT_COLOR_BIT, 0, 0, 1};
    blit.dstOffsets[1] = {int32_t(extent_.width), int32_t(extent_.height), 1};
    vkCmdBlitImage(cmd_, staging_.image, VK_IMAGE_LAYOUT_TRANSFER_SRC_OPTIMAL, dst,
                   VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, 1, &blit, VK_FILTER_LINEAR);
  }
  if (opt_.overlay) {
    imageBarrier(cmd_, dst, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL,
                 VK_IMAGE_LAYOUT_COLOR_ATTACHMENT_OPTIMAL, VK_ACCESS_TRANSFER_WRITE_BIT,
                 VK_ACCESS_COLOR_ATTACHMENT_READ_BIT | VK_ACCESS_COLOR_ATTACHMENT_WRITE_BIT,
                 VK_PIPELINE_STAGE_TRANSFER_BIT, VK_PIPELINE_STAGE_COLOR_ATTACHMENT_OUTPUT_BIT);
    VkRenderPassBeginInfo rb{VK_STRUCTURE_TYPE_RENDER_PASS_BEGIN_INFO};
    rb.renderPass = renderPass_;
    rb.framebuffer = framebuffers_[index];
    rb.renderArea = {{0, 0}, extent_};
    vkCmdBeginRenderPass(cmd_, &rb, VK_SUBPASS_CONTENTS_INLINE);
    if (overlay) overlay(cmd_);
    vkCmdEndRenderPass(cmd_);  // -> PRESENT_SRC
  } else {
    imageBarrier(cmd_, dst, VK_IMAGE_LAYOUT_TRANSFER_DST_OPTIMAL, VK_IMAGE_LAYOUT_PRESENT_SRC_KHR,
                 VK_ACCESS_TRANSFER_WRITE_BIT, 0, VK_PIPELINE_STAGE_TRANSFER_BIT,
                 VK_PIPELINE_STAGE_BOTTOM_OF_PIPE_BIT);
  }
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
  // One frame in flight: the copy, blit and overlay finish before presenting (no present
  // semaphore needed).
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
