// shaders/display.h compiled as C++ (display.hpp).
#include "regolith/engine/display.hpp"

#include <glm/common.hpp>
#include <glm/exponential.hpp>
#include <glm/mat3x3.hpp>

namespace regolith::engine {

namespace shaderside {
using glm::clamp;
using glm::log2;
using glm::mat3;
using glm::max;
using glm::mix;
using glm::pow;
using glm::step;
using glm::vec3;
#include "display.h"
}  // namespace shaderside

glm::vec3 displayEncode(const glm::vec3& c) { return shaderside::srgbEncode(shaderside::agxDisplay(c)); }

}  // namespace regolith::engine
