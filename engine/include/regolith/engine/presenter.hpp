#pragma once
// Presentation to a VkSurfaceKHR handed in from outside (the engine never sees the window
// system): a swapchain whose images receive the renderer's colour buffer by a copy. The Context
// must have been created with the surface's instance extensions and VK_KHR_swapchain.
#include <vector>

#include "regolith/engine/context.hpp"
#include "regolith/engine/renderer.hpp"

namespace regolith::engine {

class Presenter {
 public:
  // Throws regolith::Error when the queue cannot present to the surface or no 8-bit BGRA/RGBA
  // format with TRANSFER_DST usage is offered. `preferred` falls back to FIFO (always present).
  Presenter(const Context& ctx, VkSurfaceKHR surface, std::uint32_t width, std::uint32_t height,
            VkPresentModeKHR preferred = VK_PRESENT_MODE_FIFO_KHR);
  ~Presenter();
  Presenter(const Presenter&) = delete;
  Presenter& operator=(const Presenter&) = delete;

  // Recreates the swapchain (window resized, or out of date).
  void resize(std::uint32_t width, std::uint32_t height);
  // Copies the renderer's last frame into the next swapchain image and presents it. The
  // renderer's image size must equal the swapchain extent. Returns false when the swapchain was
  // out of date (call resize()).
  bool present(const Renderer& renderer);

  std::uint32_t width() const { return extent_.width; }
  std::uint32_t height() const { return extent_.height; }
  VkPresentModeKHR presentMode() const { return mode_; }
  const std::vector<VkPresentModeKHR>& availableModes() const { return modes_; }
  bool swizzleBgra() const { return bgra_; }  // the swapchain is BGRA: renderer packs BGRA

 private:
  void create();
  void destroy();
  const Context& ctx_;
  VkSurfaceKHR surface_;
  VkSwapchainKHR swapchain_ = VK_NULL_HANDLE;
  std::vector<VkImage> images_;
  VkExtent2D extent_{};
  VkFormat format_ = VK_FORMAT_UNDEFINED;
  bool bgra_ = false;
  VkPresentModeKHR preferred_, mode_ = VK_PRESENT_MODE_FIFO_KHR;
  std::vector<VkPresentModeKHR> modes_;
  VkSemaphore acquired_ = VK_NULL_HANDLE;
  VkCommandPool pool_ = VK_NULL_HANDLE;
  VkCommandBuffer cmd_ = VK_NULL_HANDLE;
  VkFence fence_ = VK_NULL_HANDLE;
};

}  // namespace regolith::engine
