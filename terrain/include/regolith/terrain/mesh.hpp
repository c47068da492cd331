#pragma once
// Triangle meshes for shape-model bodies: OBJ (v / f lines, polygons fan-triangulated, v/vt/vn
// index forms, negative indices) and ASCII PLY (vertex x y z, face lists). Errors name
// file:line and the problem.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

namespace regolith::terrain {

struct TriangleMesh {
  std::vector<glm::dvec3> vertices;
  std::vector<std::array<std::uint32_t, 3>> triangles;
};

TriangleMesh loadMesh(const std::string& path);
void saveObj(const TriangleMesh& mesh, const std::string& path);

// Mean distance of the vertices from the origin.
double meanVertexRadius(const TriangleMesh& mesh);

}  // namespace regolith::terrain
