// The tile record decoder on arbitrary bytes (what a damaged or crafted store row decompresses
// to): it returns a tile or throws regolith::Error, and never reads out of bounds or allocates
// more than the record's own size says.
#include <cstddef>
#include <cstdint>
#include <cstring>

#include "regolith/terrain/error.hpp"
#include "regolith/terrain/tile_key.hpp"
#include "regolith/terrain/tile_store.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t n) {
  using namespace regolith::terrain;
  // The record names its key after the 4-byte tag; decode it against that key (and against a
  // fixed one) so both the key check and everything after it are reached.
  std::uint64_t packed = 0;
  if (n >= 12) std::memcpy(&packed, data + 4, 8);
  for (const std::uint64_t k : {packed, TileKey::make(1, 3, 2, 5).pack()}) {
    try {
      const TileKey key = TileKey::unpack(k);
      const HermiteTile t = TileStore::decode(data, n, key);
      if (t.texels.size() != std::size_t(t.stride()) * std::size_t(t.stride())) __builtin_trap();
    } catch (const regolith::Error&) {
    }
  }
  return 0;
}
