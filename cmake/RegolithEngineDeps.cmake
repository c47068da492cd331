# Dependencies of regolith::engine, and
# regolith_add_shaders(), the build-time GLSL -> SPIR-V step.
#
# Order matters: Threads (found in RegolithDependencies.cmake) before glslang (its package config uses Threads::Threads), and
# SPIRV-Tools-opt before glslang so that glslang::SPIRV's bare "-lSPIRV-Tools-opt" items become
# real targets. GLOBAL makes the imported targets visible outside engine/ (tests/gpu, tools/,
# shaders/ call regolith_add_shaders and link Vulkan::Vulkan through regolith::engine).
if(NOT TARGET Threads::Threads)
  find_package(Threads REQUIRED)
endif()
find_package(Vulkan 1.3 REQUIRED GLOBAL)     # Vulkan::Vulkan, Vulkan::Headers
find_package(SPIRV-Tools-opt CONFIG GLOBAL)  # optional (glslang::SPIRV names it as a bare library)
find_package(glslang CONFIG REQUIRED GLOBAL) # glslang::SPIRV, glslang::glslang-default-resource-limits,
                                             # glslang::glslangValidator

if(TARGET glslang::glslangValidator)
  set(REGOLITH_GLSLANG_VALIDATOR glslang::glslangValidator CACHE INTERNAL "")
elseif(Vulkan_GLSLANG_VALIDATOR_EXECUTABLE)
  set(REGOLITH_GLSLANG_VALIDATOR "${Vulkan_GLSLANG_VALIDATOR_EXECUTABLE}" CACHE INTERNAL "")
else()
  message(FATAL_ERROR "regolith::engine needs glslangValidator to compile shaders at build time; "
                      "on Debian: apt-get install glslang-tools glslang-dev")
endif()

# regolith_add_shaders(TARGET <target> SOURCES <a.comp> [<b.frag> ...] [INCLUDE_DIRS <dir> ...])
#
# Compiles each GLSL source (relative paths are taken from the calling CMakeLists' directory) with
# glslangValidator --target-env vulkan1.3 --spirv-val into
#   ${CMAKE_CURRENT_BINARY_DIR}/shaders/<file>.spv   (the SPIR-V binary)
#   ${CMAKE_CURRENT_BINARY_DIR}/shaders/<file>.h     (const uint32_t <file_with_underscores>_spv[])
# e.g. scale.comp -> scale.comp.spv, scale.comp.h holding scale_comp_spv[]. The header does not
# include <cstdint>: include it first. #include'd GLSL files are tracked through a depfile. The
# outputs are added to <target> (a custom target <target>_shaders builds them first) and the
# shaders/ folder is added to <target>'s PRIVATE include path. Stage comes from the extension
# (.comp .vert .frag .geom .tesc .tese .mesh .task ...), as glslangValidator decides it.
function(regolith_add_shaders)
  cmake_parse_arguments(PARSE_ARGV 0 ARG "" "TARGET" "SOURCES;INCLUDE_DIRS")
  if(NOT ARG_TARGET OR NOT TARGET ${ARG_TARGET})
    message(FATAL_ERROR "regolith_add_shaders: TARGET '${ARG_TARGET}' is not a target")
  endif()
  if(NOT ARG_SOURCES)
    message(FATAL_ERROR "regolith_add_shaders(TARGET ${ARG_TARGET}): no SOURCES given")
  endif()
  if(ARG_UNPARSED_ARGUMENTS)
    message(FATAL_ERROR "regolith_add_shaders: unknown arguments '${ARG_UNPARSED_ARGUMENTS}'")
  endif()

  set(out_dir ${CMAKE_CURRENT_BINARY_DIR}/shaders)
  file(MAKE_DIRECTORY ${out_dir})
  set(inc_flags "")
  foreach(dir IN LISTS ARG_INCLUDE_DIRS)
    cmake_path(ABSOLUTE_PATH dir BASE_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR} NORMALIZE)
    list(APPEND inc_flags "-I${dir}")
  endforeach()

  set(outputs "")
  set(seen_names "")
  foreach(src IN LISTS ARG_SOURCES)
    cmake_path(ABSOLUTE_PATH src BASE_DIRECTORY ${CMAKE_CURRENT_SOURCE_DIR} NORMALIZE)
    cmake_path(GET src FILENAME name)
    if(name IN_LIST seen_names)
      message(FATAL_ERROR "regolith_add_shaders(TARGET ${ARG_TARGET}): two sources are named "
                          "'${name}'; outputs are named after the file name, so rename one")
    endif()
    list(APPEND seen_names ${name})
    string(MAKE_C_IDENTIFIER "${name}" var)
    set(spv ${out_dir}/${name}.spv)
    set(hdr ${out_dir}/${name}.h)
    add_custom_command(
      OUTPUT ${spv} ${hdr}
      COMMAND ${REGOLITH_GLSLANG_VALIDATOR} --quiet -V --target-env vulkan1.3 --spirv-val
              ${inc_flags} --depfile ${out_dir}/${name}.d -o ${spv} ${src}
      COMMAND ${REGOLITH_GLSLANG_VALIDATOR} --quiet -V --target-env vulkan1.3
              ${inc_flags} --vn ${var}_spv -o ${hdr} ${src}
      DEPENDS ${src}
      DEPFILE ${out_dir}/${name}.d
      COMMENT "GLSL -> SPIR-V ${name}"
      VERBATIM)
    list(APPEND outputs ${spv} ${hdr})
  endforeach()

  set(shader_target ${ARG_TARGET}_shaders)
  if(TARGET ${shader_target})
    # A second call for the same target: give this batch its own custom target.
    string(MD5 h "${outputs}")
    string(SUBSTRING ${h} 0 8 h)
    set(shader_target ${ARG_TARGET}_shaders_${h})
  endif()
  add_custom_target(${shader_target} DEPENDS ${outputs})
  add_dependencies(${ARG_TARGET} ${shader_target})
  get_target_property(target_dir ${ARG_TARGET} SOURCE_DIR)
  if(target_dir STREQUAL CMAKE_CURRENT_SOURCE_DIR)
    # Custom-command outputs are only usable as sources in the directory that made them.
    target_sources(${ARG_TARGET} PRIVATE ${outputs})
  endif()
  target_include_directories(${ARG_TARGET} PRIVATE $<BUILD_INTERFACE:${out_dir}>)
endfunction()
