#pragma once
// Runtime GLSL -> SPIR-V (glslang 12), for generated shader variants. Thread-safe: glslang's
// process-wide initialisation runs once (std::call_once); each call uses its own TShader/TProgram.
// Output is the same as glslangValidator -V --target-env vulkan1.3 (SPIR-V 1.6, validated with
// SPIRV-Tools, not optimised). The first call in a process pays ~0.2 s for glslang's built-in
// symbol tables; later calls take milliseconds.
#include <vulkan/vulkan.h>

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace regolith::engine {

// Compiles `source` (which must start with its #version line) for `stage`. `name` is used in
// messages and as the includer name. #include "file" and #include <file> work when the source
// enables GL_GOOGLE_include_directive (it is enabled for you when includeDirs is not empty):
// "file" is looked up next to the including file first (for nested includes and when `name` is a
// path), then in includeDirs in order; <file> only in includeDirs.
// Throws regolith::Error with glslang's info log (which names `name` and the line) on failure.
std::vector<uint32_t> compileGlsl(const std::string& source, const std::string& name,
                                  VkShaderStageFlagBits stage = VK_SHADER_STAGE_COMPUTE_BIT,
                                  const std::vector<std::string>& includeDirs = {});

// Sources held in memory, by the name an #include gives: looked up before any folder, so that a
// variant compiled at run time needs no shader files on disk (the engine's own shaders are built
// into it: shippedShaderSources()).
using GlslSources = std::map<std::string, std::string>;
std::vector<uint32_t> compileGlsl(const std::string& source, const std::string& name,
                                  VkShaderStageFlagBits stage,
                                  const std::vector<std::string>& includeDirs,
                                  const GlslSources& sources);

// The GLSL sources of the engine's shaders (the shaders/ folder of the source tree), compiled
// into the library: file name -> text.
const GlslSources& shippedShaderSources();

}  // namespace regolith::engine
