#pragma once
// worldgen export: heightmaps (EXR float, 16-bit PNG), Hermite tiles (4-channel EXR per face),
// meshes (OBJ/PLY with normals) and OpenVDB level sets (docs/bake.md "Exports").
#include <string>

#include "regolith/terrain/body.hpp"

namespace regolith::tools {

struct ExportArgs {
  std::string what;          // heightmap | hermite | mesh | vdb
  std::string output;        // file (heightmap, mesh, vdb) or prefix (hermite: PREFIX_face<k>.exr)
  std::string size = "1024x512";  // heightmap WxH
  int level = -1;            // tile level (-1: the body's default query level); heightmap, hermite, mesh, vdb
  bool reference = false;    // heightmap: direct evaluation instead of tiles
  std::string region;        // mesh: lat0,lon0,lat1,lon1 (empty: whole body)
  int meshN = 9;             // mesh/vdb: vertices per tile edge
  double voxel = 0;          // vdb: voxel size in metres (0: max radius / 96)
};
int runExport(const terrain::Body& body, const ExportArgs& a);

}  // namespace regolith::tools
