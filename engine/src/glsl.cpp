#include "regolith/engine/glsl.hpp"

#include <glslang/Public/ResourceLimits.h>  // ::GetDefaultResources() (in the global namespace)
#include <glslang/Public/ShaderLang.h>
#include <glslang/SPIRV/GlslangToSpv.h>

#include <filesystem>
#include <fstream>
#include <memory>
#include <mutex>
#include <sstream>

#include "regolith/terrain/error.hpp"

namespace regolith::engine {
namespace {

namespace fs = std::filesystem;

void initGlslangOnce() {
  // InitializeProcess builds process-wide tables; it is paired with FinalizeProcess, which we
  // never call: the tables live until exit, which also keeps compiles during static destruction
  // safe.
  static std::once_flag once;
  std::call_once(once, [] {
    if (!glslang::InitializeProcess()) throw Error("glslang::InitializeProcess failed");
  });
}

EShLanguage toLanguage(VkShaderStageFlagBits stage) {
  switch (stage) {
    case VK_SHADER_STAGE_VERTEX_BIT: return EShLangVertex;
    case VK_SHADER_STAGE_TESSELLATION_CONTROL_BIT: return EShLangTessControl;
    case VK_SHADER_STAGE_TESSELLATION_EVALUATION_BIT: return EShLangTessEvaluation;
    case VK_SHADER_STAGE_GEOMETRY_BIT: return EShLangGeometry;
    case VK_SHADER_STAGE_FRAGMENT_BIT: return EShLangFragment;
    case VK_SHADER_STAGE_COMPUTE_BIT: return EShLangCompute;
    case VK_SHADER_STAGE_TASK_BIT_EXT: return EShLangTask;
    case VK_SHADER_STAGE_MESH_BIT_EXT: return EShLangMesh;
    case VK_SHADER_STAGE_RAYGEN_BIT_KHR: return EShLangRayGen;
    case VK_SHADER_STAGE_ANY_HIT_BIT_KHR: return EShLangAnyHit;
    case VK_SHADER_STAGE_CLOSEST_HIT_BIT_KHR: return EShLangClosestHit;
    case VK_SHADER_STAGE_MISS_BIT_KHR: return EShLangMiss;
    case VK_SHADER_STAGE_INTERSECTION_BIT_KHR: return EShLangIntersect;
    case VK_SHADER_STAGE_CALLABLE_BIT_KHR: return EShLangCallable;
    default: break;
  }
  std::ostringstream os;
  os << "compileGlsl: stage must be a single VkShaderStageFlagBits value (vertex, tessellation, "
        "geometry, fragment, compute, task, mesh or ray tracing), got 0x"
     << std::hex << static_cast<uint32_t>(stage);
  throw Error(os.str());
}

// Resolves #include against the in-memory sources, then the including file's folder ("..."
// only), then includeDirs.
class DirIncluder : public glslang::TShader::Includer {
 public:
  DirIncluder(const std::vector<std::string>& dirs, const GlslSources& sources)
      : dirs_(dirs), sources_(sources) {}

  IncludeResult* includeLocal(const char* header, const char* includer, size_t) override {
    if (auto* r = fromMemory(header)) return r;
    if (!includer || !*includer) return nullptr;
    fs::path base = fs::path(includer).parent_path();
    if (base.empty()) return nullptr;  // a bare name: no folder to be relative to
    return tryOpen(base / header);
  }

  IncludeResult* includeSystem(const char* header, const char*, size_t) override {
    if (auto* r = fromMemory(header)) return r;
    for (const auto& d : dirs_) {
      if (auto* r = tryOpen(fs::path(d) / header)) return r;
    }
    // Failure: empty headerName, the reason in the data (glslang prints it).
    auto* msg = new std::string("cannot find \"" + std::string(header) + "\" in " +
                                (sources_.empty() ? "" : std::to_string(sources_.size()) + " in-memory sources and ") +
                                "the include dirs [");
    for (std::size_t i = 0; i < dirs_.size(); ++i) *msg += (i ? ", " : "") + dirs_[i];
    *msg += "]";
    return new IncludeResult("", msg->data(), msg->size(), msg);
  }

  void releaseInclude(IncludeResult* r) override {
    if (!r) return;
    delete static_cast<std::string*>(r->userData);
    delete r;
  }

 private:
  IncludeResult* fromMemory(const char* header) {
    const auto it = sources_.find(header);
    if (it == sources_.end()) return nullptr;
    // The text lives in sources_ for the whole compile: no copy, nothing to free.
    return new IncludeResult(it->first, it->second.data(), it->second.size(), nullptr);
  }

  IncludeResult* tryOpen(const fs::path& p) {
    std::error_code ec;
    if (!fs::is_regular_file(p, ec)) return nullptr;
    std::ifstream in(p, std::ios::binary);
    if (!in) return nullptr;
    auto text = std::make_unique<std::string>((std::istreambuf_iterator<char>(in)),
                                              std::istreambuf_iterator<char>());
    std::string resolved = fs::absolute(p, ec).lexically_normal().string();
    if (ec) resolved = p.lexically_normal().string();
    auto* data = text.release();
    return new IncludeResult(resolved, data->data(), data->size(), data);
  }

  const std::vector<std::string>& dirs_;
  const GlslSources& sources_;
};

std::string trimmed(std::string s) {
  while (!s.empty() && (s.back() == '\n' || s.back() == ' ' || s.back() == '\r')) s.pop_back();
  return s;
}

}  // namespace

std::vector<uint32_t> compileGlsl(const std::string& source, const std::string& name,
                                  VkShaderStageFlagBits stage,
                                  const std::vector<std::string>& includeDirs) {
  static const GlslSources none;
  return compileGlsl(source, name, stage, includeDirs, none);
}

std::vector<uint32_t> compileGlsl(const std::string& source, const std::string& name,
                                  VkShaderStageFlagBits stage,
                                  const std::vector<std::string>& includeDirs,
                                  const GlslSources& sources) {
  const EShLanguage lang = toLanguage(stage);
  initGlslangOnce();

  glslang::TShader shader(lang);
  const char* src = source.c_str();
  const int len = static_cast<int>(source.size());
  const char* nm = name.c_str();
  shader.setStringsWithLengthsAndNames(&src, &len, &nm, 1);
  shader.setEnvInput(glslang::EShSourceGlsl, lang, glslang::EShClientVulkan, 100);
  shader.setEnvClient(glslang::EShClientVulkan, glslang::EShTargetVulkan_1_3);
  shader.setEnvTarget(glslang::EShTargetSpv, glslang::EShTargetSpv_1_6);
  if (!includeDirs.empty() || !sources.empty()) shader.setPreamble("#extension GL_GOOGLE_include_directive : enable\n");

  const auto msgs = static_cast<EShMessages>(EShMsgSpvRules | EShMsgVulkanRules);
  DirIncluder includer(includeDirs, sources);
  if (!shader.parse(GetDefaultResources(), 450, false, msgs, includer)) {
    throw Error("GLSL compile of '" + name + "' failed:\n" + trimmed(shader.getInfoLog()));
  }
  glslang::TProgram program;
  program.addShader(&shader);
  if (!program.link(msgs)) {
    throw Error("GLSL link of '" + name + "' failed:\n" + trimmed(program.getInfoLog()));
  }

  std::vector<uint32_t> spirv;
  spv::SpvBuildLogger logger;
  glslang::SpvOptions options;
  options.validate = true;  // SPIRV-Tools validation, like glslangValidator --spirv-val
  glslang::GlslangToSpv(*program.getIntermediate(lang), spirv, &logger, &options);
  const std::string log = logger.getAllMessages();
  if (log.find("error") != std::string::npos || spirv.empty()) {
    throw Error("SPIR-V generation for '" + name + "' failed:\n" + trimmed(log));
  }
  return spirv;
}

}  // namespace regolith::engine
