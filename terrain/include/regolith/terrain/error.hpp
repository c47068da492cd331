#pragma once
// Error channel for bad input (a user's parameter, file or device): regolith::Error carries a
// readable message that names the parameter, the value and the allowed range. Broken contracts
// inside the library (bugs) are asserts, not Errors.
#include <cmath>
#include <sstream>
#include <stdexcept>
#include <string>

namespace regolith {

class Error : public std::runtime_error {
 public:
  explicit Error(const std::string& what) : std::runtime_error(what) {}
};

namespace detail {
template <class T>
std::string show(const T& v) {
  std::ostringstream os;
  os.precision(17);
  os << v;
  return os.str();
}
}  // namespace detail

// Throws Error("<name> must be in [lo, hi], got v") when v is outside [lo, hi] or NaN.
template <class T>
void requireRange(const char* name, T v, T lo, T hi) {
  bool bad = !(v >= lo && v <= hi);  // also catches NaN for floating T
  if (bad) {
    throw Error(std::string(name) + " must be in [" + detail::show(lo) + ", " + detail::show(hi) +
                "], got " + detail::show(v));
  }
}

// Throws Error("<name> must be finite, got v") for NaN or Inf.
inline void requireFinite(const char* name, double v) {
  if (!std::isfinite(v)) throw Error(std::string(name) + " must be finite, got " + detail::show(v));
}

// Throws Error("<name> must be > lo, got v").
inline void requireAbove(const char* name, double v, double lo) {
  if (!(v > lo) || !std::isfinite(v))
    throw Error(std::string(name) + " must be finite and > " + detail::show(lo) + ", got " +
                detail::show(v));
}

}  // namespace regolith
