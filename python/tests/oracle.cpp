// The C++ side of the Python module's bit-for-bit test: the same queries, ray casts and a tile
// through the C++ API (single-point calls, not the batch path the module uses), written as raw
// little-endian doubles/floats for test_regolith.py to compare with ==.
//   python_oracle WORLD_FILE OUT_DIR
#include <cstdio>
#include <fstream>
#include <random>
#include <string>
#include <vector>

#include "regolith/terrain/body.hpp"
#include "regolith/terrain/world.hpp"

using namespace regolith::terrain;

namespace {
void put(const std::string& path, const std::vector<double>& v) {
  std::ofstream f(path, std::ios::binary);
  f.write(reinterpret_cast<const char*>(v.data()), std::streamsize(v.size() * sizeof(double)));
}
}  // namespace

int main(int argc, char** argv) {
  if (argc != 3) {
    std::fprintf(stderr, "usage: python_oracle WORLD_FILE OUT_DIR\n");
    return 2;
  }
  const std::string out = argv[2];
  const Body body(loadWorld(argv[1]));
  std::mt19937_64 rng(9);
  std::uniform_real_distribution<double> ulat(-90, 90), ulon(-180, 180);
  std::vector<double> qin, qout;
  for (int i = 0; i < 500; ++i) {
    const double la = ulat(rng), lo = ulon(rng);
    qin.push_back(la);
    qin.push_back(lo);
    for (const Source& src : {Source{}, Source::direct(), Source::tiles(7)}) {
      const SurfacePoint p = body.surfaceAtLatLon(la, lo, src);
      for (double v : {p.heightMeters, p.radiusMeters, p.geodeticHeightMeters, p.slopeDeg, p.normal.x, p.normal.y,
                       p.normal.z, p.position.x, p.position.y, p.position.z})
        qout.push_back(v);
    }
  }
  put(out + "/q_in.bin", qin);
  put(out + "/q_out.bin", qout);
  // Rays from outside the body towards points near the surface (and some that miss).
  std::vector<double> rin, rout;
  std::normal_distribution<double> nd;
  for (int i = 0; i < 100; ++i) {
    const glm::dvec3 w = glm::normalize(glm::dvec3(nd(rng), nd(rng), nd(rng)));
    const glm::dvec3 o = w * (body.maxRadius() * 1.5);
    const glm::dvec3 t = glm::normalize(glm::dvec3(nd(rng), nd(rng), nd(rng))) * (body.referenceRadius() * (i % 5 == 0 ? 2.0 : 0.3));
    const glm::dvec3 d = glm::normalize(t - o);
    for (int c = 0; c < 3; ++c) rin.push_back(o[c]);
    for (int c = 0; c < 3; ++c) rin.push_back(d[c]);
    const auto h = body.raycast(o, d, Source::tiles(6));
    rout.push_back(h ? 1.0 : 0.0);
    rout.push_back(h ? h->distance : 0.0);
    for (int c = 0; c < 3; ++c) rout.push_back(h ? h->surface.position[c] : 0.0);
    for (int c = 0; c < 3; ++c) rout.push_back(h ? h->surface.normal[c] : 0.0);
  }
  put(out + "/r_in.bin", rin);
  put(out + "/r_out.bin", rout);
  const HermiteTile t = body.bakeTile(TileKey::make(2, 5, 7, 9));
  std::ofstream f(out + "/tile.bin", std::ios::binary);
  f.write(reinterpret_cast<const char*>(t.texels.data()), std::streamsize(t.texels.size() * sizeof(t.texels[0])));
  put(out + "/tile_meta.bin", {double(t.N), double(t.pad), t.heightRef, t.minHeight, t.maxHeight});
  return 0;
}
