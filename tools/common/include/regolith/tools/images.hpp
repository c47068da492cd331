#pragma once
// Images through OpenImageIO, written atomically (files.hpp) and read back before the rename:
// OpenImageIO's PNG writer does not report a full disk, so an image counts as written only once
// it reads back whole.
#include <cstdint>
#include <string>
#include <vector>

#include <OpenImageIO/imageio.h>

namespace regolith::tools {

// `data` holds spec.width x spec.height x spec.nchannels values of type `type`.
void writeImage(const std::string& path, const OIIO::ImageSpec& spec, const void* data, OIIO::TypeDesc type);
// The renderer's packed RGBA8 frames as 8-bit RGB (PNG or any format OpenImageIO writes).
void writeRgb8(const std::string& path, int width, int height, const std::vector<std::uint32_t>& rgba);

}  // namespace regolith::tools
