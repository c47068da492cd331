#pragma once
// Writing the renderer's packed RGBA8 frames as 8-bit RGB images (OpenImageIO), shared by
// worldgen render/report and the render benchmark.
#include <cstdint>
#include <string>
#include <vector>

#include <OpenImageIO/imageio.h>

#include "regolith/terrain/error.hpp"

namespace regolith::tools {

inline void writeRgb8(const std::string& path, int width, int height,
                      const std::vector<std::uint32_t>& rgba) {
  std::vector<unsigned char> rgb(std::size_t(width) * height * 3);
  for (std::size_t i = 0; i < rgba.size(); ++i)
    for (int c = 0; c < 3; ++c) rgb[3 * i + c] = (rgba[i] >> (8 * c)) & 0xffu;
  auto out = OIIO::ImageOutput::create(path);
  if (!out) throw Error(path + ": cannot create image writer: " + OIIO::geterror());
  const OIIO::ImageSpec spec(width, height, 3, OIIO::TypeDesc::UINT8);
  if (!out->open(path, spec) || !out->write_image(OIIO::TypeDesc::UINT8, rgb.data()) || !out->close())
    throw Error(path + ": write failed: " + out->geterror());
}

}  // namespace regolith::tools
