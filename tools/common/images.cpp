#include "regolith/tools/images.hpp"

#include <cstdio>
#include <cstring>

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
  // A PNG ends with its IEND chunk: a file cut short (a full disk the writer did not report)
  // lacks it. Checked by hand, as libpng would print its own error lines reading it back.
  if (pf.destination().extension() == ".png" || pf.destination().extension() == ".PNG") {
    static const unsigned char iend[12] = {0, 0, 0, 0, 'I', 'E', 'N', 'D', 0xAE, 0x42, 0x60, 0x82};
    unsigned char tail[12] = {};
    std::FILE* f = std::fopen(tmp.c_str(), "rb");
    const bool whole = f && std::fseek(f, -12, SEEK_END) == 0 && std::fread(tail, 1, 12, f) == 12 &&
                       std::memcmp(tail, iend, 12) == 0;
    if (f) std::fclose(f);
    if (!whole) throw Error(path + ": write failed: the PNG is cut short (disk full or over a file-size limit?)");
    pf.commit();
    return;
  }
  // Other formats: read every pixel back; a truncated file fails here.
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
