#pragma once
// GLSL for the `reference` method: the body's height graph and base shape written out as code,
// with only the layers this world declares (no branch or constant for an absent layer). The
// generated text defines
//   vec4 heightGraph(dvec3 x);             // (H metres, dH/dx metres per unit x)
//   double baseRadius(dvec3 w, out vec3 gradS);  // r0 and grad_S r0
// and needs shaders/noise.glsl included before it.
#include <string>

#include "regolith/terrain/body.hpp"

namespace regolith::engine {

// Throws regolith::Error for layers that have no GPU port yet (eroded fBm) and for shape models.
std::string generateReferenceGlsl(const terrain::Body& body);

}  // namespace regolith::engine
