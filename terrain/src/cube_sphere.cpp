// Cube sphere: face table, gnomonic and equi-angular projections, exact Jacobians, the sphere
// gradient from face derivatives and the radial-surface normal. Formulas: docs/math.md
// sections 1, 4 and 5. Everything is in double; angles in radians; directions are unit vectors
// unless stated otherwise.
#include "regolith/terrain/cube_sphere.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <glm/geometric.hpp>
#include <numbers>
#include <string>

#include "regolith/terrain/error.hpp"

namespace regolith::terrain {
namespace {

constexpr double kQuarterPi = std::numbers::pi / 4.0;
constexpr double kFourOverPi = 4.0 / std::numbers::pi;

// The OpenGL major-axis table (docs/math.md section 1); face = 2 * axis + (component < 0).
// Function-local so that it is initialised before any use from another translation unit.
const std::array<FaceFrame, 6>& faceTable() {
  static const std::array<FaceFrame, 6> table = {{
      {{1.0, 0.0, 0.0}, {0.0, 0.0, -1.0}, {0.0, -1.0, 0.0}},   // 0 +X
      {{-1.0, 0.0, 0.0}, {0.0, 0.0, 1.0}, {0.0, -1.0, 0.0}},   // 1 -X
      {{0.0, 1.0, 0.0}, {1.0, 0.0, 0.0}, {0.0, 0.0, 1.0}},     // 2 +Y
      {{0.0, -1.0, 0.0}, {1.0, 0.0, 0.0}, {0.0, 0.0, -1.0}},   // 3 -Y
      {{0.0, 0.0, 1.0}, {1.0, 0.0, 0.0}, {0.0, -1.0, 0.0}},    // 4 +Z
      {{0.0, 0.0, -1.0}, {-1.0, 0.0, 0.0}, {0.0, -1.0, 0.0}},  // 5 -Z
  }};
  return table;
}

std::string showVec(const glm::dvec3& d) {
  return "(" + detail::show(d.x) + ", " + detail::show(d.y) + ", " + detail::show(d.z) + ")";
}

// (U, V) must be finite, and inside the equi-angular domain |U|, |V| < 2 (u = tan(pi U / 4)).
void checkProjectionCoord(Projection p, const glm::dvec2& UV) {
  requireFinite("U", UV.x);
  requireFinite("V", UV.y);
  if (p == Projection::EquiAngular && !(std::abs(UV.x) < 2.0 && std::abs(UV.y) < 2.0)) {
    throw Error("equi-angular (U, V) must be in (-2, 2), got (" + detail::show(UV.x) + ", " +
                detail::show(UV.y) + ")");
  }
}

// Projection coordinate of the plane ratio n/ma (ma > 0): gnomonic n/ma, equi-angular
// (4/pi) atan2(n, ma), which is exact on ties |n| = ma up to the rounding of pi/4 * 4/pi.
double projectRatio(Projection p, double n, double ma) {
  return p == Projection::Gnomonic ? n / ma : kFourOverPi * std::atan2(n, ma);
}

}  // namespace

const char* toString(Projection p) {
  switch (p) {
    case Projection::Gnomonic:
      return "gnomonic";
    case Projection::EquiAngular:
      return "equi-angular";
  }
  return "unknown";
}

const FaceFrame& faceFrame(int face) {
  requireRange("face", face, 0, 5);
  return faceTable()[static_cast<std::size_t>(face)];
}

double planeFromProjection(Projection p, double U) {
  return p == Projection::Gnomonic ? U : std::tan(kQuarterPi * U);
}

double projectionFromPlane(Projection p, double u) {
  return p == Projection::Gnomonic ? u : kFourOverPi * std::atan(u);
}

double planeDerivative(Projection p, double u) {
  return p == Projection::Gnomonic ? 1.0 : kQuarterPi * (1.0 + u * u);
}

FaceCoord faceFromDirection(Projection p, const glm::dvec3& d) {
  const bool finite = std::isfinite(d.x) && std::isfinite(d.y) && std::isfinite(d.z);
  if (!finite || (d.x == 0.0 && d.y == 0.0 && d.z == 0.0)) {
    throw Error("direction must be finite and non-zero, got " + showVec(d));
  }
  // Major axis with ties X, then Y, then Z, decided on d as given (no normalisation).
  const double ax = std::abs(d.x);
  const double ay = std::abs(d.y);
  const double az = std::abs(d.z);
  int axis = 2;
  if (ax >= ay && ax >= az) {
    axis = 0;
  } else if (ay >= az) {
    axis = 1;
  }
  const double component = d[static_cast<glm::length_t>(axis)];
  FaceCoord out;
  out.face = 2 * axis + (component < 0.0 ? 1 : 0);
  const FaceFrame& f = faceTable()[static_cast<std::size_t>(out.face)];
  const double ma = std::abs(component);
  // e_s and e_t are signed unit axes, so these dot products are exact.
  const double ns = glm::dot(f.s, d);
  const double nt = glm::dot(f.t, d);
  out.uv = glm::dvec2(std::clamp(projectRatio(p, ns, ma), -1.0, 1.0),
                      std::clamp(projectRatio(p, nt, ma), -1.0, 1.0));
  return out;
}

glm::dvec2 projectOntoFace(Projection p, int face, const glm::dvec3& d) {
  const FaceFrame& f = faceFrame(face);
  const double ma = glm::dot(f.major, d);
  if (!(ma > 0.0) || !std::isfinite(ma)) {
    throw Error("direction . e_m must be > 0 for face " + std::to_string(face) + ", got " +
                detail::show(ma) + " for direction " + showVec(d));
  }
  return {projectRatio(p, glm::dot(f.s, d), ma), projectRatio(p, glm::dot(f.t, d), ma)};
}

glm::dvec3 directionFromFace(Projection p, int face, const glm::dvec2& UV) {
  const FaceFrame& f = faceFrame(face);
  checkProjectionCoord(p, UV);
  const double u = planeFromProjection(p, UV.x);
  const double v = planeFromProjection(p, UV.y);
  const glm::dvec3 P = f.major + u * f.s + v * f.t;
  return P / std::sqrt(1.0 + u * u + v * v);
}

FaceJacobian faceJacobian(Projection p, int face, const glm::dvec2& UV) {
  checkProjectionCoord(p, UV);
  const double u = planeFromProjection(p, UV.x);
  const double v = planeFromProjection(p, UV.y);
  return faceJacobianFromPlane(face, u, v, planeDerivative(p, u), planeDerivative(p, v));
}

FaceJacobian faceJacobianFromPlane(int face, double u, double v, double cu, double cv) {
  const FaceFrame& f = faceFrame(face);
  FaceJacobian J = faceTangentsFromPlane(f, u, v, cu, cv);
  // w_uv = -(v e_s + u e_t)/rho^3 + 3uv P/rho^5.
  const glm::dvec3 P = f.major + u * f.s + v * f.t;
  const double rho2 = 1.0 + u * u + v * v;
  const double invRho3 = (1.0 / std::sqrt(rho2)) / rho2;
  const double invRho5 = invRho3 / rho2;
  J.wUV = (cu * cv) * (-(v * f.s + u * f.t) * invRho3 + (3.0 * u * v * invRho5) * P);
  return J;
}

glm::dvec3 sphereGradientFromFace(Projection p, int face, const glm::dvec2& UV, double hU,
                                  double hV) {
  const FaceFrame& f = faceFrame(face);
  checkProjectionCoord(p, UV);
  // Closed form in the gnomonic (u, v, rho), for both projections (docs/math.md section 4):
  // grad_S h = rho [h_u (e_s - u e_m) + h_v (e_t - v e_m)],  h_u = h_U / c(u).
  const double u = planeFromProjection(p, UV.x);
  const double v = planeFromProjection(p, UV.y);
  const double hu = hU / planeDerivative(p, u);
  const double hv = hV / planeDerivative(p, v);
  const double rho = std::sqrt(1.0 + u * u + v * v);
  return rho * (hu * (f.s - u * f.major) + hv * (f.t - v * f.major));
}

glm::dvec3 radialNormal(const glm::dvec3& w, double r, const glm::dvec3& gradSr) {
  // n ~ r w - grad_S r; with r > 0 and grad_S r tangent, n . w = r > 0 (outward).
  requireAbove("radius r", r, 0.0);
  const glm::dvec3 n = r * w - gradSr;
  const double len = glm::length(n);
  if (!(len > 0.0) || !std::isfinite(len)) {
    throw Error("radial normal undefined: |r w - grad_S r| = " + detail::show(len));
  }
  return n / len;
}

}  // namespace regolith::terrain
