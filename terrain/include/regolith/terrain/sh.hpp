#pragma once
// Real spherical-harmonic expansions f(w) = sum_j c_j Y_j(w) of the symmetric (even-order) bases
// used for diffusion-MRI glyphs, with their analytic surface gradient; and the reader of NIfTI
// coefficient volumes. The `sh` shape type (world.hpp, docs/worlds.md) is r(w) = offset +
// scale f(w).
//
// Coefficient order (both bases): l = 0, 2, ..., order, and within each l, m = -l .. l; there are
// (order + 1)(order + 2) / 2 of them. With the complex harmonics Y_l^m of the Condon-Shortley
// convention (scipy.special.sph_harm), theta the colatitude and phi the azimuth of w:
//   tournier07 (MRtrix3):      m > 0: sqrt2 Re Y_l^m;  m = 0: Y_l^0;  m < 0: sqrt2 Im Y_l^|m|
//   descoteaux07 (DIPY):       m > 0: sqrt2 Im Y_l^m;  m = 0: Y_l^0;  m < 0: sqrt2 Re Y_l^|m|
// legacy = true gives DIPY's legacy forms: tournier07 without the sqrt2 factors (the MRtrix 0.2
// basis, in which MRtrix's dwi2SH wrote coefficient files then), descoteaux07 as above (DIPY's
// default, |m| for m < 0); legacy = false for descoteaux07 is the paper's Re Y_l^m for m < 0,
// which is (-1)^m times the legacy form.
#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

namespace regolith::terrain {

enum class ShBasis : std::uint8_t { Tournier07, Descoteaux07 };
const char* toString(ShBasis b);

inline constexpr int kMaxShOrder = 32;

struct ShExpansion {
  ShBasis basis = ShBasis::Tournier07;
  bool legacy = false;
  int order = 0;                  // even, 0..kMaxShOrder
  std::vector<double> coefficients;  // count(order) of them

  static int count(int order) { return (order + 1) * (order + 2) / 2; }
  // The even order with that many coefficients, or -1.
  static int orderForCount(std::size_t n);
  // Throws regolith::Error when the order or the coefficient count is invalid.
  void validate() const;
  // f at unit w, and (when gradS is given) its gradient on the unit sphere (tangent to it).
  double eval(const glm::dvec3& w, glm::dvec3* gradS) const;
};

// The values of one voxel (i, j, k) of a 4-D NIfTI-1 or NIfTI-2 volume (.nii or .nii.gz) along its
// fourth axis, as double. Throws regolith::Error naming the file for a missing or unreadable file,
// a volume that is not 4-D, or a voxel outside it.
std::vector<double> readNiftiVoxel(const std::string& path, const std::array<int, 3>& voxel);
// The whole 4-D volume's shape (nx, ny, nz, nt).
std::array<int, 4> niftiShape(const std::string& path);

}  // namespace regolith::terrain
