// The `regolith` Python module: worlds, bodies, queries, ray hits and tiles as NumPy arrays
// (docs/python.md). Every batch call converts its inputs to float64 arrays (any real dtype; other
// dtypes and mismatched shapes are a ValueError naming the argument), releases the GIL, and runs
// the same C++ calls as the library, so results equal the C++ results bit for bit.
#include <dlfcn.h>

#include <cmath>
#include <cstdlib>
#include <memory>
#include <numbers>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <glm/geometric.hpp>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include "regolith/terrain/body.hpp"
#include "regolith/terrain/error.hpp"
#include "regolith/terrain/streaming.hpp"
#include "regolith/terrain/world.hpp"
#include "regolith/tools/images.hpp"
#ifdef REGOLITH_PY_ENGINE
#include "regolith/engine/context.hpp"
#include "regolith/engine/renderer.hpp"
#endif

namespace py = pybind11;
using namespace regolith;
using namespace regolith::terrain;

namespace {

using F64 = py::array_t<double, py::array::c_style | py::array::forcecast>;

// A real-valued argument as a C-contiguous float64 array; anything else is refused by name.
F64 realArray(const py::handle& obj, const char* name) {
  py::array a = py::array::ensure(obj);
  if (!a) throw py::value_error(std::string(name) + ": expected an array of numbers");
  const char k = a.dtype().kind();
  if (k != 'f' && k != 'i' && k != 'u')
    throw py::value_error(std::string(name) + ": expected real numbers, got dtype " +
                          std::string(py::str(a.dtype())));
  return F64::ensure(a);
}

std::vector<py::ssize_t> shapeOf(const py::array& a) { return {a.shape(), a.shape() + a.ndim()}; }

// An array of 3-vectors, (..., 3): the shape without its last axis.
std::vector<py::ssize_t> vectorsShape(const py::array& a, const char* name) {
  if (a.ndim() < 1 || a.shape(a.ndim() - 1) != 3) throw py::value_error(std::string(name) + ": expected shape (..., 3)");
  auto s = shapeOf(a);
  s.pop_back();
  return s;
}

// The folder of this module's shared object (for the shipped worlds beside an install).
std::filesystem::path moduleDir() {
  Dl_info info{};
  if (dladdr(reinterpret_cast<void*>(&moduleDir), &info) && info.dli_fname)
    return std::filesystem::path(info.dli_fname).parent_path();
  return {};
}

// A path, or the name of a shipped world: $REGOLITH_DATA_DIR/worlds, then the share folder of
// the prefix this module is installed in (lib/python3/dist-packages/../../../share), then the
// build tree's (build/python/../share).
std::string worldFile(const std::string& arg) {
  namespace fs = std::filesystem;
  std::error_code ec;
  if (fs::exists(arg, ec)) return arg;
  std::vector<fs::path> dirs;
  if (const char* d = std::getenv("REGOLITH_DATA_DIR"); d && *d) dirs.push_back(fs::path(d) / "worlds");
  const fs::path m = moduleDir();
  dirs.push_back(m / "../../../share/regolith/worlds");
  dirs.push_back(m / "../share/regolith/worlds");
  for (const auto& d : dirs) {
    const fs::path f = (d / (arg + ".toml")).lexically_normal();
    if (fs::is_regular_file(f, ec)) return f.string();
  }
  throw Error(arg + ": no such world file, and no shipped world of that name");
}

Source sourceOf(const py::object& s) {
  if (s.is_none()) return Source{};
  if (py::isinstance<py::str>(s)) {
    const std::string v = s.cast<std::string>();
    if (v == "reference") return Source::direct();
    if (v == "tiles") return Source{};
    throw py::value_error("source: expected \"tiles\", \"reference\" or a tile level, got \"" + v + "\"");
  }
  if (py::isinstance<py::int_>(s)) {
    const int level = s.cast<int>();
    if (level < 0 || level > kMaxTileLevel)
      throw py::value_error("source: tile level " + std::to_string(level) + " is outside [0, " +
                            std::to_string(kMaxTileLevel) + "]");
    return Source::tiles(level);
  }
  throw py::value_error("source: expected \"tiles\", \"reference\" or a tile level");
}

py::dict describe(const WorldDesc& w) {
  py::dict d;
  d["name"] = w.name;
  d["file"] = w.file;
  d["body"] = toString(w.body);
  d["shape"] = toString(w.shape.kind);
  d["radius_m"] = w.shape.radiusMeters;
  py::list layers;
  for (const auto& l : w.layers) {
    py::dict ld;
    ld["name"] = l.name;
    ld["type"] = l.type;
    ld["visible"] = l.visible;
    ld["description"] = l.description;
    layers.append(ld);
  }
  d["layers"] = layers;
  d["sea_level_m"] = w.seaLevelMeters ? py::cast(*w.seaLevelMeters) : py::none();
  d["tile_N"] = w.tiles.N;
  d["tile_padding"] = w.tiles.pad;
  d["max_level"] = w.maxLevel;
  d["uses"] = w.usedFeatures;
  d["leaves_out"] = w.leftOut;
  return d;
}

struct World {
  WorldDesc desc;
};

py::array_t<double> newArray(std::vector<py::ssize_t> shape, py::ssize_t last = 0) {
  if (last) shape.push_back(last);
  return py::array_t<double>(shape);
}

// Images through the tools' writer (atomic, read back before the rename).
void writeArrayImage(const std::string& path, const py::array& image, const std::vector<std::string>& channels) {
  if (image.ndim() != 2 && image.ndim() != 3) throw py::value_error("image: expected shape (H, W) or (H, W, C)");
  const int H = int(image.shape(0)), W = int(image.shape(1)), C = image.ndim() == 3 ? int(image.shape(2)) : 1;
  if (H < 1 || W < 1 || C < 1 || C > 64 || std::int64_t(H) * W > (1LL << 28))
    throw py::value_error("image: at most 2^28 pixels and 64 channels");
  const char k = image.dtype().kind();
  OIIO::TypeDesc type = OIIO::TypeDesc::FLOAT;
  py::array data;
  if (k == 'u' && image.itemsize() == 1) {
    type = OIIO::TypeDesc::UINT8;
    data = py::array_t<std::uint8_t, py::array::c_style | py::array::forcecast>::ensure(image);
  } else if (k == 'u' && image.itemsize() == 2) {
    type = OIIO::TypeDesc::UINT16;
    data = py::array_t<std::uint16_t, py::array::c_style | py::array::forcecast>::ensure(image);
  } else if (k == 'f' || k == 'i' || k == 'u') {
    data = py::array_t<float, py::array::c_style | py::array::forcecast>::ensure(image);
  } else {
    throw py::value_error("image: expected uint8, uint16 or real numbers, got dtype " + std::string(py::str(image.dtype())));
  }
  OIIO::ImageSpec spec(W, H, C, type);
  if (!channels.empty()) {
    if (int(channels.size()) != C) throw py::value_error("channels: one name per channel");
    spec.channelnames = channels;
  }
  const void* p = data.data();
  py::gil_scoped_release nogil;
  tools::writeImage(path, spec, p, type);
}

py::tuple readArrayImage(const std::string& path) {
  auto in = OIIO::ImageInput::open(path);
  if (!in) throw Error(path + ": cannot read the image: " + OIIO::geterror());
  const OIIO::ImageSpec spec = in->spec();
  const OIIO::TypeDesc t = spec.format == OIIO::TypeDesc::UINT8 || spec.format == OIIO::TypeDesc::UINT16
                               ? spec.format : OIIO::TypeDesc(OIIO::TypeDesc::FLOAT);
  const std::vector<py::ssize_t> shape{spec.height, spec.width, spec.nchannels};
  py::array a = t == OIIO::TypeDesc::UINT8 ? py::array(py::array_t<std::uint8_t>(shape))
                : t == OIIO::TypeDesc::UINT16 ? py::array(py::array_t<std::uint16_t>(shape))
                                              : py::array(py::array_t<float>(shape));
  if (!in->read_image(0, 0, 0, spec.nchannels, t, a.mutable_data()))
    throw Error(path + ": cannot read the image: " + in->geterror());
  return py::make_tuple(a, spec.channelnames);
}

#ifdef REGOLITH_PY_ENGINE
// The Vulkan raymarcher kept across frames (context, pipelines, streaming quadtree, GPU tile
// atlas), set up as `worldgen render` sets it up, so a frame's camera gives `worldgen render`'s
// pixels; a dataset of many frames pays for the set-up once.
class PyRenderer {
 public:
  PyRenderer(py::object bodyObj, std::pair<int, int> size, const std::string& method, const std::string& look,
             const std::vector<std::string>& outputs, int maxTiles, double fovYDeg, const py::object& level)
      : bodyObj_(std::move(bodyObj)), body_(bodyObj_.cast<const Body&>()), W_(size.first), H_(size.second),
        fov_(fovYDeg) {
    using namespace regolith::engine;
    if (W_ < 16 || H_ < 16 || W_ > 8192 || H_ > 8192 || std::int64_t(W_) * H_ > 4096LL * 4096)
      throw py::value_error("size: (width, height) each in [16, 8192], at most 4096 x 4096 pixels");
    if (maxTiles < 6 || maxTiles > 20000) throw py::value_error("max_tiles: in [6, 20000]");
    if (!(fovYDeg >= 1.0 && fovYDeg <= 170.0)) throw py::value_error("fov_y_deg: in [1, 170] degrees");
    for (const auto& o : outputs) {
      if (o == "rgb") rgb_ = true;
      else if (o == "depth") depth_ = true;
      else if (o == "normal") normal_ = true;
      else if (o == "latlon") latlon_ = true;
      else throw py::value_error("outputs: \"" + o + "\" is not one of rgb, depth, normal, latlon");
    }
    int uniform = -1;  // a uniform tile level (as `worldgen render --level`), else streamed tiles
    if (!level.is_none()) {
      uniform = level.cast<int>();
      if (uniform < 0 || uniform > 10) throw py::value_error("level: a uniform tile level in [0, 10], or None to stream");
      if (6.0 * std::ldexp(1.0, 2 * uniform) > maxTiles)
        throw py::value_error("level: level " + std::to_string(uniform) + " is " +
                              std::to_string(std::llround(6.0 * std::ldexp(1.0, 2 * uniform))) +
                              " tiles, more than max_tiles " + std::to_string(maxTiles));
    }
    RenderSettings s;
    s.width = W_;
    s.height = H_;
    s.method = renderMethodFromString(method);
    s.look = lookFromString(look);
    s.aux = depth_ || normal_ || latlon_;
    py::gil_scoped_release nogil;
    ctx_ = std::make_unique<Context>();
    if (uniform >= 0) {
      renderer_ = std::make_unique<Renderer>(*ctx_, body_, s);
      renderer_->setTiles(uniformTiles(uniform));
      return;
    }
    const StillStreaming still = stillStreaming(body_, std::size_t(maxTiles));
    streamer_ = std::make_unique<TileStreamer>(body_, still.stream);
    renderer_ = std::make_unique<Renderer>(*ctx_, body_, s);
    renderer_->setStreamer(*streamer_, still.gpu);
  }

  std::string device() const { return ctx_->deviceName(); }
  std::vector<double> sun() const {
    const glm::dvec3 d = renderer_->sun();
    return {d.x, d.y, d.z};
  }
  void setSun(const py::object& v) {
    const F64 a = realArray(v, "sun");
    if (a.size() != 3) throw py::value_error("sun: a body-frame direction (x, y, z) towards the sun");
    const glm::dvec3 d(a.data()[0], a.data()[1], a.data()[2]);
    if (!std::isfinite(d.x) || !std::isfinite(d.y) || !std::isfinite(d.z) || glm::length(d) == 0)
      throw py::value_error("sun: a finite, non-zero direction");
    renderer_->setSun(d);
  }
  std::pair<int, int> size() const { return {W_, H_}; }

  py::dict render(const py::object& camera) {
    using namespace regolith::engine;
    const auto& c0 = body_.desc().camera;
    std::vector<double> v{c0.latDeg, c0.lonDeg, c0.altitudeMeters, c0.headingDeg, c0.pitchDeg};
    if (!camera.is_none()) {
      const auto given = camera.cast<std::vector<double>>();
      if (given.size() != 3 && given.size() != 5)
        throw py::value_error("camera: (lat, lon, alt) or (lat, lon, alt, heading, pitch), degrees and metres");
      for (std::size_t i = 0; i < given.size(); ++i) v[i] = given[i];
    }
    const Camera cam = cameraFromGeodetic(body_, v[0], v[1], v[2], v[3], v[4], fov_);
    const double below = body_.surfaceAt(cam.position, Source::direct()).radiusMeters - glm::length(cam.position);
    if (below > 0 &&
        PyErr_WarnEx(PyExc_UserWarning,
                     ("render: the camera is " + std::to_string(below) + " m below the surface").c_str(), 1) != 0)
      throw py::error_already_set();
    RenderImage img;
    {
      py::gil_scoped_release nogil;
      (void)renderer_->render(cam);  // the camera's tiles produced and uploaded (as worldgen render)
      img = renderer_->render(cam);
    }
    py::dict out;
    if (rgb_) {
      py::array_t<std::uint8_t> a({py::ssize_t(H_), py::ssize_t(W_), py::ssize_t(3)});
      std::uint8_t* p = a.mutable_data();
      for (std::size_t i = 0; i < img.rgba.size(); ++i)
        for (int c = 0; c < 3; ++c) p[3 * i + c] = std::uint8_t((img.rgba[i] >> (8 * c)) & 0xffu);
      out["rgb"] = a;
    }
    if (depth_ || normal_ || latlon_) {
      auto d = newArray({H_, W_});
      auto n = newArray({H_, W_}, 3);
      auto ll = newArray({H_, W_}, 2);
      for (int y = 0; y < H_; ++y)
        for (int x = 0; x < W_; ++x) {
          const std::size_t i = std::size_t(y) * W_ + x;
          const glm::vec4 a = img.aux[i];
          const bool hit = a.w >= 0;
          d.mutable_data()[i] = hit ? double(a.w) : std::nan("");
          for (int c = 0; c < 3; ++c) n.mutable_data()[3 * i + c] = hit ? double(a[c]) : std::nan("");
          double la = std::nan(""), lo = std::nan(""), hh;
          if (hit) body_.bodyToGeodetic(cam.position + double(a.w) * pixelRay(cam, W_, H_, x, y), la, lo, hh);
          ll.mutable_data()[2 * i] = la;
          ll.mutable_data()[2 * i + 1] = lo;
        }
      if (depth_) out["depth"] = d;
      if (normal_) out["normal"] = n;
      if (latlon_) out["latlon"] = ll;
    }
    out["camera"] = cameraDict(cam, v);
    out["device"] = device();
    return out;
  }

 private:
  // The pose as the shader forms its rays (pixelRay): a pinhole with the optical axis `forward`,
  // pixel centres at integer + 0.5, in OpenCV's axes (x right, y down, z forward).
  py::dict cameraDict(const engine::Camera& cam, const std::vector<double>& geo) const {
    const glm::dvec3 fw = glm::normalize(cam.forward), right = glm::normalize(glm::cross(fw, cam.up));
    const glm::dvec3 up = glm::cross(right, fw), down = -up;
    const double ty = std::tan(0.5 * cam.fovYDeg * std::numbers::pi / 180.0);
    const double f = 0.5 * H_ / ty;  // = 0.5 W / tx: square pixels
    py::dict cd;
    cd["position"] = std::vector<double>{cam.position.x, cam.position.y, cam.position.z};
    cd["forward"] = std::vector<double>{fw.x, fw.y, fw.z};
    cd["up"] = std::vector<double>{cam.up.x, cam.up.y, cam.up.z};
    cd["fov_y_deg"] = cam.fovYDeg;
    cd["geodetic"] = geo;  // lat, lon, altitude, heading, pitch
    cd["K"] = std::vector<std::vector<double>>{{f, 0, 0.5 * W_}, {0, f, 0.5 * H_}, {0, 0, 1}};
    cd["R_body_from_camera"] = std::vector<std::vector<double>>{
        {right.x, down.x, fw.x}, {right.y, down.y, fw.y}, {right.z, down.z, fw.z}};
    return cd;
  }

  py::object bodyObj_;  // keeps the Body alive as long as the renderer
  const Body& body_;
  int W_, H_;
  double fov_;
  bool rgb_ = false, depth_ = false, normal_ = false, latlon_ = false;
  std::unique_ptr<engine::Context> ctx_;
  std::unique_ptr<TileStreamer> streamer_;
  std::unique_ptr<engine::Renderer> renderer_;  // destroyed first: it holds the context's objects
};
#endif

}  // namespace

PYBIND11_MODULE(regolith, m) {
  m.doc() = "Regolith: procedural planet and asteroid terrain as NumPy arrays (docs/python.md)";
  // regolith::Error (and WorldError, with file:line:col in its message) -> regolith.Error.
  static py::exception<Error> error(m, "Error", PyExc_RuntimeError);
  py::register_exception_translator([](std::exception_ptr p) {
    try {
      if (p) std::rethrow_exception(p);
    } catch (const Error& e) {
      error(e.what());
    }
  });

  py::class_<World>(m, "World", "A parsed world file (docs/worlds.md).")
      .def_property_readonly("description", [](const World& w) { return describe(w.desc); },
                             "the world as a dict: name, file, body, shape, radius_m, layers, ...")
      .def("__repr__", [](const World& w) { return "<regolith.World '" + w.desc.name + "' from " + w.desc.file + ">"; });

  m.def("load_world", [](const std::string& pathOrName) { return World{loadWorld(worldFile(pathOrName))}; },
        py::arg("path_or_name"), "Reads a world file, or a shipped world by name (earth, mars, moon, ...).");
  m.def("parse_world", [](const std::string& text, const std::string& name) { return World{parseWorld(text, name)}; },
        py::arg("text"), py::arg("name") = "<memory>", "Parses world TOML text.");

  py::class_<Body>(m, "Body", "A body: base shape, height graph, tiles and queries.")
      .def(py::init([](const World& w) { return std::make_unique<Body>(w.desc); }), py::arg("world"))
      .def_property_readonly("reference_radius", &Body::referenceRadius)
      .def_property_readonly("min_radius", &Body::minRadius)
      .def_property_readonly("max_radius", &Body::maxRadius)
      .def_property_readonly("default_level", &Body::defaultLevel)
      .def("surface",
           [](const Body& b, const py::object& latIn, const py::object& lonIn, const py::object& source) {
             const F64 lat = realArray(latIn, "lat"), lon = realArray(lonIn, "lon");
             if (shapeOf(lat) != shapeOf(lon)) throw py::value_error("lat and lon must have the same shape");
             const Source src = sourceOf(source);
             const std::size_t n = std::size_t(lat.size());
             std::vector<SurfacePoint> pts(n);
             std::vector<glm::dvec3> dirs(n);
             const double* la = lat.data();
             const double* lo = lon.data();
             {
               py::gil_scoped_release nogil;
               for (std::size_t i = 0; i < n; ++i) {
                 requireRange("latitude", la[i], -90.0, 90.0);
                 requireFinite("longitude", lo[i]);
                 double l = std::fmod(lo[i] + 180.0, 360.0);
                 if (l < 0) l += 360.0;
                 dirs[i] = b.directionAt(la[i], l - 180.0);  // as Body::surfaceAtLatLon
               }
               b.surfaceBatch(dirs.data(), n, src, pts.data());
             }
             const auto shape = shapeOf(lat);
             auto height = newArray(shape), radius = newArray(shape), geo = newArray(shape),
                  slope = newArray(shape), glat = newArray(shape), glon = newArray(shape);
             auto normal = newArray(shape, 3), point = newArray(shape, 3);
             py::array_t<int> level(shape);
             double *h = height.mutable_data(), *r = radius.mutable_data(), *g = geo.mutable_data(),
                    *s = slope.mutable_data(), *nn = normal.mutable_data(), *pp = point.mutable_data(),
                    *a = glat.mutable_data(), *o = glon.mutable_data();
             int* lv = level.mutable_data();
             for (std::size_t i = 0; i < n; ++i) {
               const SurfacePoint& p = pts[i];
               h[i] = p.heightMeters;
               r[i] = p.radiusMeters;
               g[i] = p.geodeticHeightMeters;
               s[i] = p.slopeDeg;
               a[i] = p.latDeg;
               o[i] = p.lonDeg;
               lv[i] = p.level;
               for (int c = 0; c < 3; ++c) {
                 nn[3 * i + c] = p.normal[c];
                 pp[3 * i + c] = p.position[c];
               }
             }
             py::dict d;
             d["height"] = height;
             d["radius"] = radius;
             d["geodetic_height"] = geo;
             d["normal"] = normal;
             d["point"] = point;
             d["slope_deg"] = slope;
             d["lat"] = glat;
             d["lon"] = glon;
             d["level"] = level;
             return d;
           },
           py::arg("lat"), py::arg("lon"), py::arg("source") = py::none(),
           "Height, radius, geodetic height, normal (..., 3), body-frame point (..., 3), slope and the "
           "surface point's geodetic lat/lon at each (lat, lon) in degrees. source: None or \"tiles\" "
           "(the default level's Hermite tiles), an int tile level, or \"reference\" (direct evaluation).")
      .def("raycast",
           [](const Body& b, const py::object& oIn, const py::object& dIn, const py::object& source) {
             const F64 o = realArray(oIn, "origins"), d = realArray(dIn, "directions");
             const auto shape = vectorsShape(o, "origins");
             if (shapeOf(o) != shapeOf(d)) throw py::value_error("origins and directions must have the same shape");
             const Source src = sourceOf(source);
             const std::size_t n = std::size_t(o.size() / 3);
             std::vector<glm::dvec3> O(n), D(n);
             for (std::size_t i = 0; i < n; ++i)
               for (int c = 0; c < 3; ++c) {
                 O[i][c] = o.data()[3 * i + c];
                 D[i][c] = d.data()[3 * i + c];
               }
             std::vector<std::optional<RayHit>> hits(n);
             {
               py::gil_scoped_release nogil;
               b.raycastBatch(O.data(), D.data(), n, src, hits.data());
             }
             auto dist = newArray(shape), point = newArray(shape, 3), normal = newArray(shape, 3);
             py::array_t<bool> hit(shape);
             double *dd = dist.mutable_data(), *pp = point.mutable_data(), *nn = normal.mutable_data();
             bool* hh = hit.mutable_data();
             for (std::size_t i = 0; i < n; ++i) {
               hh[i] = hits[i].has_value();
               dd[i] = hits[i] ? hits[i]->distance : std::nan("");
               for (int c = 0; c < 3; ++c) {
                 pp[3 * i + c] = hits[i] ? hits[i]->surface.position[c] : std::nan("");
                 nn[3 * i + c] = hits[i] ? hits[i]->surface.normal[c] : std::nan("");
               }
             }
             py::dict r;
             r["hit"] = hit;
             r["distance"] = dist;
             r["point"] = point;
             r["normal"] = normal;
             return r;
           },
           py::arg("origins"), py::arg("directions"), py::arg("source") = py::none(),
           "Ray hits from body-frame origins (..., 3) along directions (..., 3): a hit mask, the distance "
           "along the unit direction (NaN on a miss), the hit point and normal.")
      .def("geodetic_to_body",
           [](const Body& b, const py::object& latIn, const py::object& lonIn, const py::object& hIn) {
             const F64 lat = realArray(latIn, "lat"), lon = realArray(lonIn, "lon"), h = realArray(hIn, "height");
             if (shapeOf(lat) != shapeOf(lon) || shapeOf(lat) != shapeOf(h))
               throw py::value_error("lat, lon and height must have the same shape");
             auto out = newArray(shapeOf(lat), 3);
             double* p = out.mutable_data();
             for (py::ssize_t i = 0; i < lat.size(); ++i) {
               requireRange("latitude", lat.data()[i], -90.0, 90.0);
               const glm::dvec3 q = b.geodeticToBody(lat.data()[i], lon.data()[i], h.data()[i]);
               for (int c = 0; c < 3; ++c) p[3 * i + c] = q[c];
             }
             return out;
           },
           py::arg("lat"), py::arg("lon"), py::arg("height"), "Body-frame points (..., 3) in metres.")
      .def("body_to_geodetic",
           [](const Body& b, const py::object& pIn) {
             const F64 p = realArray(pIn, "points");
             const auto shape = vectorsShape(p, "points");
             auto lat = newArray(shape), lon = newArray(shape), h = newArray(shape);
             for (py::ssize_t i = 0; i < p.size() / 3; ++i) {
               const glm::dvec3 q(p.data()[3 * i], p.data()[3 * i + 1], p.data()[3 * i + 2]);
               b.bodyToGeodetic(q, lat.mutable_data()[i], lon.mutable_data()[i], h.mutable_data()[i]);
             }
             return py::make_tuple(lat, lon, h);
           },
           py::arg("points"), "(lat, lon, height) arrays from body-frame points (..., 3).")
      .def("enu_frame",
           [](const Body& b, const py::object& latIn, const py::object& lonIn) {
             const F64 lat = realArray(latIn, "lat"), lon = realArray(lonIn, "lon");
             if (shapeOf(lat) != shapeOf(lon)) throw py::value_error("lat and lon must have the same shape");
             auto shape = shapeOf(lat);
             shape.push_back(3);
             shape.push_back(3);
             py::array_t<double> out(shape);
             double* p = out.mutable_data();
             for (py::ssize_t i = 0; i < lat.size(); ++i) {
               requireRange("latitude", lat.data()[i], -90.0, 90.0);
               const glm::dmat3 e = b.enuFrame(lat.data()[i], lon.data()[i]);
               for (int row = 0; row < 3; ++row)      // rows: east, north, up
                 for (int c = 0; c < 3; ++c) p[9 * i + 3 * row + c] = e[row][c];
             }
             return out;
           },
           py::arg("lat"), py::arg("lon"), "(..., 3, 3): rows east, north, up (body frame) at each point.")
      .def("tile",
           [](const Body& b, int face, int level, std::uint32_t x, std::uint32_t y) {
             const TileKey key = TileKey::make(face, level, x, y);
             std::shared_ptr<const HermiteTile> t;
             {
               py::gil_scoped_release nogil;
               t = b.tile(key);
             }
             const py::ssize_t s = t->stride();
             py::array_t<float> texels({s, s, py::ssize_t(4)});
             std::memcpy(texels.mutable_data(), t->texels.data(), t->texels.size() * sizeof(t->texels[0]));
             py::dict d;
             d["texels"] = texels;
             d["key"] = key.toString();
             d["N"] = t->N;
             d["padding"] = t->pad;
             d["height_ref"] = t->heightRef;
             d["min_height"] = t->minHeight;
             d["max_height"] = t->maxHeight;
             d["max_slope"] = t->maxSlopeRad;
             return d;
           },
           py::arg("face"), py::arg("level"), py::arg("x"), py::arg("y"),
           "The Hermite tile (face, level, x, y): texels (N + 2p, N + 2p, 4) float32 of (H, S, T, X) "
           "with rows along t, H relative to height_ref (metres), and its metadata.");

#ifdef REGOLITH_PY_ENGINE
  py::class_<PyRenderer>(m, "Renderer",
                         "The Vulkan raymarcher (lavapipe without a GPU) kept across frames: render(camera) "
                         "gives what regolith.render gives, without setting the device up again.")
      .def(py::init<py::object, std::pair<int, int>, const std::string&, const std::string&,
                    const std::vector<std::string>&, int, double, const py::object&>(),
           py::arg("body"), py::arg("size") = std::pair<int, int>(640, 360), py::arg("method") = "hermite",
           py::arg("look") = "full", py::arg("outputs") = std::vector<std::string>{"rgb"},
           py::arg("max_tiles") = 1536, py::arg("fov_y_deg") = 60.0, py::arg("level") = py::none())
      .def("render", &PyRenderer::render, py::arg("camera") = py::none(),
           "One frame. camera: (lat, lon, alt[, heading, pitch]) in degrees and metres (default: the "
           "world's). Returns the outputs asked for: rgb (H, W, 3) uint8; depth (H, W) metres along the "
           "ray (NaN: sky); normal (H, W, 3); latlon (H, W, 2) geodetic degrees of the hit; and camera "
           "(position, forward, up, fov_y_deg, geodetic, K, R_body_from_camera) and device.")
      .def_property("sun", &PyRenderer::sun, &PyRenderer::setSun,
                    "the body-frame unit direction towards the sun (the world's by default); set any non-zero (x, y, z)")
      .def_property_readonly("device", &PyRenderer::device)
      .def_property_readonly("size", &PyRenderer::size);
  m.def(
      "render",
      [](py::object body, const py::object& camera, std::pair<int, int> size, const std::string& method,
         const std::string& look, const std::vector<std::string>& outputs, int maxTiles, double fov,
         const py::object& level) {
        // A World is made into its Body here (a Body is kept by the caller to reuse its tile cache).
        if (py::isinstance<World>(body)) body = py::cast(std::make_unique<Body>(body.cast<const World&>().desc));
        PyRenderer r(std::move(body), size, method, look, outputs, maxTiles, fov, level);
        return r.render(camera);
      },
      py::arg("body"), py::arg("camera") = py::none(), py::arg("size") = std::pair<int, int>(640, 360),
      py::arg("method") = "hermite", py::arg("look") = "full", py::arg("outputs") = std::vector<std::string>{"rgb"},
      py::arg("max_tiles") = 1536, py::arg("fov_y_deg") = 60.0, py::arg("level") = py::none(),
      "One image from the Vulkan raymarcher, as `worldgen render` makes it: Renderer(body, ...).render(camera). "
      "body: a Body, or a World (rendered through a new Body).");
#endif
  m.def(
      "write_image",
      [](const std::string& path, const py::array& image, const std::vector<std::string>& channels) {
        writeArrayImage(path, image, channels);
      },
      py::arg("path"), py::arg("image"), py::arg("channels") = std::vector<std::string>{},
      "Writes (H, W) or (H, W, C) as an image (the format from the extension: PNG, EXR, TIFF, ...): uint8 and "
      "uint16 as they are, floats as float32 (EXR keeps NaN). channels: names (EXR), default R, G, B, A or Y. "
      "Written under a temporary name, read back whole, then renamed.");
  m.def("read_image", &readArrayImage, py::arg("path"),
        "An image as (H, W, C): uint8 or uint16 as stored, anything else as float32; and its channel names.");
}
