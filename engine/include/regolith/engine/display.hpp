#pragma once
// The full look's display transform on the CPU (shaders/display.h, the code the GPU runs): linear
// exposed radiance (RenderImage::radiance, an EXR from worldgen render --exr) to display-encoded
// sRGB in [0, 1], AgX then the sRGB curve. The GPU adds a triangular dither of one 8-bit level.
#include <glm/vec3.hpp>

namespace regolith::engine {

glm::vec3 displayEncode(const glm::vec3& exposedRadiance);

}  // namespace regolith::engine
