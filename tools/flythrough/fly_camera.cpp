#include "fly_camera.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>

#include <glm/geometric.hpp>
#include <glm/mat3x3.hpp>

namespace regolith::fly {

namespace {
glm::dvec3 rotate(const glm::dvec3& v, const glm::dvec3& axis, double angle) {
  // Rodrigues.
  const double c = std::cos(angle), s = std::sin(angle);
  return v * c + glm::cross(axis, v) * s + axis * glm::dot(axis, v) * (1.0 - c);
}
}  // namespace

glm::dvec3 radialUp(const glm::dvec3& p) {
  const double l = glm::length(p);
  return l > 0 ? p / l : glm::dvec3(0, 0, 1);
}

void levelCamera(engine::Camera& cam) {
  const glm::dvec3 r = radialUp(cam.position);
  cam.forward = glm::normalize(cam.forward);
  glm::dvec3 right = glm::cross(cam.forward, r);
  if (glm::length(right) < 1e-9) right = glm::cross(cam.forward, cam.up);
  right = glm::normalize(right);
  cam.up = glm::normalize(glm::cross(right, cam.forward));
}

void yawPitch(engine::Camera& cam, double yaw, double pitch) {
  const glm::dvec3 r = radialUp(cam.position);
  cam.forward = glm::normalize(rotate(cam.forward, r, yaw));
  const glm::dvec3 right = glm::normalize(glm::cross(cam.forward, r));
  const double limit = (89.0 / 180.0) * std::numbers::pi;
  const double current = std::asin(std::clamp(glm::dot(cam.forward, r), -1.0, 1.0));
  const double target = std::clamp(current + pitch, -limit, limit);
  cam.forward = glm::normalize(rotate(cam.forward, right, target - current));
  levelCamera(cam);
}

GeoPose geoPose(const terrain::Body& body, const engine::Camera& cam) {
  GeoPose g;
  body.altitudeOf(cam.position, g.latDeg, g.lonDeg, g.altMeters);
  const glm::dmat3 enu = body.enuFrame(g.latDeg, g.lonDeg);
  const double e = glm::dot(cam.forward, enu[0]), n = glm::dot(cam.forward, enu[1]),
               u = glm::dot(cam.forward, enu[2]);
  g.headingDeg = std::atan2(e, n) * 180.0 / std::numbers::pi;
  if (g.headingDeg < 0) g.headingDeg += 360.0;
  g.pitchDeg = std::asin(std::clamp(u, -1.0, 1.0)) * 180.0 / std::numbers::pi;
  return g;
}

}  // namespace regolith::fly
