#pragma once
// Camera paths: recorded in the flythrough, replayed interactively or unattended
// (`--path FILE --frames N`). Text format (docs/flythrough.md):
//   # comment lines and blank lines are ignored
//   t px py pz fx fy fz ux uy uz          body frame: seconds, position (m), unit forward, unit up
//   geo t lat lon alt heading pitch       geodetic key (degrees, metres), as worldgen --camera
// Keys must be in increasing time. Replay interpolates linearly in position and normalised-
// linearly in forward/up.
#include <string>
#include <vector>

#include "regolith/engine/renderer.hpp"
#include "regolith/terrain/body.hpp"

namespace regolith::fly {

struct PathKey {
  double t = 0;
  engine::Camera cam;
};

struct CameraPath {
  std::vector<PathKey> keys;
  double start() const { return keys.empty() ? 0.0 : keys.front().t; }
  double end() const { return keys.empty() ? 0.0 : keys.back().t; }
  engine::Camera at(double t) const;  // clamped to [start, end]; keys must be non-empty
};

// Throws regolith::Error "file:line: ..." on a malformed line.
CameraPath loadPath(const std::string& file, const terrain::Body& body);
// Writes body-frame keys with full double precision (round-trips exactly).
void savePath(const std::string& file, const CameraPath& path, const std::string& worldName);

}  // namespace regolith::fly
