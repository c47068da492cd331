#pragma once
#include <optional>
#include <string>

#include "regolith/terrain/body.hpp"

struct RenderArgs {
  std::optional<double> lat, lon, alt, heading, pitch;  // default: the world's start camera
  int width = 640, height = 360;
  std::string method = "hermite";
  int level = -1;  // -1: the streaming quadtree chooses the tiles for the camera
  std::string output = "out.png";
  bool exr = false;
  bool stats = false;
  int frames = 5;
  int maxTiles = 1536;
  double pixelsPerTexel = 1.0;
  double relaxation = 1.6;
  std::string precision = "fp32";
  std::string stepBound = "along-ray";
  std::string look = "full";                          // full | plain
  bool noShadows = false;
  bool antialias = false;
  int accumulate = 0;  // >= 2: the image is the mean of this many jittered frames (temporal accumulation)
  std::optional<double> sunAzimuth, sunElevation;     // at the camera (degrees); default: the world's
};

// Renders the world with the Vulkan raymarcher and writes the image. Returns the exit code.
int runRender(const regolith::terrain::Body& body, const RenderArgs& args);
