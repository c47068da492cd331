#pragma once
// The flythrough's presentation: a swapchain on a surface from GLFW whose images receive the
// renderer's colour buffer (copied when it has the window's size, otherwise copied into a
// staging image and blitted with linear filtering: the dynamic-resolution upscale), then the
// Dear ImGui HUD drawn in one render pass over the swapchain image. Uses only the public
// Context accessors (device, queue, physical device); engine::Presenter does the plain copy
// but exposes neither its images nor a render pass, so the HUD needs this one.
#include <vulkan/vulkan.h>

#include <cstdint>
#include <vector>

#include "regolith/engine/context.hpp"
#include "regolith/engine/renderer.hpp"

struct ImDrawData;

namespace regolith::fly {

class HudPresenter {
 public:
  HudPresenter(const engine::Context& ctx, VkSurfaceKHR surface, std::uint32_t width,
               std::uint32_t height, VkPresentModeKHR preferred);
  ~HudPresenter();
  HudPresenter(const HudPresenter&) = delete;
  HudPresenter& operator=(const HudPresenter&) = delete;

  void resize(std::uint32_t width, std::uint32_t height);
  // Presents `renderer`'s last frame (any size; null: a dark clear, e.g. when no world is
  // loaded) with `hud` (may be null) on top. Returns false when the swapchain is out of date.
  bool present(const engine::Renderer* renderer, ImDrawData* hud);

  std::uint32_t width() const { return extent_.width; }
  std::uint32_t height() const { return extent_.height; }
  bool bgra() const { return format_ == VK_FORMAT_B8G8R8A8_UNORM; }
  VkPresentModeKHR presentMode() const { return mode_; }
  const std::vector<VkPresentModeKHR>& availableModes() const { return modes_; }
  VkRenderPass renderPass() const { return renderPass_; }
  std::uint32_t imageCount() const { return std::uint32_t(images_.size()); }
  std::uint32_t minImageCount() const { return minImages_; }

 private:
  void create();
  void destroy();
  void ensureStaging(std::uint32_t w, std::uint32_t h);
  const engine::Context& ctx_;
  VkSurfaceKHR surface_;
  VkSwapchainKHR swapchain_ = VK_NULL_HANDLE;
  std::vector<VkImage> images_;
  std::vector<VkImageView> views_;
  std::vector<VkFramebuffer> framebuffers_;
  VkRenderPass renderPass_ = VK_NULL_HANDLE;
  VkExtent2D extent_{};
  VkFormat format_ = VK_FORMAT_UNDEFINED;
  VkColorSpaceKHR space_ = VK_COLOR_SPACE_SRGB_NONLINEAR_KHR;
  VkPresentModeKHR preferred_, mode_ = VK_PRESENT_MODE_FIFO_KHR;
  std::vector<VkPresentModeKHR> modes_;
  std::uint32_t minImages_ = 2;
  engine::Image staging_;  // render-resolution image for the upscaling blit
  VkSemaphore acquired_ = VK_NULL_HANDLE;
  VkCommandPool pool_ = VK_NULL_HANDLE;
  VkCommandBuffer cmd_ = VK_NULL_HANDLE;
  VkFence fence_ = VK_NULL_HANDLE;
};

const char* presentModeName(VkPresentModeKHR m);

}  // namespace regolith::fly
