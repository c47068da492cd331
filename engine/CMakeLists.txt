# regolith::engine - the Vulkan side: context, buffers, images, compute pipelines, timers and the
# runtime GLSL compiler. Never includes GLFW: a window surface (and its instance extensions) comes
# in from outside through ContextOptions.
include(RegolithEngineDeps)

add_library(regolith_engine ${REGOLITH_LIBRARY_TYPE}
  src/atmosphere.cpp
  src/context.cpp
  src/display.cpp
  src/glsl.cpp
  src/look_gpu.cpp
  src/presenter.cpp
  src/reference_glsl.cpp
  src/renderer.cpp
)
add_library(regolith::engine ALIAS regolith_engine)
set_target_properties(regolith_engine PROPERTIES EXPORT_NAME engine OUTPUT_NAME regolith_engine
  POSITION_INDEPENDENT_CODE ON)
target_include_directories(regolith_engine
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_compile_features(regolith_engine PUBLIC cxx_std_20)
target_link_libraries(regolith_engine
  PUBLIC regolith::terrain Vulkan::Vulkan
  PRIVATE glslang::SPIRV glslang::glslang-default-resource-limits Threads::Threads
          $<BUILD_INTERFACE:regolith_warnings>)
# VkFoo x{VK_STRUCTURE_TYPE_FOO} is the Vulkan idiom.
target_compile_options(regolith_engine PRIVATE
  $<$<CXX_COMPILER_ID:GNU,Clang>:-Wno-missing-field-initializers>)
# Debian's glslang is built without RTTI: UBSan's vptr check would make glsl.cpp reference
# typeinfo for glslang::TShader/TProgram, which does not exist (link error in sanitizer builds).
set_source_files_properties(src/glsl.cpp PROPERTIES
  COMPILE_OPTIONS "$<$<CXX_COMPILER_ID:GNU,Clang>:-fno-sanitize=vptr>")
# glslang and SPIRV-Tools are static archives: keep their symbols out of our dynamic symbol table
# so a host process with its own glslang does not clash with ours.
if(REGOLITH_LIBRARY_TYPE STREQUAL "SHARED" AND CMAKE_SYSTEM_NAME STREQUAL "Linux")
  target_link_options(regolith_engine PRIVATE "LINKER:--exclude-libs,ALL")
endif()

# The raymarcher, compiled at build time; its shared includes (gpu_types.h, hermite.glsl,
# cube_sphere.glsl, samplers.glsl, noise.glsl) are also read at run time for the generated
# `reference` variant.
regolith_add_shaders(TARGET regolith_engine SOURCES ${PROJECT_SOURCE_DIR}/shaders/raymarch.comp
  ${PROJECT_SOURCE_DIR}/shaders/raymarch64.comp
  ${PROJECT_SOURCE_DIR}/shaders/atmosphere_lut.comp
  ${PROJECT_SOURCE_DIR}/shaders/atmosphere_view.comp
  INCLUDE_DIRS ${PROJECT_SOURCE_DIR}/shaders)
target_include_directories(regolith_engine PRIVATE ${PROJECT_SOURCE_DIR}/shaders)
# The GLSL sources themselves are built into the library too (shippedShaderSources()): the
# generated `reference` variant compiles from them at run time, so an installed or moved engine
# reads no shader files.
file(GLOB _shader_sources CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/shaders/*)
set(_embedded ${CMAKE_CURRENT_BINARY_DIR}/embedded_shaders.cpp)
add_custom_command(OUTPUT ${_embedded}
  COMMAND ${CMAKE_COMMAND} -DOUT=${_embedded} -DFUNCTION=shippedShaderSources
          -DHEADER=regolith/engine/glsl.hpp "-DFILES=${_shader_sources}"
          -P ${PROJECT_SOURCE_DIR}/cmake/EmbedText.cmake
  DEPENDS ${_shader_sources} ${PROJECT_SOURCE_DIR}/cmake/EmbedText.cmake
  COMMENT "Embedding the shader sources" VERBATIM)
target_sources(regolith_engine PRIVATE ${_embedded})
