#pragma once
// The flythrough application: window (GLFW), HUD (Dear ImGui), camera control, tile choice,
// dynamic resolution, camera paths, screenshots. See docs/flythrough.md.
#include <vulkan/vulkan.h>

#include <array>
#include <optional>
#include <string>
#include <vector>

#include "regolith/tools/worlds.hpp"
#include "regolith/terrain/world.hpp"

namespace regolith::fly {

struct FlyOptions {
  std::string world;  // file, shipped world name, or empty for the embedded default
  int width = 1280, height = 720;
  VkPresentModeKHR presentMode = VK_PRESENT_MODE_FIFO_KHR;
  std::optional<std::array<double, 5>> camera;  // lat, lon, alt, heading, pitch
  std::string pathFile;    // camera path to replay
  int frames = 0;          // > 0: unattended, exit after this many frames
  std::string screenshot;  // unattended: the last frame is written here
  std::string record;      // record the camera to this file (unattended: every frame)
  std::string method = "hermite";
  std::optional<bool> dynres;  // default: on when interactive, off when unattended
  double targetMs = 33.0;      // GPU frame-time target of the dynamic resolution
  int maxTiles = 512;
  int level = -1;              // >= 0: uniform tiles at this level (as `worldgen render --level`)
  bool overlay = false;         // start with the tile/level overlay on
  bool warmAll = false;        // create a renderer for every method at load
  std::string screenshotDir = ".";
  std::string store;           // read tiles from this baked store (worldgen bake)
  bool accumulate = true;      // temporal accumulation while the camera rests (RenderSettings)
  bool unattended() const { return frames > 0; }
};

using tools::openWorld;      // regolith/tools/worlds.hpp: a path, a shipped name or the default
using tools::shippedWorlds;

// Runs the application; returns the process exit code (0 ok, 1 no display / GPU failure,
// 2 bad input in unattended mode).
int runFly(const FlyOptions& options);

}  // namespace regolith::fly
