// Writes the tile decoder's seed corpus into a folder: encoded tiles of a few layouts, baked from
// a small fBm world, and their truncations.
#include <cstdio>
#include <fstream>
#include <string>

#include "regolith/terrain/body.hpp"
#include "regolith/terrain/tile_store.hpp"
#include "regolith/terrain/world.hpp"

int main(int argc, char** argv) {
  using namespace regolith::terrain;
  if (argc != 2) {
    std::fprintf(stderr, "usage: fuzz_tile_seeds FOLDER\n");
    return 2;
  }
  int k = 0;
  for (const int N : {2, 5, 9}) {
    for (const int pad : {1, 2}) {
      const Body body(parseWorld("[shape]\ntype = \"sphere\"\nradius = 1.0e4\n[[layers]]\ntype = \"fbm\"\n"
                                 "wavelength = 2.0e3\namplitude = 50.0\noctaves = 3\n[tiles]\nN = " +
                                 std::to_string(N) + "\npadding = " + std::to_string(pad) + "\n"));
      const auto bytes = TileStore::encode(body.bakeTile(TileKey::make(k % 6, 1 + k % 3, 1, 0)));
      for (const std::size_t len : {bytes.size(), bytes.size() / 2, std::size_t(60)}) {
        std::ofstream out(std::string(argv[1]) + "/tile" + std::to_string(k) + "_" + std::to_string(len), std::ios::binary);
        out.write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(std::min(len, bytes.size())));
      }
      ++k;
    }
  }
  return 0;
}
