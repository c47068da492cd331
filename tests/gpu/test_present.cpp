// Presentation through a surface made outside the engine (GLFW here, as the flythrough does):
// swapchain creation, frames presented, the window's pixels on the X server are the world, and
// the validation layer stays quiet. Needs an X display (scripts/test.sh runs the GPU tier under
// xvfb-run).
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>

#define GLFW_INCLUDE_VULKAN
#include <GLFW/glfw3.h>
#include <gtest/gtest.h>

#include "regolith/engine/presenter.hpp"
#include "regolith/engine/renderer.hpp"
#include "regolith/terrain/world.hpp"

using namespace regolith;
using namespace regolith::engine;

TEST(Present, RendersIntoAGlfwWindow) {
  if (!std::getenv("DISPLAY")) GTEST_SKIP() << "no X display (run under xvfb-run)";
  ASSERT_TRUE(glfwInit());
  ASSERT_TRUE(glfwVulkanSupported());
  glfwWindowHint(GLFW_CLIENT_API, GLFW_NO_API);
  glfwWindowHint(GLFW_RESIZABLE, GLFW_FALSE);
  GLFWwindow* win = glfwCreateWindow(320, 180, "regolith present test", nullptr, nullptr);
  ASSERT_NE(win, nullptr);
  std::uint32_t n = 0;
  const char** ext = glfwGetRequiredInstanceExtensions(&n);
  ContextOptions o;
  for (std::uint32_t i = 0; i < n; ++i) o.instanceExtensions.emplace_back(ext[i]);
  o.deviceExtensions = {VK_KHR_SWAPCHAIN_EXTENSION_NAME};
  {
    Context ctx(o);
    VkSurfaceKHR surface = VK_NULL_HANDLE;
    ASSERT_EQ(glfwCreateWindowSurface(ctx.instance(), win, nullptr, &surface), VK_SUCCESS);
    {
      Presenter p(ctx, surface, 320, 180, VK_PRESENT_MODE_FIFO_KHR);
      const terrain::Body body(
          terrain::loadWorld(std::string(REGOLITH_SOURCE_DIR) + "/worlds/default.toml"));
      RenderSettings s;
      s.width = int(p.width());
      s.height = int(p.height());
      s.bgra = p.swizzleBgra();
      Renderer r(ctx, body, s);
      const Camera cam = cameraFromGeodetic(body, 10.0, 20.0, 2.0e5, 30.0, -50.0);
      r.setTiles(tilesAroundCamera(body, cam, s.height, 8, 300));
      int presented = 0;
      for (int f = 0; f < 5; ++f) {
        r.render(cam);
        presented += p.present(r) ? 1 : 0;
        glfwPollEvents();
      }
      EXPECT_EQ(presented, 5);
      std::printf("presented %d frames at %ux%u, mode %d, %s swapchain\n", presented, p.width(),
                  p.height(), int(p.presentMode()), p.swizzleBgra() ? "BGRA" : "RGBA");
      // The X server holds what was presented: grab the root window and check it is not one colour.
      const std::string shot = (std::filesystem::temp_directory_path() / "regolith_present.xwd").string();
      if (std::system(("xwd -root -silent -out " + shot + " 2>/dev/null").c_str()) == 0) {
        const std::string cmd = "/usr/bin/convert " + shot + " -crop 320x180+0+0 -format '%[fx:standard_deviation]' info: 2>/dev/null";
        FILE* pipe = popen(cmd.c_str(), "r");
        double sd = -1;
        if (pipe) {
          if (std::fscanf(pipe, "%lf", &sd) != 1) sd = -1;
          pclose(pipe);
        }
        std::printf("screenshot standard deviation %.4f\n", sd);
        if (sd >= 0) {
          EXPECT_GT(sd, 0.02) << "the window shows a single colour";
        }
      }
    }
    vkDestroySurfaceKHR(ctx.instance(), surface, nullptr);
    EXPECT_EQ(ctx.messageCount(), 0u);
    for (const auto& m : ctx.messages()) std::printf("validation: %s\n", m.c_str());
  }
  glfwDestroyWindow(win);
  glfwTerminate();
}
