#pragma once
// World descriptions: the TOML world format (docs/worlds.md), parsed and validated into a
// WorldDesc with the height graph built. Every error names file:line:column, the key and the
// allowed range; unknown keys are errors with a "did you mean" hint.
#include <cstdint>
#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include <glm/vec3.hpp>

#include "regolith/terrain/error.hpp"
#include "regolith/terrain/hermite_tile.hpp"
#include "regolith/terrain/layers.hpp"
#include "regolith/terrain/look.hpp"
#include "regolith/terrain/sh.hpp"

namespace regolith::terrain {

// An error in a world file: what() is "file:line:column: message".
class WorldError : public Error {
 public:
  WorldError(std::string file, int line, int column, const std::string& message);
  const std::string& file() const { return file_; }
  int line() const { return line_; }
  int column() const { return column_; }
  const std::string& message() const { return message_; }

 private:
  std::string file_;
  int line_, column_;
  std::string message_;
};

enum class BodyKind : std::uint8_t { Planet, Moon, Asteroid };
enum class ShapeKind : std::uint8_t { Sphere, Ellipsoid, Mesh, Sh };
const char* toString(BodyKind k);
const char* toString(ShapeKind k);

struct ShapeDesc {
  ShapeKind kind = ShapeKind::Sphere;
  double radiusMeters = 0;       // sphere radius; mesh: the mean vertex radius; sh: the mean radius (reference)
  double equatorialMeters = 0;   // ellipsoid a (= radius for a sphere)
  double flattening = 0;         // ellipsoid f (0 for sphere and mesh)
  std::string meshPath;          // mesh: resolved path
  double meshScale = 1;          // mesh: metres per mesh unit
  double meshVoxelMeters = 0;    // mesh: level-set voxel size (0: automatic, radius / 128)
  ShExpansion sh;                // sh: r(w) = shOffset + shScale f(w) (sh.hpp)
  double shOffset = 0, shScale = 1;  // metres, metres per unit of f
  std::string shSource;          // sh: "inline", or the NIfTI file and voxel the coefficients came from
  // The reference radius layer wavelengths are measured on.
  double referenceRadius() const { return kind == ShapeKind::Ellipsoid ? equatorialMeters : radiusMeters; }
};

struct CameraDesc {
  double latDeg = 0, lonDeg = 0;
  double altitudeMeters = 1e6;
  double headingDeg = 0, pitchDeg = -90;
};

struct LayerInfo {
  std::string name;
  std::string type;
  bool visible = true;
  std::string description;
};

struct WorldDesc {
  std::string file;   // the file it came from ("<memory>" for parseWorld without a name)
  std::string name;
  BodyKind body = BodyKind::Planet;
  ShapeDesc shape;
  std::vector<LayerInfo> layers;
  NodePtr height;                      // sum of the visible layers (constant 0 when none)
  std::optional<double> seaLevelMeters;
  TileBakeSettings tiles;
  int maxLevel = 20;
  bool bandLimit = true;               // [tiles] band_limit: tiles leave out what their texels cannot hold
  glm::dvec3 sunDirection{1, 0, 0};    // unit, towards the sun, body frame
  CameraDesc camera;
  LookDesc look;                       // atmosphere, materials, water, light (look.hpp)
  std::vector<std::string> usedFeatures;  // e.g. "layer:craters", "sea", "shape:mesh"
  std::vector<std::string> leftOut;       // what the world does not need, and is left out
};

// Whether this build can load shape-model (mesh) worlds (REGOLITH_WITH_OPENVDB).
bool buildHasOpenVDB();

// The body-frame unit direction at geodetic (lat, lon) with azimuth (degrees clockwise from
// north) and elevation above the horizon: the local east-north-up frame of the ellipsoid (and of
// a sphere), as Body::enuFrame gives it. render.sun_local, worldgen render --sun and the
// flythrough's time of day place the sun with it.
glm::dvec3 directionFromLocal(double latDeg, double lonDeg, double azimuthDeg, double elevationDeg);

// Parse a world file. Relative paths inside resolve against the file's folder.
WorldDesc loadWorld(const std::string& path);
// Parse world text; `file` is used in messages, `baseDir` for relative paths.
WorldDesc parseWorld(std::string_view text, const std::string& file = "<memory>",
                     const std::string& baseDir = ".");

}  // namespace regolith::terrain
