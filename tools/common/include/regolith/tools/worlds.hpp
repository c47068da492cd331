#pragma once
// Finding worlds from the tools: a path, the name of a shipped world, or nothing for the default
// world built into the executable. Shipped worlds live in <prefix>/share/regolith/worlds, found
// from the executable's own location (so an installed prefix can be moved), or in
// $REGOLITH_DATA_DIR/worlds when that is set.
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "regolith/terrain/world.hpp"

namespace regolith::tools {

// The shipped worlds' folder, or nullopt when none is found.
std::optional<std::filesystem::path> findWorldsDirectory();
// Every place findWorldsDirectory() looks, in order (for messages).
std::vector<std::filesystem::path> worldsDirectoryCandidates();
// A world argument as a file path: an existing file, or a shipped world's file. Throws
// regolith::Error naming what was tried (and the shipped names) when there is neither.
std::string worldFile(const std::string& arg);
// Parses the world: the embedded default for an empty argument, else worldFile(arg).
terrain::WorldDesc openWorld(const std::string& arg);
// The shipped world files, sorted (empty when the folder is not found).
std::vector<std::string> shippedWorlds();

}  // namespace regolith::tools
