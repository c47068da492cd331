#pragma once
// Shape-model bodies: rays cast from the body centre against a closed OBJ/PLY mesh, exactly (a
// bounding volume hierarchy over its triangles), give r0(w) (the outermost crossing) and, from the
// hit triangle's normal, grad_S r0 = r0 (w - n / (n . w)); these are baked into Hermite tiles at
// a fixed level, and r0 is then reconstructed from those tiles (C1). Directions whose ray crosses
// the surface more than once (not star-shaped) are counted exactly; the radial model keeps the
// outermost crossing.
#include <memory>
#include <string>

#include "regolith/terrain/body.hpp"
#include "regolith/terrain/mesh.hpp"

namespace regolith::terrain {


// Policy for non-star-shaped meshes: refuse when the affected fraction exceeds `maxNonStar`.
struct ShapeModelOptions {
  double maxNonStarFraction = 0.02;
  int bakeLevel = 2;
  int bakeN = 33;
};

// Throws regolith::Error (naming the file) on unreadable meshes, rays that find no surface, or
// non-star-shaped meshes beyond the allowed fraction.
std::unique_ptr<BaseShape> makeMeshShape(const ShapeDesc& desc, const ShapeModelOptions& opt,
                                         ShapeModelReport* report);

// The mesh's own radius along w (outermost ray-triangle crossing, exact, no level set): the
// ground truth for tests and figures.
double meshRadiusAlong(const TriangleMesh& mesh, const glm::dvec3& w);

}  // namespace regolith::terrain
