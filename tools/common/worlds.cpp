#include "regolith/tools/worlds.hpp"

#include <algorithm>
#include <cstdlib>
#include <system_error>

#include "regolith/terrain/error.hpp"
#include "regolith/tools/default_world.hpp"

namespace regolith::tools {
namespace fs = std::filesystem;

std::vector<fs::path> worldsDirectoryCandidates() {
  std::vector<fs::path> v;
  if (const char* d = std::getenv("REGOLITH_DATA_DIR"); d && *d) v.push_back(fs::path(d) / "worlds");
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) v.push_back((exe.parent_path().parent_path() / "share" / "regolith" / "worlds").lexically_normal());
  return v;
}

std::optional<fs::path> findWorldsDirectory() {
  for (const auto& d : worldsDirectoryCandidates()) {
    std::error_code ec;
    if (fs::is_directory(d, ec)) return d;
  }
  return std::nullopt;
}

std::vector<std::string> shippedWorlds() {
  std::vector<std::string> v;
  const auto dir = findWorldsDirectory();
  if (!dir) return v;
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(*dir, ec))
    if (e.is_regular_file() && e.path().extension() == ".toml") v.push_back(e.path().string());
  std::sort(v.begin(), v.end());
  return v;
}

std::string worldFile(const std::string& arg) {
  std::error_code ec;
  if (fs::exists(arg, ec)) return arg;  // loadWorld refuses folders and special files itself
  const bool bare = arg.find('/') == std::string::npos && fs::path(arg).extension() != ".toml";
  if (const auto dir = findWorldsDirectory(); dir && bare) {
    const fs::path f = *dir / (arg + ".toml");
    if (fs::is_regular_file(f, ec)) return f.string();
    std::string names;
    for (const auto& w : shippedWorlds()) names += (names.empty() ? "" : ", ") + fs::path(w).stem().string();
    throw Error(arg + ": no such world file, and no shipped world of that name (shipped: " + names + ")");
  }
  if (!bare) throw Error(arg + ": no such world file");
  std::string tried;
  for (const auto& d : worldsDirectoryCandidates()) tried += (tried.empty() ? "" : ", ") + d.string();
  throw Error(arg + ": no such world file, and the shipped worlds were not found (looked in " +
              (tried.empty() ? std::string("nothing") : tried) + "; set REGOLITH_DATA_DIR)");
}

terrain::WorldDesc openWorld(const std::string& arg) {
  if (arg.empty()) {
    // Relative file names in the default world (none today) resolve next to the shipped worlds.
    const auto dir = findWorldsDirectory();
    return terrain::parseWorld(kDefaultWorldText, "<embedded>/default.toml", dir ? dir->string() : ".");
  }
  return terrain::loadWorld(worldFile(arg));
}

}  // namespace regolith::tools
