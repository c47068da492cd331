// The world parser on arbitrary text: it returns a world or throws regolith::Error (a message
// with file:line:col), and never crashes, leaks, overflows the stack or allocates without bound.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "regolith/terrain/error.hpp"
#include "regolith/terrain/world.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t n) {
  if (n > (std::size_t(1) << 20)) return 0;  // loadWorld refuses larger files before parsing
  const std::string_view text(reinterpret_cast<const char*>(data), n);
  try {
    (void)regolith::terrain::parseWorld(text, "fuzz.toml", "/nonexistent-regolith-fuzz");
  } catch (const regolith::Error&) {
  }
  return 0;
}
