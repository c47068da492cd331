#include "fly_app.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <numbers>
#include <optional>
#include <unordered_set>

#define GLFW_INCLUDE_VULKAN
#include <GLFW/glfw3.h>
#include <glm/geometric.hpp>
#include <imgui.h>
#include <imgui_impl_glfw.h>
#include <imgui_impl_vulkan.h>

#include "camera_path.hpp"
#include "fly_camera.hpp"
#include "regolith/engine/presenter.hpp"
#include "regolith/tools/images.hpp"
#include "regolith/tools/progress.hpp"
#include "regolith/engine/context.hpp"
#include "regolith/engine/renderer.hpp"
#include "regolith/terrain/body.hpp"
#include "regolith/terrain/error.hpp"
#include "regolith/terrain/streaming.hpp"
#include "regolith/terrain/tile_store.hpp"
#include "regolith/terrain/tile_key.hpp"

namespace regolith::fly {

using engine::Camera;
using engine::RenderMethod;
using Clock = std::chrono::steady_clock;

namespace {

const char* presentModeName(VkPresentModeKHR m) {
  switch (m) {
    case VK_PRESENT_MODE_FIFO_KHR: return "fifo";
    case VK_PRESENT_MODE_MAILBOX_KHR: return "mailbox";
    case VK_PRESENT_MODE_IMMEDIATE_KHR: return "immediate";
    case VK_PRESENT_MODE_FIFO_RELAXED_KHR: return "fifo-relaxed";
    default: return "other";
  }
}

constexpr RenderMethod kMethods[] = {RenderMethod::Nearest,     RenderMethod::Bilinear,
                                     RenderMethod::Bicubic,     RenderMethod::FastBicubic,
                                     RenderMethod::Hermite,     RenderMethod::Reference};
// Internal-resolution steps of the dynamic resolution (fraction of the window's width/height).
constexpr double kScales[] = {1.0, 0.85, 0.7, 0.6, 0.5, 0.42, 0.35, 0.3, 0.25};
constexpr int kScaleCount = int(sizeof kScales / sizeof kScales[0]);
constexpr double kClearanceMeters = 1.0;  // the camera never gets closer to the ground

double msBetween(Clock::time_point a, Clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

std::string stem(const std::string& file) { return std::filesystem::path(file).stem().string(); }

class FlyApp {
 public:
  explicit FlyApp(const FlyOptions& o) : opt_(o) {}
  ~FlyApp();
  int run();

 private:
  // Set-up and world handling.
  void initWindowAndGpu();
  void initImGui();
  bool openWorldNamed(const std::string& arg, bool firstLoad);
  // The tile choice: the one place that decides which tiles are resident (docs/flythrough.md).
  void updateTiles(bool force);
  engine::Renderer* activeRenderer(int w, int h);
  int collisionLevel(const glm::dvec3& dir) const;
  double groundRadius(const glm::dvec3& dir) const;
  double heightAboveGround(const glm::dvec3& p) const;
  void keepAboveGround(Camera& c) const;
  // Per frame.
  void handleInput(double dt);
  void flyStep(double dt);
  void orbitStep(double dt, double dx, double dy);
  void updateDynres(double gpuMs, Clock::time_point now);
  void drawHud(double frameMs);
  void drawOverlay();
  void rebuildOverlay();
  void saveScreenshot(const std::string& path);
  void toggleRecording();
  void setTitle(double frameMs);

  FlyOptions opt_;
  bool unattended_ = false;
  GLFWwindow* window_ = nullptr;
  std::unique_ptr<engine::Context> ctx_;
  VkSurfaceKHR surface_ = VK_NULL_HANDLE;
  std::unique_ptr<engine::Presenter> presenter_;  // with an overlay: the Dear ImGui HUD
  VkDescriptorPool imguiPool_ = VK_NULL_HANDLE;
  bool imguiReady_ = false;

  // World.
  std::unique_ptr<terrain::Body> body_;
  std::string worldArg_, worldName_, worldError_;
  std::vector<std::string> worldList_;
  int pickedWorld_ = 0;
  double loadMs_ = 0;

  // Renderers: one per (method, size), created on first use (or all methods at load with
  // --warm-all); each keeps its own copy of the resident tiles.
  struct Slot {
    RenderMethod method;
    int w, h;
    std::unique_ptr<engine::Renderer> r;
    std::uint64_t tileGen = 0;
    std::uint64_t lastUse = 0;
    double createMs = 0;
  };
  std::vector<Slot> slots_;
  RenderMethod method_ = RenderMethod::Hermite;
  // Time of day: the sun's azimuth and elevation where the camera is (HUD sliders), applied to
  // every renderer; the world's own sun until they are moved.
  float sunAzimuth_ = 0, sunElevation_ = 45;
  bool sunOverride_ = false;
  glm::dvec3 sunDir_{1, 0, 0};
  void applySun();
  std::uint64_t frameNo_ = 0;

  // Tiles: the streaming quadtree (one streamer per world, shared by the renderers), or a
  // uniform level with --level.
  std::unique_ptr<terrain::TileStreamer> streamer_;
  std::optional<terrain::ResidentSurface> drawn_;  // what the last frame drew (collision)
  std::size_t pending_ = 0;
  std::vector<terrain::TileKey> tiles_;
  std::unordered_set<std::uint64_t> tileSet_;
  std::uint64_t tileGen_ = 0;
  int levelMin_ = 0, levelMax_ = 0, reselections_ = 0;
  double selectMs_ = 0, uploadMs_ = 0;

  // Camera and controls.
  Camera cam_;
  double speedFactor_ = 0.5;  // metres per second per metre of height above ground
  double speed_ = 0;
  bool orbit_ = false;
  double orbitLat_ = 0, orbitLon_ = 0, orbitAlt_ = 0;
  bool follow_ = false;
  double followHeight_ = 100;
  bool captured_ = false, rightHeld_ = false;
  double lastX_ = 0, lastY_ = 0;
  double scroll_ = 0;
  std::vector<int> keys_;
  bool showHud_ = true, overlay_ = false;
  std::uint64_t overlayGen_ = ~std::uint64_t{0};
  struct OverlayTile {
    int level;
    std::vector<glm::dvec3> ring;  // closed loop on the surface
  };
  std::vector<OverlayTile> overlayTiles_;
  double gotoLat_ = 0, gotoLon_ = 0, gotoAlt_ = 1000;

  // Dynamic resolution.
  bool dynres_ = true;
  int scaleStep_ = 0;
  double emaGpuMs_ = -1, lastGpuMs_ = 0, renderWallMs_ = 0;
  int accumulated_ = 1;  // frames in the shown image's temporal mean
  bool timestampsSuspect_ = false;
  Clock::time_point lastSample_ = Clock::now();
  Clock::time_point lastScaleChange_ = Clock::now();
  std::vector<std::string> dynresLog_;

  // Paths and screenshots.
  std::optional<CameraPath> replay_;
  double replayT_ = 0;
  bool recording_ = false;
  CameraPath recorded_;
  Clock::time_point recordStart_;
  std::string pendingShot_;
  int shotCount_ = 0;
  engine::RenderImage lastImage_;
  bool lastBgra_ = false;
  std::string statusLine_;
  double titleTimer_ = 0;
};

FlyApp::~FlyApp() {
  if (ctx_) vkDeviceWaitIdle(ctx_->device());
  if (imguiReady_) {
    ImGui_ImplVulkan_Shutdown();
    ImGui_ImplGlfw_Shutdown();
    ImGui::DestroyContext();
  }
  slots_.clear();
  drawn_.reset();
  streamer_.reset();
  body_.reset();
  presenter_.reset();
  if (imguiPool_) vkDestroyDescriptorPool(ctx_->device(), imguiPool_, nullptr);
  if (surface_) vkDestroySurfaceKHR(ctx_->instance(), surface_, nullptr);
  ctx_.reset();
  if (window_) glfwDestroyWindow(window_);
  glfwTerminate();
}

void FlyApp::initWindowAndGpu() {
  glfwWindowHint(GLFW_CLIENT_API, GLFW_NO_API);
  glfwWindowHint(GLFW_RESIZABLE, unattended_ ? GLFW_FALSE : GLFW_TRUE);
  window_ = glfwCreateWindow(opt_.width, opt_.height, "Regolith flythrough", nullptr, nullptr);
  if (!window_) throw Error("glfwCreateWindow failed");
  glfwSetWindowUserPointer(window_, this);
  // Our callbacks first: the ImGui backend chains to them.
  glfwSetKeyCallback(window_, [](GLFWwindow* w, int key, int, int action, int) {
    if (action == GLFW_PRESS) static_cast<FlyApp*>(glfwGetWindowUserPointer(w))->keys_.push_back(key);
  });
  glfwSetScrollCallback(window_, [](GLFWwindow* w, double, double dy) {
    static_cast<FlyApp*>(glfwGetWindowUserPointer(w))->scroll_ += dy;
  });
  std::uint32_t n = 0;
  const char** ext = glfwGetRequiredInstanceExtensions(&n);
  if (!ext) throw Error("GLFW found no Vulkan surface support (glfwGetRequiredInstanceExtensions)");
  engine::ContextOptions co;
  for (std::uint32_t i = 0; i < n; ++i) co.instanceExtensions.emplace_back(ext[i]);
  co.deviceExtensions = {VK_KHR_SWAPCHAIN_EXTENSION_NAME};
  ctx_ = std::make_unique<engine::Context>(co);
  engine::check(glfwCreateWindowSurface(ctx_->instance(), window_, nullptr, &surface_),
                "glfwCreateWindowSurface");
  int fw = 0, fh = 0;
  glfwGetFramebufferSize(window_, &fw, &fh);
  presenter_ = std::make_unique<engine::Presenter>(*ctx_, surface_, std::uint32_t(fw), std::uint32_t(fh),
                                                   engine::PresenterOptions{opt_.presentMode, true});
  std::printf("flythrough: %s, window %ux%u, present mode %s (asked %s)\n",
              ctx_->deviceName().c_str(), presenter_->width(), presenter_->height(),
              presentModeName(presenter_->presentMode()), presentModeName(opt_.presentMode));
}

void FlyApp::initImGui() {
  IMGUI_CHECKVERSION();
  ImGui::CreateContext();
  ImGui::GetIO().IniFilename = nullptr;  // no imgui.ini next to the user's files
  ImGui::StyleColorsDark();
  ImGui_ImplGlfw_InitForVulkan(window_, true);
  const VkDescriptorPoolSize sizes[] = {{VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, 16}};
  VkDescriptorPoolCreateInfo pi{VK_STRUCTURE_TYPE_DESCRIPTOR_POOL_CREATE_INFO};
  pi.flags = VK_DESCRIPTOR_POOL_CREATE_FREE_DESCRIPTOR_SET_BIT;
  pi.maxSets = 16;
  pi.poolSizeCount = 1;
  pi.pPoolSizes = sizes;
  engine::check(vkCreateDescriptorPool(ctx_->device(), &pi, nullptr, &imguiPool_),
                "vkCreateDescriptorPool");
  ImGui_ImplVulkan_InitInfo ii{};
  ii.Instance = ctx_->instance();
  ii.PhysicalDevice = ctx_->physicalDevice();
  ii.Device = ctx_->device();
  ii.QueueFamily = ctx_->queueFamily();
  ii.Queue = ctx_->queue();
  ii.DescriptorPool = imguiPool_;
  ii.MinImageCount = presenter_->minImageCount();
  ii.ImageCount = presenter_->imageCount();
  ii.MSAASamples = VK_SAMPLE_COUNT_1_BIT;
  ii.CheckVkResultFn = [](VkResult r) {
    if (r != VK_SUCCESS) std::fprintf(stderr, "imgui vulkan: %s\n", engine::resultName(r));
  };
  ImGui_ImplVulkan_Init(&ii, presenter_->renderPass());
  ctx_->submitAndWait([](VkCommandBuffer cb) { ImGui_ImplVulkan_CreateFontsTexture(cb); });
  ImGui_ImplVulkan_DestroyFontUploadObjects();
  imguiReady_ = true;
}

bool FlyApp::openWorldNamed(const std::string& arg, bool firstLoad) {
  const auto t0 = Clock::now();
  std::unique_ptr<terrain::Body> body;
  try {
    body = std::make_unique<terrain::Body>(openWorld(arg));
    // Tiles from a baked store (the same world: another is refused, naming both hashes).
    if (!opt_.store.empty())
      body->attachStore(std::make_shared<const terrain::TileStore>(opt_.store, terrain::StoreMode::ReadOnly));
  } catch (const std::exception& e) {
    worldError_ = e.what();
    std::fprintf(stderr, "flythrough: error: %s\n", e.what());
    return false;
  }
  if (ctx_) vkDeviceWaitIdle(ctx_->device());
  slots_.clear();  // renderers refer to the old body (and its streamer)
  drawn_.reset();
  streamer_.reset();
  overlayTiles_.clear();
  body_ = std::move(body);
  sunOverride_ = false;
  {
    // The world's sun as azimuth and elevation at the start camera (the sliders' start).
    const auto& c0 = body_->desc().camera;
    const glm::dmat3 enu = body_->enuFrame(c0.latDeg, c0.lonDeg);
    const glm::dvec3 s = body_->desc().sunDirection;
    const double rad = 180.0 / std::acos(-1.0);
    sunElevation_ = float(std::asin(std::clamp(glm::dot(s, enu[2]), -1.0, 1.0)) * rad);
    sunAzimuth_ = float(std::fmod(std::atan2(glm::dot(s, enu[0]), glm::dot(s, enu[1])) * rad + 360.0, 360.0));
  }
  if (opt_.level < 0) {
    terrain::StreamSettings ss;
    ss.lod.maxTiles = std::size_t(opt_.maxTiles);
    const auto& tb = body_->desc().tiles;
    const std::size_t tileBytes = std::size_t(tb.N + 2 * tb.pad) * std::size_t(tb.N + 2 * tb.pad) * 16;
    ss.cpuBudgetBytes = std::max(ss.cpuBudgetBytes, tileBytes * (ss.lod.maxTiles + 64));
    // Unattended runs wait for their tiles, so a path gives the same frames every time (and
    // the same image as `worldgen render`); interactive frames never wait.
    ss.wait = unattended_;
    streamer_ = std::make_unique<terrain::TileStreamer>(*body_, ss);
  }
  worldArg_ = arg;
  worldName_ = body_->desc().name;
  worldError_.clear();
  loadMs_ = msBetween(t0, Clock::now());
  const auto& c = body_->desc().camera;
  if (firstLoad && opt_.camera) {
    const auto& v = *opt_.camera;
    cam_ = engine::cameraFromGeodetic(*body_, v[0], v[1], v[2],
                                      std::isnan(v[3]) ? c.headingDeg : v[3],
                                      std::isnan(v[4]) ? c.pitchDeg : v[4]);
  } else {
    cam_ = engine::cameraFromGeodetic(*body_, c.latDeg, c.lonDeg, c.altitudeMeters, c.headingDeg,
                                      c.pitchDeg);
  }
  const GeoPose g = geoPose(*body_, cam_);
  gotoLat_ = g.latDeg;
  gotoLon_ = g.lonDeg;
  gotoAlt_ = g.altMeters;
  orbit_ = follow_ = false;
  tiles_.clear();
  updateTiles(true);
  if (!unattended_) keepAboveGround(cam_);
  if (opt_.warmAll && presenter_) {
    const auto t1 = Clock::now();
    const RenderMethod keep = method_;
    for (RenderMethod m : kMethods) {
      method_ = m;
      activeRenderer(int(presenter_->width()), int(presenter_->height()));
    }
    method_ = keep;
    std::printf("flythrough: warmed %zu renderers in %.0f ms\n", slots_.size(),
                msBetween(t1, Clock::now()));
  }
  std::printf("flythrough: world %s (%s) loaded in %.0f ms\n", worldName_.c_str(),
              body_->desc().file.c_str(), loadMs_);
  return true;
}

// ---- tiles -------------------------------------------------------------------------------

void FlyApp::updateTiles(bool force) {
  // Streaming: each render() selects, requests and integrates (engine::Renderer::setStreamer);
  // here only the HUD's and the overlay's view of what the last frame selected. Without a
  // streamer (--level) the uniform set, chosen once (again when forced).
  if (!body_) return;
  if (!streamer_ && !force && !tiles_.empty()) return;
  std::vector<terrain::TileKey> next =
      streamer_ ? streamer_->selection().tiles : engine::uniformTiles(opt_.level);
  if (next.empty() || (!force && next == tiles_)) return;
  tiles_ = std::move(next);
  tileSet_.clear();
  levelMin_ = 99;
  levelMax_ = 0;
  for (const auto& k : tiles_) {
    tileSet_.insert(k.pack());
    levelMin_ = std::min(levelMin_, k.level);
    levelMax_ = std::max(levelMax_, k.level);
  }
  ++tileGen_;
  ++reselections_;
}

engine::Renderer* FlyApp::activeRenderer(int w, int h) {
  if (!body_) return nullptr;
  Slot* slot = nullptr;
  for (auto& s : slots_)
    if (s.method == method_ && s.w == w && s.h == h) slot = &s;
  if (!slot) {
    // Keep at most 4 renderers: drop the least recently used.
    if (slots_.size() >= 4) {  // each holds an atlas pool of --max-tiles layers
      auto lru = std::min_element(slots_.begin(), slots_.end(),
                                  [](const Slot& a, const Slot& b) { return a.lastUse < b.lastUse; });
      vkDeviceWaitIdle(ctx_->device());
      slots_.erase(lru);
    }
    const auto t0 = Clock::now();
    engine::RenderSettings s;
    s.width = w;
    s.height = h;
    s.method = method_;
    s.bgra = presenter_ ? presenter_->swizzleBgra() : false;
    s.accumulate = opt_.accumulate;
    slots_.push_back({method_, w, h, std::make_unique<engine::Renderer>(*ctx_, *body_, s), 0, 0, 0});
    slot = &slots_.back();
    if (sunOverride_) slot->r->setSun(sunDir_);
    slot->createMs = msBetween(t0, Clock::now());
    std::printf("flythrough: renderer %s %dx%d created in %.0f ms\n", engine::toString(method_), w,
                h, slot->createMs);
  }
  if (streamer_) {
    if (slot->tileGen == 0) {
      engine::GpuStreamSettings g;
      g.atlasLayers = std::uint32_t(opt_.maxTiles);
      g.uploadsPerFrame = unattended_ ? opt_.maxTiles : 48;
      g.fadeFrames = unattended_ ? 0 : 8;
      slot->r->setStreamer(*streamer_, g);
      slot->tileGen = 1;
    }
  } else if (slot->tileGen != tileGen_) {
    const auto t0 = Clock::now();
    slot->r->setTiles(tiles_);
    slot->tileGen = tileGen_;
    uploadMs_ = msBetween(t0, Clock::now());
  }
  slot->lastUse = frameNo_;
  return slot->r.get();
}

int FlyApp::collisionLevel(const glm::dvec3& dir) const {
  // The finest resident tile over this direction: collision uses the tiles that are drawn.
  const auto proj = body_->desc().tiles.projection;
  for (int L = levelMax_; L >= levelMin_; --L)
    if (tileSet_.count(terrain::tileContaining(proj, dir, L).pack())) return L;
  return std::max(levelMin_, 0);
}

double FlyApp::groundRadius(const glm::dvec3& dir) const {
  // The surface the last frame drew (the level blend over its tiles), seen from the camera.
  if (drawn_ && drawn_->size() > 0) {
    const double R = body_->referenceRadius();
    return R + drawn_->sample(dir, glm::length(cam_.position - R * dir)).height;
  }
  return body_->surfaceAt(dir, terrain::Source::tiles(collisionLevel(dir))).radiusMeters;
}

double FlyApp::heightAboveGround(const glm::dvec3& p) const {
  if (!body_ || tiles_.empty()) return glm::length(p) - (body_ ? body_->referenceRadius() : 0.0);
  const double r = glm::length(p);
  return r - groundRadius(p / r);
}

void FlyApp::keepAboveGround(Camera& c) const {
  if (!body_ || tiles_.empty()) return;
  const double r = glm::length(c.position);
  const glm::dvec3 dir = c.position / r;
  const double ground = groundRadius(dir);
  if (r < ground + kClearanceMeters) c.position = dir * (ground + kClearanceMeters);
}

// ---- input -------------------------------------------------------------------------------

void FlyApp::toggleRecording() {
  if (!recording_) {
    recording_ = true;
    recorded_.keys.clear();
    recordStart_ = Clock::now();
    statusLine_ = "recording camera path";
    return;
  }
  recording_ = false;
  std::string file = opt_.record;
  if (file.empty()) {
    for (int i = 1;; ++i) {
      file = opt_.screenshotDir + "/flythrough-path-" + std::to_string(i) + ".txt";
      if (!std::filesystem::exists(file)) break;
    }
  }
  try {
    savePath(file, recorded_, worldName_);
    statusLine_ = "wrote " + file + " (" + std::to_string(recorded_.keys.size()) + " keys)";
  } catch (const std::exception& e) {
    statusLine_ = e.what();
  }
  std::printf("flythrough: %s\n", statusLine_.c_str());
}

void FlyApp::handleInput(double dt) {
  const ImGuiIO& io = ImGui::GetIO();
  for (int key : keys_) {
    if (io.WantCaptureKeyboard) break;
    if (key >= GLFW_KEY_1 && key <= GLFW_KEY_6) method_ = kMethods[key - GLFW_KEY_1];
    switch (key) {
      case GLFW_KEY_F12: pendingShot_ = "auto"; break;
      case GLFW_KEY_H: showHud_ = !showHud_; break;
      case GLFW_KEY_T: overlay_ = !overlay_; break;
      case GLFW_KEY_O:
        if (body_) {
          orbit_ = !orbit_;
          const GeoPose g = geoPose(*body_, cam_);
          orbitLat_ = g.latDeg;
          orbitLon_ = g.lonDeg;
          orbitAlt_ = g.altMeters;
        }
        break;
      case GLFW_KEY_F:
        follow_ = !follow_;
        if (follow_ && body_) followHeight_ = std::max(heightAboveGround(cam_.position), kClearanceMeters);
        break;
      case GLFW_KEY_R: toggleRecording(); break;
      case GLFW_KEY_C:
        captured_ = !captured_;
        break;
      case GLFW_KEY_ESCAPE: captured_ = false; break;
      case GLFW_KEY_Q:
        if (glfwGetKey(window_, GLFW_KEY_LEFT_CONTROL) == GLFW_PRESS)
          glfwSetWindowShouldClose(window_, GLFW_TRUE);
        break;
      default: break;
    }
  }
  keys_.clear();
  // Mouse look: hold the right button, or toggle a captured cursor with C.
  const bool right = glfwGetMouseButton(window_, GLFW_MOUSE_BUTTON_RIGHT) == GLFW_PRESS;
  if (right && !rightHeld_ && io.WantCaptureMouse) {
    // A right press over the HUD does not start looking.
  } else {
    rightHeld_ = right;
  }
  const bool looking = captured_ || rightHeld_;
  glfwSetInputMode(window_, GLFW_CURSOR, looking ? GLFW_CURSOR_DISABLED : GLFW_CURSOR_NORMAL);
  double x = 0, y = 0;
  glfwGetCursorPos(window_, &x, &y);
  double dx = looking ? x - lastX_ : 0, dy = looking ? y - lastY_ : 0;
  lastX_ = x;
  lastY_ = y;
  if (std::abs(dx) > 400 || std::abs(dy) > 400) dx = dy = 0;  // cursor warp when capture starts
  if (!body_) return;
  if (!io.WantCaptureMouse && scroll_ != 0) {
    if (orbit_) orbitAlt_ *= std::pow(0.85, scroll_);
    else speedFactor_ = std::clamp(speedFactor_ * std::pow(1.25, scroll_), 0.01, 20.0);
  }
  scroll_ = 0;
  if (orbit_) {
    orbitStep(dt, dx, dy);
    return;
  }
  const double perPixel = cam_.fovYDeg * std::numbers::pi / 180.0 / double(presenter_->height());
  if (dx != 0 || dy != 0) yawPitch(cam_, -dx * perPixel, -dy * perPixel);
  if (!io.WantCaptureKeyboard) flyStep(dt);
}

void FlyApp::flyStep(double dt) {
  auto down = [&](int k) { return glfwGetKey(window_, k) == GLFW_PRESS ? 1.0 : 0.0; };
  const glm::dvec3 up = radialUp(cam_.position);
  const glm::dvec3 right = glm::normalize(glm::cross(cam_.forward, cam_.up));
  glm::dvec3 move = cam_.forward * (down(GLFW_KEY_W) - down(GLFW_KEY_S)) +
                    right * (down(GLFW_KEY_D) - down(GLFW_KEY_A));
  const double vertical = down(GLFW_KEY_E) - down(GLFW_KEY_Q);
  const double h = std::max(heightAboveGround(cam_.position), 2.0);
  double v = speedFactor_ * h;
  if (down(GLFW_KEY_LEFT_SHIFT) > 0) v *= 5.0;
  if (down(GLFW_KEY_LEFT_CONTROL) > 0) v *= 0.2;
  const glm::dvec3 before = cam_.position;
  if (follow_) {
    // Terrain follow: horizontal moves keep the set height above the ground; Q/E change it.
    move -= up * glm::dot(move, up);
    followHeight_ = std::max(kClearanceMeters, followHeight_ * std::exp(vertical * dt));
  } else {
    move += up * vertical;
  }
  if (glm::length(move) > 0) cam_.position += glm::normalize(move) * v * dt;
  if (follow_) {
    const double r = glm::length(cam_.position);
    const glm::dvec3 dir = cam_.position / r;
    cam_.position = dir * (groundRadius(dir) + followHeight_);
  }
  keepAboveGround(cam_);
  levelCamera(cam_);
  speed_ = dt > 0 ? glm::length(cam_.position - before) / dt : 0;
}

void FlyApp::orbitStep(double dt, double dx, double dy) {
  auto down = [&](int k) { return glfwGetKey(window_, k) == GLFW_PRESS ? 1.0 : 0.0; };
  const ImGuiIO& io = ImGui::GetIO();
  const double R = body_->referenceRadius();
  const double k = std::clamp(orbitAlt_ / R, 1e-5, 1.0);  // degrees per pixel scale with altitude
  orbitLon_ -= dx * 0.2 * k;
  orbitLat_ += dy * 0.2 * k;
  if (!io.WantCaptureKeyboard) {
    const double rate = 40.0 * k;  // degrees per second
    orbitLat_ += (down(GLFW_KEY_W) - down(GLFW_KEY_S)) * rate * dt;
    orbitLon_ += (down(GLFW_KEY_D) - down(GLFW_KEY_A)) * rate * dt;
    orbitAlt_ *= std::exp((down(GLFW_KEY_E) - down(GLFW_KEY_Q)) * dt);
  }
  orbitLat_ = std::clamp(orbitLat_, -89.9, 89.9);
  orbitLon_ = std::remainder(orbitLon_, 360.0);
  const glm::dvec3 before = cam_.position;
  cam_ = engine::cameraFromGeodetic(*body_, orbitLat_, orbitLon_, orbitAlt_, 0.0, -90.0,
                                    cam_.fovYDeg);
  keepAboveGround(cam_);
  double lat, lon, alt;
  body_->altitudeOf(cam_.position, lat, lon, alt);
  orbitAlt_ = alt;
  speed_ = dt > 0 ? glm::length(cam_.position - before) / dt : 0;
}

// ---- dynamic resolution ------------------------------------------------------------------

void FlyApp::updateDynres(double gpuMs, Clock::time_point now) {
  emaGpuMs_ = emaGpuMs_ < 0 ? gpuMs : 0.7 * emaGpuMs_ + 0.3 * gpuMs;
  if (!dynres_) return;
  const double since = msBetween(lastScaleChange_, now);
  const double cur = kScales[scaleStep_];
  const double target = opt_.targetMs;
  int next = scaleStep_;
  // GPU time scales with the pixel count. Down: as soon as the smoothed time is 5 % over the
  // target, to the largest step predicted under 90 % of it. Up: one step at a time, only when
  // that step is predicted under 75 % of the target (the band between is the hysteresis).
  if (emaGpuMs_ > 1.05 * target && since > 500) {
    next = kScaleCount - 1;
    for (int j = scaleStep_ + 1; j < kScaleCount; ++j) {
      const double s = kScales[j] / cur;
      if (emaGpuMs_ * s * s <= 0.9 * target) {
        next = j;
        break;
      }
    }
  } else if (scaleStep_ > 0 && since > 1000) {
    const double s = kScales[scaleStep_ - 1] / cur;
    if (emaGpuMs_ * s * s <= 0.75 * target) next = scaleStep_ - 1;
  }
  if (next != scaleStep_) {
    const double s = kScales[next] / cur;
    char buf[200];
    std::snprintf(buf, sizeof buf, "dynres: scale %.2f -> %.2f (GPU %.1f ms smoothed, target %.1f ms)",
                  cur, kScales[next], emaGpuMs_, target);
    dynresLog_.push_back(buf);
    std::printf("flythrough: %s\n", buf);
    emaGpuMs_ *= s * s;
    scaleStep_ = next;
    lastScaleChange_ = now;
  }
}

// ---- HUD ---------------------------------------------------------------------------------

void FlyApp::rebuildOverlay() {
  overlayTiles_.clear();
  if (!body_) return;
  const auto proj = body_->desc().tiles.projection;
  constexpr int kPerEdge = 6;
  for (const auto& k : tiles_) {
    OverlayTile t{k.level, {}};
    for (int e = 0; e < 4; ++e)
      for (int i = 0; i < kPerEdge; ++i) {
        const double u = double(i) / kPerEdge;
        const glm::dvec2 st = e == 0 ? glm::dvec2(u, 0) : e == 1 ? glm::dvec2(1, u)
                            : e == 2 ? glm::dvec2(1 - u, 1) : glm::dvec2(0, 1 - u);
        const glm::dvec3 dir =
            glm::normalize(terrain::directionFromFace(proj, k.face, k.projectionCoord(st)));
        const double r = body_->surfaceAt(dir, terrain::Source::tiles(k.level)).radiusMeters;
        t.ring.push_back(dir * r);
      }
    overlayTiles_.push_back(std::move(t));
  }
  overlayGen_ = tileGen_;
}

void FlyApp::drawOverlay() {
  if (!overlay_ || !body_) return;
  if (overlayGen_ != tileGen_) rebuildOverlay();
  const ImVec2 size = ImGui::GetIO().DisplaySize;
  const double tanY = std::tan(0.5 * cam_.fovYDeg * std::numbers::pi / 180.0);
  const double aspect = double(size.x) / double(size.y);
  const glm::dvec3 right = glm::normalize(glm::cross(cam_.forward, cam_.up));
  auto project = [&](const glm::dvec3& p, ImVec2& out) {
    const glm::dvec3 v = p - cam_.position;
    // Behind the horizon (the surface point faces away from the camera) or behind the camera.
    if (glm::dot(cam_.position - p, radialUp(p)) < 0) return false;
    const double z = glm::dot(v, cam_.forward);
    if (z <= 0) return false;
    const double x = glm::dot(v, right) / (z * tanY * aspect), y = glm::dot(v, cam_.up) / (z * tanY);
    if (std::abs(x) > 4 || std::abs(y) > 4) return false;
    out = ImVec2(float((x + 1) * 0.5 * size.x), float((1 - y) * 0.5 * size.y));
    return true;
  };
  static const ImU32 palette[] = {IM_COL32(255, 80, 80, 220),  IM_COL32(255, 180, 60, 220),
                                  IM_COL32(240, 240, 60, 220), IM_COL32(80, 230, 80, 220),
                                  IM_COL32(60, 220, 230, 220), IM_COL32(90, 130, 255, 220),
                                  IM_COL32(200, 90, 255, 220), IM_COL32(255, 255, 255, 220)};
  ImDrawList* dl = ImGui::GetBackgroundDrawList();
  for (const auto& t : overlayTiles_) {
    const ImU32 col = palette[t.level % 8];
    const std::size_t n = t.ring.size();
    for (std::size_t i = 0; i < n; ++i) {
      ImVec2 a, b;
      if (project(t.ring[i], a) && project(t.ring[(i + 1) % n], b)) dl->AddLine(a, b, col, 1.5f);
    }
  }
}

void FlyApp::drawHud(double frameMs) {
  drawOverlay();
  if (!worldError_.empty() || !body_) {
    const ImVec2 ds = ImGui::GetIO().DisplaySize;
    ImGui::SetNextWindowPos(ImVec2(ds.x * 0.5f, ds.y * 0.5f), ImGuiCond_Appearing, ImVec2(0.5f, 0.5f));
    ImGui::SetNextWindowSize(ImVec2(std::min(640.0f, ds.x - 20), 0), ImGuiCond_Appearing);
    ImGui::SetNextWindowFocus();
    ImGui::Begin("World error", nullptr, ImGuiWindowFlags_NoCollapse);
    ImGui::TextColored(ImVec4(1, 0.45f, 0.4f, 1), "The world could not be loaded:");
    ImGui::PushTextWrapPos(0);
    ImGui::TextUnformatted(worldError_.empty() ? "no world loaded" : worldError_.c_str());
    ImGui::PopTextWrapPos();
    ImGui::Separator();
    ImGui::TextUnformatted("Pick a world to open instead:");
    for (std::size_t i = 0; i < worldList_.size(); ++i)
      if (ImGui::Button(stem(worldList_[i]).c_str())) {
        if (openWorldNamed(worldList_[i], false)) pickedWorld_ = int(i);
      } else if (i + 1 < worldList_.size()) {
        ImGui::SameLine();
      }
    if (body_ && ImGui::Button("Dismiss")) worldError_.clear();
    ImGui::End();
  }
  if (!showHud_ || !body_) return;
  ImGui::SetNextWindowPos(ImVec2(10, 10), ImGuiCond_FirstUseEver);
  ImGui::SetNextWindowBgAlpha(0.75f);
  ImGui::Begin("Regolith", nullptr, ImGuiWindowFlags_AlwaysAutoResize);
  // World picker.
  const std::string current = pickedWorld_ >= 0 && pickedWorld_ < int(worldList_.size())
                                  ? stem(worldList_[std::size_t(pickedWorld_)]) : worldName_;
  if (ImGui::BeginCombo("world", current.c_str())) {
    for (std::size_t i = 0; i < worldList_.size(); ++i)
      if (ImGui::Selectable(stem(worldList_[i]).c_str(), int(i) == pickedWorld_)) {
        if (openWorldNamed(worldList_[i], false)) pickedWorld_ = int(i);
      }
    ImGui::EndCombo();
  }
  if (body_) {
    const GeoPose g = geoPose(*body_, cam_);
    const double hg = heightAboveGround(cam_.position);
    ImGui::Text("%s: %s", worldName_.c_str(), body_->desc().file.c_str());
    ImGui::Text("lat %.5f  lon %.5f", g.latDeg, g.lonDeg);
    ImGui::Text("altitude %.1f m (geodetic), %.1f m above ground (tiles L%d)", g.altMeters, hg,
                collisionLevel(radialUp(cam_.position)));
    ImGui::Text("heading %.1f  pitch %.1f", g.headingDeg, g.pitchDeg);
    ImGui::Text("speed %.1f m/s  (factor %.3f /s, scroll to change)", speed_, speedFactor_);
  }
  ImGui::Separator();
  ImGui::Text("frame %.1f ms (%.1f fps)   GPU %.1f ms (timestamps)   render call %.1f ms", frameMs,
              frameMs > 0 ? 1000.0 / frameMs : 0.0, lastGpuMs_, renderWallMs_);
  if (timestampsSuspect_)
    ImGui::TextDisabled("timestamps read ~0 after presenting on this device: dynres uses the render call");
  const int W = int(presenter_->width()), H = int(presenter_->height());
  const double s = dynres_ ? kScales[scaleStep_] : 1.0;
  ImGui::Text("render %dx%d of %dx%d (%.0f %%)%s", std::max(16, int(std::lround(W * s))),
              std::max(16, int(std::lround(H * s))), W, H, 100 * s,
              s < 1 ? ", upscaled (linear blit)" : "");
  if (accumulated_ > 1) {
    ImGui::SameLine();
    ImGui::TextDisabled("  at rest: the mean of %d frames", accumulated_);
  }
  ImGui::Checkbox("dynamic resolution", &dynres_);
  ImGui::SameLine();
  ImGui::SetNextItemWidth(120);
  float target = float(opt_.targetMs);
  if (ImGui::SliderFloat("target GPU ms", &target, 5.0f, 200.0f, "%.0f")) opt_.targetMs = target;
  if (streamer_) {
    const auto st = streamer_->stats();
    ImGui::Text("tiles selected %zu (levels %d..%d), pending %zu, CPU resident %zu (%.0f MiB), "
                "%.0f produced/s, hit rate %.2f",
                tiles_.size(), levelMin_, levelMax_, pending_, st.resident,
                double(st.cpuBytes) / 1048576.0, st.producedPerSecond, st.hitRate);
    ImGui::Text("selection %.1f ms, integration %.1f ms, %d selection changes", selectMs_,
                uploadMs_, reselections_);
  } else {
    ImGui::Text("tiles resident %zu (uniform level %d)", tiles_.size(), opt_.level);
  }
  int m = int(method_);
  const char* names[] = {"nearest", "bilinear", "bicubic", "fastbicubic", "hermite", "reference"};
  if (ImGui::Combo("method (1-6)", &m, names, 6)) method_ = RenderMethod(m);
  bool created = false;
  std::size_t bytes = 0;
  for (const auto& sl : slots_) {
    created |= sl.method == method_;
    const auto& tb = body_ ? body_->desc().tiles : terrain::TileBakeSettings{};
    bytes += std::size_t(sl.w) * sl.h * 8 +
             tiles_.size() * std::size_t(tb.N + 2 * tb.pad) * std::size_t(tb.N + 2 * tb.pad) * 16;
  }
  ImGui::Text("renderers %zu (~%.1f MB GPU)%s", slots_.size(), double(bytes) / 1048576.0,
              created ? "" : "; this method compiles on first use");
  ImGui::Checkbox("tile overlay (T)", &overlay_);
  ImGui::SameLine();
  if (ImGui::Checkbox("orbit (O)", &orbit_) && body_) {
    const GeoPose g = geoPose(*body_, cam_);
    orbitLat_ = g.latDeg;
    orbitLon_ = g.lonDeg;
    orbitAlt_ = g.altMeters;
  }
  ImGui::SameLine();
  ImGui::Checkbox("follow (F)", &follow_);
  if (follow_) {
    ImGui::SameLine();
    ImGui::SetNextItemWidth(100);
    ImGui::InputDouble("m", &followHeight_, 0, 0, "%.1f");
    followHeight_ = std::max(followHeight_, kClearanceMeters);
  }
  ImGui::SetNextItemWidth(90);
  ImGui::InputDouble("lat", &gotoLat_, 0, 0, "%.4f");
  ImGui::SameLine();
  ImGui::SetNextItemWidth(90);
  ImGui::InputDouble("lon", &gotoLon_, 0, 0, "%.4f");
  ImGui::SameLine();
  ImGui::SetNextItemWidth(90);
  ImGui::InputDouble("alt", &gotoAlt_, 0, 0, "%.0f");
  ImGui::SameLine();
  if (ImGui::Button("go to") && body_) {
    gotoLat_ = std::clamp(gotoLat_, -90.0, 90.0);
    cam_ = engine::cameraFromGeodetic(*body_, gotoLat_, gotoLon_, gotoAlt_, 0.0, -30.0, cam_.fovYDeg);
    orbit_ = false;
    updateTiles(true);
    keepAboveGround(cam_);
  }
  if (body_) {
    ImGui::SetNextItemWidth(150);
    bool moved = ImGui::SliderFloat("sun elevation", &sunElevation_, -10.0f, 90.0f, "%.1f deg");
    ImGui::SameLine();
    ImGui::SetNextItemWidth(150);
    moved |= ImGui::SliderFloat("azimuth", &sunAzimuth_, 0.0f, 360.0f, "%.0f deg");
    if (moved) {
      sunOverride_ = true;
      applySun();
    }
  }
  if (ImGui::Button(recording_ ? "stop recording (R)" : "record path (R)")) toggleRecording();
  ImGui::SameLine();
  if (ImGui::Button("screenshot (F12)")) pendingShot_ = "auto";
  if (!statusLine_.empty()) ImGui::TextUnformatted(statusLine_.c_str());
  if (body_) {
    const GeoPose g = geoPose(*body_, cam_);
    char sunArg[64] = "";
    if (sunOverride_) std::snprintf(sunArg, sizeof sunArg, " --sun %.1f,%.1f", sunAzimuth_, sunElevation_);
    ImGui::TextDisabled("worldgen render %s --camera %.6f,%.6f,%.1f,%.1f,%.1f%s",
                        worldArg_.empty() ? "default" : worldArg_.c_str(), g.latDeg, g.lonDeg,
                        g.altMeters, g.headingDeg, g.pitchDeg, sunArg);
  }
  if (ImGui::CollapsingHeader("controls")) {
    ImGui::TextUnformatted(
        "right mouse (hold) or C: look        WASD: move   Q/E: down/up\n"
        "scroll: speed factor (orbit: zoom)   Shift x5, Ctrl x0.2\n"
        "O: orbit   F: terrain follow   T: tile overlay   1-6: method\n"
        "R: record path   F12: screenshot   H: hide HUD   Esc: release   Ctrl+Q: quit");
  }
  ImGui::End();
}

void FlyApp::setTitle(double frameMs) {
  char buf[256];
  if (body_) {
    const GeoPose g = geoPose(*body_, cam_);
    std::snprintf(buf, sizeof buf, "Regolith flythrough - %s - lat %.3f lon %.3f alt %.0f m - %s - %.0f ms (GPU %.0f ms)",
                  worldName_.c_str(), g.latDeg, g.lonDeg, g.altMeters, engine::toString(method_),
                  frameMs, lastGpuMs_);
  } else {
    std::snprintf(buf, sizeof buf, "Regolith flythrough - no world loaded");
  }
  glfwSetWindowTitle(window_, buf);
}

void FlyApp::applySun() {
  const GeoPose g = geoPose(*body_, cam_);
  sunDir_ = terrain::directionFromLocal(g.latDeg, g.lonDeg, sunAzimuth_, sunElevation_);
  for (auto& s : slots_) s.r->setSun(sunDir_);
}

void FlyApp::saveScreenshot(const std::string& path) {
  if (lastImage_.rgba.empty()) return;
  std::vector<std::uint32_t> px = lastImage_.rgba;
  if (lastBgra_)
    for (auto& p : px) p = (p & 0xff00ff00u) | ((p & 0xffu) << 16) | ((p >> 16) & 0xffu);
  tools::writeRgb8(path, lastImage_.width, lastImage_.height, px);
  statusLine_ = "saved " + path + " (" + std::to_string(lastImage_.width) + "x" +
                std::to_string(lastImage_.height) + ", the rendered frame without the HUD)";
  std::printf("flythrough: %s\n", statusLine_.c_str());
}

// ---- the loop ----------------------------------------------------------------------------

int FlyApp::run() {
  unattended_ = opt_.unattended();
  dynres_ = opt_.dynres.value_or(!unattended_);
  overlay_ = opt_.overlay;
  method_ = engine::renderMethodFromString(opt_.method);
  worldList_ = shippedWorlds();
  // Unattended: bad input is an error before any window opens.
  if (unattended_) {
    if (!openWorldNamed(opt_.world, true)) return 2;
  }
  initWindowAndGpu();
  initImGui();
  // A CPU device (lavapipe) starts at half resolution; the controller moves from there.
  if (dynres_ && ctx_->isCpuDevice()) scaleStep_ = 4;
  if (unattended_) {
    updateTiles(true);  // the image height is known now
  } else if (!openWorldNamed(opt_.world, true)) {
    pickedWorld_ = -1;  // the app opens anyway and shows the error with the picker
  }
  for (std::size_t i = 0; i < worldList_.size() && body_; ++i)
    if (stem(worldList_[i]) == (opt_.world.empty() ? "default" : stem(opt_.world))) pickedWorld_ = int(i);
  if (!opt_.pathFile.empty() && body_) {
    try {
      replay_ = loadPath(opt_.pathFile, *body_);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "flythrough: error: %s\n", e.what());
      if (unattended_) return 2;
      worldError_ = e.what();
    }
    if (replay_) replayT_ = replay_->start();
  }
  if (!opt_.record.empty() && unattended_) recording_ = true;

  std::vector<double> gpuMs, wallMs;
  auto last = Clock::now();
  double frameMs = 0;
  const int frames = opt_.frames;
  // Unattended runs count their frames on stderr (the first one waits for every tile).
  std::optional<tools::Progress> progress;
  if (unattended_) progress.emplace("flythrough", "frames", std::size_t(frames));
  for (int f = 0; unattended_ ? f < frames : !glfwWindowShouldClose(window_); ++f) {
    if (progress) progress->set(std::size_t(f));
    ++frameNo_;
    glfwPollEvents();
    const auto now = Clock::now();
    const double dt = std::clamp(msBetween(last, now) / 1000.0, 0.0, 0.25);
    frameMs = 0.9 * frameMs + 0.1 * msBetween(last, now);
    if (f < 2) frameMs = msBetween(last, now);
    last = now;
    // Resize.
    int fw = 0, fh = 0;
    glfwGetFramebufferSize(window_, &fw, &fh);
    if (fw == 0 || fh == 0) {
      glfwWaitEvents();
      continue;
    }
    if (std::uint32_t(fw) != presenter_->width() || std::uint32_t(fh) != presenter_->height()) {
      vkDeviceWaitIdle(ctx_->device());
      slots_.clear();
      presenter_->resize(std::uint32_t(fw), std::uint32_t(fh));
      ImGui_ImplVulkan_SetMinImageCount(presenter_->minImageCount());
      updateTiles(true);
    }
    ImGui_ImplVulkan_NewFrame();
    ImGui_ImplGlfw_NewFrame();
    ImGui::NewFrame();
    // Camera.
    if (replay_ && body_) {
      if (unattended_) {
        const double u = frames > 1 ? double(f) / double(frames - 1) : 1.0;
        replayT_ = replay_->start() + (replay_->end() - replay_->start()) * u;
      } else {
        replayT_ += dt;
      }
      cam_ = replay_->at(replayT_);
      if (!unattended_ && replayT_ >= replay_->end()) {
        replay_.reset();
        statusLine_ = "replay finished";
      }
    } else if (!unattended_) {
      handleInput(dt);
    }
    // The HUD's tile figures (the last unattended frame refreshes them for its camera).
    updateTiles(unattended_ && f == frames - 1);
    if (recording_ && body_)
      recorded_.keys.push_back(
          {unattended_ ? replayT_ : std::max(0.0, msBetween(recordStart_, now) / 1000.0), cam_});
    drawHud(frameMs);
    ImGui::Render();
    // Render at the internal resolution.
    const double s = dynres_ ? kScales[scaleStep_] : 1.0;
    const int rw = std::max(16, int(std::lround(presenter_->width() * s)));
    const int rh = std::max(16, int(std::lround(presenter_->height() * s)));
    engine::Renderer* r = nullptr;
    try {
      r = activeRenderer(rw, rh);
      if (r) {
        // RenderStats sorts the per-pixel step counts on the CPU, so GPU time is sampled every
        // 4th frame or every 250 ms interactively (every frame unattended).
        engine::RenderStats st;
        const bool sample = unattended_ || frameNo_ % 4 == 1 || msBetween(lastSample_, now) > 250;
        if (sample) lastSample_ = now;
        const auto tr = Clock::now();
        lastImage_ = r->render(cam_, sample ? &st : nullptr);
        renderWallMs_ = msBetween(tr, Clock::now());
        accumulated_ = r->accumulated();
        if (streamer_) {
          drawn_.reset();
          drawn_.emplace(r->residentSurface());
          const auto& ss = r->streamStats();
          pending_ = ss.waiting + ss.cpu.pending;
          uploadMs_ = ss.integrateMs;
          selectMs_ = ss.updateMs;
          updateTiles(false);
        }
        lastBgra_ = r->settings().bgra;
        if (sample) {
          // On lavapipe the timestamps read near 0 once a frame has been presented (observed
          // with Mesa 22.3; offscreen they are right): then the render call's wall time, which
          // is an upper bound of the GPU time there (the queue runs synchronously), drives the
          // dynamic resolution instead.
          timestampsSuspect_ = st.gpuMs < 0.05 * renderWallMs_;
          lastGpuMs_ = st.gpuMs;
          gpuMs.push_back(st.gpuMs);
          wallMs.push_back(renderWallMs_);
          updateDynres(timestampsSuspect_ ? renderWallMs_ : st.gpuMs, now);
        }
      }
    } catch (const std::exception& e) {
      std::fprintf(stderr, "flythrough: render error: %s\n", e.what());
      if (unattended_) return 1;
      statusLine_ = e.what();
      r = nullptr;
    }
    ImDrawData* hud = ImGui::GetDrawData();
    if (!presenter_->present(r, [hud](VkCommandBuffer cb) {
          if (hud) ImGui_ImplVulkan_RenderDrawData(hud, cb);
        })) {
      glfwGetFramebufferSize(window_, &fw, &fh);
      presenter_->resize(std::uint32_t(std::max(fw, 1)), std::uint32_t(std::max(fh, 1)));
    }
    if (!pendingShot_.empty()) {
      std::string path = pendingShot_;
      if (path == "auto")
        path = opt_.screenshotDir + "/flythrough-" + (worldName_.empty() ? "none" : worldName_) +
               "-" + std::to_string(++shotCount_) + ".png";
      try {
        saveScreenshot(path);
      } catch (const std::exception& e) {
        statusLine_ = e.what();
      }
      pendingShot_.clear();
    }
    titleTimer_ += dt;
    if (titleTimer_ > 0.5 || unattended_) {
      setTitle(frameMs);
      titleTimer_ = 0;
    }
  }
  if (progress) {
    progress->set(std::size_t(frames));
    progress->finish();
  }
  if (recording_) toggleRecording();
  if (unattended_) {
    if (!opt_.screenshot.empty()) saveScreenshot(opt_.screenshot);
    std::sort(gpuMs.begin(), gpuMs.end());
    const GeoPose g = geoPose(*body_, cam_);
    std::sort(wallMs.begin(), wallMs.end());
    std::printf("flythrough: %d frames of %s, method %s, render %dx%d, GPU median %.1f ms "
                "(timestamps%s), render call median %.1f ms; tiles %zu (levels %d..%d), %d "
                "selections\n",
                frames, worldName_.c_str(), engine::toString(method_), lastImage_.width,
                lastImage_.height, gpuMs.empty() ? 0.0 : gpuMs[gpuMs.size() / 2],
                timestampsSuspect_ ? ", unreliable after present" : "",
                wallMs.empty() ? 0.0 : wallMs[wallMs.size() / 2], tiles_.size(), levelMin_,
                levelMax_, reselections_);
    std::printf("flythrough: final camera %.6f,%.6f,%.3f,%.3f,%.3f\n", g.latDeg, g.lonDeg,
                g.altMeters, g.headingDeg, g.pitchDeg);
    if (dynres_)
      std::printf("flythrough: dynamic resolution ended at scale %.2f (%zu changes)\n",
                  kScales[scaleStep_], dynresLog_.size());
  }
  const std::size_t msgs = ctx_->messageCount();
  const auto lines = ctx_->messages();
  for (std::size_t i = 0; i < lines.size() && i < 5; ++i)
    std::printf("validation: %s\n", lines[i].c_str());
  if (msgs) std::printf("flythrough: %zu validation messages\n", msgs);
  return 0;
}

}  // namespace

int runFly(const FlyOptions& options) {
  const char* display = std::getenv("DISPLAY");
  const char* wayland = std::getenv("WAYLAND_DISPLAY");
  const char* offscreen =
      "For images without a window use the offscreen renderer, e.g.\n"
      "  worldgen render WORLD --camera lat,lon,alt,heading,pitch --size 1280x720 -o out.png\n"
      "or run the flythrough under a virtual X server: xvfb-run -a flythrough WORLD ...\n";
  if ((!display || !*display) && (!wayland || !*wayland)) {
    std::fprintf(stderr, "flythrough: no display: DISPLAY is not set, so no window can open.\n%s",
                 offscreen);
    return 1;
  }
  glfwSetErrorCallback([](int code, const char* text) {
    std::fprintf(stderr, "flythrough: GLFW error %d: %s\n", code, text);
  });
  if (!glfwInit()) {
    std::fprintf(stderr, "flythrough: no display: GLFW could not connect to '%s'.\n%s",
                 display ? display : "", offscreen);
    return 1;
  }
  if (!glfwVulkanSupported()) {
    std::fprintf(stderr, "flythrough: GLFW finds no Vulkan loader/ICD with surface support.\n%s",
                 offscreen);
    glfwTerminate();
    return 1;
  }
  try {
    FlyApp app(options);
    return app.run();
  } catch (const std::exception& e) {
    std::fprintf(stderr, "flythrough: error: %s\n", e.what());
    return options.unattended() ? 2 : 1;
  }
}

}  // namespace regolith::fly
