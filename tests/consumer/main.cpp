// Uses only the installed public headers: a world from text, a body, a height and a ray hit.
#include <cmath>
#include <cstdio>

#include <regolith/terrain/body.hpp>
#include <regolith/terrain/world.hpp>

int main() {
  using namespace regolith::terrain;
  const WorldDesc w = parseWorld(R"(
[shape]
type = "sphere"
radius = 1.0e5
[[layers]]
type = "fbm"
wavelength = 2.0e4
amplitude = 300.0
)");
  const Body body(w);
  const SurfacePoint t = body.surfaceAtLatLon(12.0, 34.0, Source::tiles(8));
  const SurfacePoint r = body.surfaceAtLatLon(12.0, 34.0, Source::direct());
  const auto hit = body.raycast({3e5, 0, 0}, {-1, 0, 0}, Source::tiles(8));
  std::printf("consumer: height %.4f m from tiles, %.4f m direct; ray hit at %.3f m\n",
              t.heightMeters, r.heightMeters, hit ? hit->distance : -1.0);
  const bool ok = std::abs(t.heightMeters - r.heightMeters) < 0.1 && hit.has_value();
  return ok ? 0 : 1;
}
