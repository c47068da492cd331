#pragma once
// Camera helpers for the flythrough: orientation kept level with the local vertical (no roll),
// geodetic heading/pitch for display and for `worldgen render --camera`.
#include <glm/vec3.hpp>

#include "regolith/engine/renderer.hpp"
#include "regolith/terrain/body.hpp"

namespace regolith::fly {

// Unit radial direction at p (the "up" the camera is kept level with).
glm::dvec3 radialUp(const glm::dvec3& p);
// Re-orthonormalises forward/up with up as close to the radial direction as possible.
void levelCamera(engine::Camera& cam);
// Yaw about the radial up, pitch about the camera's right axis (radians); pitch is clamped so
// forward stays at least 1 degree away from straight up/down.
void yawPitch(engine::Camera& cam, double yaw, double pitch);

struct GeoPose {
  double latDeg = 0, lonDeg = 0, altMeters = 0;  // geodetic (GeographicLib)
  double headingDeg = 0, pitchDeg = 0;           // as cameraFromGeodetic takes them
};
GeoPose geoPose(const terrain::Body& body, const engine::Camera& cam);

}  // namespace regolith::fly
