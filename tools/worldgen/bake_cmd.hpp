#pragma once
// worldgen bake / merge / verify: the tile store commands (docs/bake.md).
#include <string>
#include <vector>

#include "regolith/terrain/body.hpp"
#include "regolith/terrain/tile_key.hpp"

namespace regolith::tools {

struct BakeArgs {
  int maxLevel = 0;
  std::string faces;    // "0,1,..." (empty: all six)
  std::string region;   // "lat0,lon0,lat1,lon1" degrees (empty: whole body)
  std::string shard;    // "i/n" (empty: everything)
  int threads = 0;      // 0: TBB default
  int batch = 0;        // tiles per transaction (0: automatic)
  std::string output;
  bool quiet = false;
  std::string creator = "worldgen bake";
};
int runBake(const terrain::Body& body, const BakeArgs& a);

struct MergeArgs {
  std::string output;
  std::vector<std::string> inputs;
};
int runMerge(const MergeArgs& a);

struct VerifyArgs {
  std::string store;
  int bench = 0;  // also time reads and rebakes of this many tiles and compare them bit for bit
};
// `body` may be null (checksums only); with a body the world hash is checked too.
int runVerify(const terrain::Body* body, const VerifyArgs& a);

// The tile keys a bake covers, in the bake's deterministic order (level, face, y, x), before
// sharding. Throws Error on a malformed --faces or --region.
std::vector<terrain::TileKey> selectKeys(const terrain::Body& body, int maxLevel,
                                         const std::string& faces, const std::string& region);

}  // namespace regolith::tools
