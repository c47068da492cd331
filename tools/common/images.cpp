#include "regolith/tools/images.hpp"

#include "regolith/terrain/error.hpp"
#include "regolith/tools/files.hpp"

namespace regolith::tools {

void writeImage(const std::string& path, const OIIO::ImageSpec& spec, const void* data, OIIO::TypeDesc type) {
  PendingFile pf(path);
  const std::string tmp = pf.temp().string();
  {
    auto out = OIIO::ImageOutput::create(tmp);
    if (!out) throw Error(path + ": cannot create an image writer: " + OIIO::geterror());
    if (!out->open(tmp, spec) || !out->write_image(type, data) || !out->close())
      throw Error(path + ": write failed: " + out->geterror());
  }
  // Read every pixel back: a truncated file (a full disk the writer did not report) fails here.
  auto in = OIIO::ImageInput::open(tmp);
  if (!in) throw Error(path + ": write failed: the file does not read back (" + OIIO::geterror() + "; disk full?)");
  const OIIO::ImageSpec& got = in->spec();
  if (got.width != spec.width || got.height != spec.height || got.nchannels != spec.nchannels)
    throw Error(path + ": write failed: the file reads back as " + std::to_string(got.width) + "x" +
                std::to_string(got.height) + "x" + std::to_string(got.nchannels));
  std::vector<unsigned char> back(got.image_bytes());
  const bool ok = in->read_image(0, 0, 0, got.nchannels, got.format, back.data());
  const std::string err = ok ? "" : in->geterror();
  in->close();
  if (!ok) throw Error(path + ": write failed: the file does not read back whole (" + err + "; disk full?)");
  pf.commit();
}

void writeRgb8(const std::string& path, int width, int height, const std::vector<std::uint32_t>& rgba) {
  std::vector<unsigned char> rgb(std::size_t(width) * height * 3);
  for (std::size_t i = 0; i < rgba.size() && i * 3 + 2 < rgb.size(); ++i)
    for (int c = 0; c < 3; ++c) rgb[3 * i + c] = (rgba[i] >> (8 * c)) & 0xffu;
  writeImage(path, OIIO::ImageSpec(width, height, 3, OIIO::TypeDesc::UINT8), rgb.data(), OIIO::TypeDesc::UINT8);
}

}  // namespace regolith::tools
