// The C++ side of python/bench/bench_batch.py: the same batch of height queries the Python
// module's Body.surface runs (directions from latitude and longitude, then Body::surfaceBatch),
// timed on a fresh Body each run. Prints one line per run; never asserts.
//   bench_batch_surface WORLD_FILE LATLON.bin RUNS
#include <chrono>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include "regolith/terrain/body.hpp"
#include "regolith/terrain/world.hpp"

using namespace regolith::terrain;

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: bench_batch_surface WORLD_FILE LATLON.bin RUNS\n");
    return 2;
  }
  const WorldDesc world = loadWorld(argv[1]);
  std::ifstream f(argv[2], std::ios::binary | std::ios::ate);
  const std::size_t n = std::size_t(f.tellg()) / (2 * sizeof(double));
  std::vector<double> ll(2 * n);
  f.seekg(0);
  f.read(reinterpret_cast<char*>(ll.data()), std::streamsize(ll.size() * sizeof(double)));
  const int runs = std::stoi(argv[3]);
  double sum = 0;  // keeps the results alive
  for (int r = 0; r < runs; ++r) {
    const Body body(world);  // a fresh tile cache each run, as the Python side
    const auto t0 = std::chrono::steady_clock::now();
    std::vector<glm::dvec3> dirs(n);
    for (std::size_t i = 0; i < n; ++i) dirs[i] = body.directionAt(ll[2 * i], ll[2 * i + 1]);
    std::vector<SurfacePoint> out(n);
    body.surfaceBatch(dirs.data(), n, Source{}, out.data());
    const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    sum += out[n / 2].heightMeters;
    std::printf("c++ run %d: %zu points in %.3f s\n", r, n, s);
  }
  std::printf("(checksum %.6f)\n", sum);
  return 0;
}
