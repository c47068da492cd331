#pragma once
#include <cmath>
// The cube sphere: one face table, two projections with exact Jacobians, direction <-> face
// coordinates. Conventions (docs/architecture.md, docs/math.md section 1):
//  - Body frame right-handed, +Z polar axis, +X through longitude 0. Directions w are unit vectors.
//  - Face table: the OpenGL major-axis table; face = 2*axis + (component < 0). Every face frame is
//    left-handed (e_s x e_t = -e_m), so the outward tangent cross product is x_V x x_U.
//  - (U, V) in [-1, 1]^2 are the projection (quadtree) coordinates of a face; (u, v) the gnomonic
//    plane coordinates. Gnomonic: u = U. Equi-angular: u = tan(pi U / 4).
//  - Both projections extend smoothly past |U| = 1 (equi-angular for |U| < 2), which is what the
//    tile padding uses.
#include <cstdint>

#include <glm/vec2.hpp>
#include <glm/vec3.hpp>

namespace regolith::terrain {

enum class Projection : std::uint8_t { Gnomonic = 0, EquiAngular = 1 };

const char* toString(Projection p);

struct FaceFrame {
  glm::dvec3 major;  // e_m
  glm::dvec3 s;      // e_s
  glm::dvec3 t;      // e_t
};

// The face table (docs/math.md section 1). face in [0, 6).
const FaceFrame& faceFrame(int face);

// Gnomonic plane coordinate u from projection coordinate U, and c(u) = du/dU.
double planeFromProjection(Projection p, double U);
double projectionFromPlane(Projection p, double u);
double planeDerivative(Projection p, double u);  // c(u): 1 (gnomonic) or (pi/4)(1+u^2)

struct FaceCoord {
  int face = 0;
  glm::dvec2 uv{0.0};  // projection coordinates (U, V); in [-1, 1] for the face chosen
};

// Direction (any non-zero vector, need not be unit) -> face and (U, V). Ties decided on the
// vector as given: X, then Y, then Z. The result is clamped to [-1, 1].
FaceCoord faceFromDirection(Projection p, const glm::dvec3& d);

// Projection coordinates of direction d on a *given* face (d . e_m must be > 0). (U, V) may lie
// outside [-1, 1]; used for padding and for evaluating a neighbour face at a shared direction.
glm::dvec2 projectOntoFace(Projection p, int face, const glm::dvec3& d);

// (face, U, V) -> unit direction. Valid for |U|, |V| beyond 1 as far as the projection extends.
glm::dvec3 directionFromFace(Projection p, int face, const glm::dvec2& UV);

// Direction and its derivatives with respect to U and V (and the mixed one), exact.
struct FaceJacobian {
  glm::dvec3 w;    // unit direction
  glm::dvec3 wU;   // dw/dU
  glm::dvec3 wV;   // dw/dV
  glm::dvec3 wUV;  // d2w/dUdV
};
FaceJacobian faceJacobian(Projection p, int face, const glm::dvec2& UV);
// The same from gnomonic plane coordinates (u, v) and c(u), c(v) already computed (the tile bake
// computes them once per column and row instead of once per texel).
FaceJacobian faceJacobianFromPlane(int face, double u, double v, double cu, double cv);
// The same without the mixed derivative (wUV is left 0), for a face frame already looked up (the
// tile bake runs these operations per SIMD lane, terrain/src/tile_simd.cpp).
inline FaceJacobian faceTangentsFromPlane(const FaceFrame& f, double u, double v, double cu,
                                          double cv) {
  const glm::dvec3 P = f.major + u * f.s + v * f.t;
  const double rho2 = 1.0 + u * u + v * v;  // = |P|^2 (the frame is orthonormal)
  const double invRho = 1.0 / std::sqrt(rho2);
  const double invRho3 = invRho / rho2;
  FaceJacobian J;
  J.w = P * invRho;
  J.wU = cu * ((rho2 * f.s - u * P) * invRho3);
  J.wV = cv * ((rho2 * f.t - v * P) * invRho3);
  J.wUV = glm::dvec3(0.0);
  return J;
}

// Gradient on the unit sphere (a tangent vector, units of h per radian) from the derivatives of
// h with respect to the projection coordinates (h_U, h_V) at (face, U, V). docs/math.md section 4.
glm::dvec3 sphereGradientFromFace(Projection p, int face, const glm::dvec2& UV, double hU,
                                  double hV);

// Outward normal of the radial surface x(w) = r(w) w: n ~ r w - grad_S r (docs/math.md section 5).
// Returns a unit vector.
glm::dvec3 radialNormal(const glm::dvec3& w, double r, const glm::dvec3& gradSr);

}  // namespace regolith::terrain
