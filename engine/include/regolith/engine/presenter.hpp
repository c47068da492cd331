#pragma once
// Presentation to a VkSurfaceKHR handed in from outside (the engine never sees the window
// system): a swapchain whose images receive the renderer's colour buffer, copied when it has the
// swapchain's size and otherwise copied into a staging image and blitted with linear filtering
// (a dynamic-resolution upscale). An overlay (a HUD) may then draw over the image in one render
// pass that the Presenter owns. The Context must have been created with the surface's instance
// extensions and VK_KHR_swapchain.
#include <functional>
#include <vector>

#include "regolith/engine/context.hpp"
#include "regolith/engine/renderer.hpp"

namespace regolith::engine {

struct PresenterOptions {
  VkPresentModeKHR preferred = VK_PRESENT_MODE_FIFO_KHR;  // falls back to FIFO (always present)
  // Create the render pass, image views and framebuffers an overlay draws in (the swapchain
  // images then need COLOR_ATTACHMENT usage too).
  bool overlay = false;
};

// Records an overlay's draws into the command buffer, inside the Presenter's render pass over
// the swapchain image (loaded, not cleared).
using OverlayFn = std::function<void(VkCommandBuffer)>;

class Presenter {
 public:
  // Throws regolith::Error when the queue cannot present to the surface or no 8-bit BGRA/RGBA
  // format with the usage needed is offered.
  Presenter(const Context& ctx, VkSurfaceKHR surface, std::uint32_t width, std::uint32_t height,
            PresenterOptions options = {});
  Presenter(const Context& ctx, VkSurfaceKHR surface, std::uint32_t width, std::uint32_t height,
            VkPresentModeKHR preferred)
      : Presenter(ctx, surface, width, height, PresenterOptions{preferred, false}) {}
  ~Presenter();
  Presenter(const Presenter&) = delete;
  Presenter& operator=(const Presenter&) = delete;

  // Recreates the swapchain (window resized, or out of date).
  void resize(std::uint32_t width, std::uint32_t height);
  // Puts the renderer's last frame (any size: scaled to the swapchain when it differs; null: a
  // dark clear, e.g. while nothing is loaded) into the next swapchain image, draws the overlay
  // over it (needs options.overlay), and presents. Returns false when the swapchain was out of
  // date (call resize()).
  bool present(const Renderer* renderer, const OverlayFn& overlay = {});
  bool present(const Renderer& renderer) { return present(&renderer); }

  std::uint32_t width() const { return extent_.width; }
  std::uint32_t height() const { return extent_.height; }
  VkPresentModeKHR presentMode() const { return mode_; }
  const std::vector<VkPresentModeKHR>& availableModes() const { return modes_; }
  bool swizzleBgra() const { return bgra_; }  // the swapchain is BGRA: renderer packs BGRA
  // For an overlay's pipeline (options.overlay): the render pass, and the image counts.
  VkRenderPass renderPass() const { return renderPass_; }
  std::uint32_t imageCount() const { return std::uint32_t(images_.size()); }
  std::uint32_t minImageCount() const { return minImages_; }

 private:
  void create();
  void destroy();
  void ensureStaging(std::uint32_t w, std::uint32_t h);
  const Context& ctx_;
  VkSurfaceKHR surface_;
  PresenterOptions opt_;
  VkSwapchainKHR swapchain_ = VK_NULL_HANDLE;
  std::vector<VkImage> images_;
  std::vector<VkImageView> views_;
  std::vector<VkFramebuffer> framebuffers_;
  VkRenderPass renderPass_ = VK_NULL_HANDLE;
  VkExtent2D extent_{};
  VkFormat format_ = VK_FORMAT_UNDEFINED;
  VkColorSpaceKHR space_ = VK_COLOR_SPACE_SRGB_NONLINEAR_KHR;
  bool bgra_ = false;
  VkPresentModeKHR mode_ = VK_PRESENT_MODE_FIFO_KHR;
  std::vector<VkPresentModeKHR> modes_;
  std::uint32_t minImages_ = 2;
  Image staging_;  // render-resolution image for the upscaling blit
  VkSemaphore acquired_ = VK_NULL_HANDLE;
  VkCommandPool pool_ = VK_NULL_HANDLE;
  VkCommandBuffer cmd_ = VK_NULL_HANDLE;
  VkFence fence_ = VK_NULL_HANDLE;
};

}  // namespace regolith::engine
