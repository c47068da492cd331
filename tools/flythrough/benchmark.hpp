#pragma once
#include <optional>
#include <array>
#include <string>

namespace regolith::fly {

struct BenchOptions {
  std::string world;
  std::optional<std::array<double, 5>> camera;
  int frames = 5;
  int maxTiles = 200;
  double targetMs = 33.0;
  std::string methods = "all";
};

// Offscreen (no window): GPU ms from the renderer's timestamps per method at 640x360 and
// 1280x720, and the internal resolution the dynamic resolution settles on for a 1280x720
// window at the target. Prints a table; returns the exit code.
int runBenchmark(const BenchOptions& options);

}  // namespace regolith::fly
