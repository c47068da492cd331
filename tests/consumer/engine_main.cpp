// Links regolith::engine from the installed package: names a method and builds a camera (no
// device needed, so it runs on any machine).
#include <cstdio>

#include <glm/geometric.hpp>

#include <regolith/engine/renderer.hpp>
#include <regolith/terrain/world.hpp>

int main() {
  using namespace regolith;
  const terrain::Body body(terrain::parseWorld("[shape]\ntype = \"sphere\"\nradius = 1000.0\n"));
  const engine::Camera c = engine::cameraFromGeodetic(body, 10, 20, 500, 0, -90);
  std::printf("consumer_engine: method %s, camera at %.1f m from the centre\n",
              engine::toString(engine::renderMethodFromString("hermite")), glm::length(c.position));
  return 0;
}
