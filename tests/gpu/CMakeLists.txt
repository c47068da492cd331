# GPU tier: regolith::engine on whatever Vulkan 1.3 device there is (lavapipe without a GPU).
# Needs a Vulkan driver at run time; scripts/test.sh also sets XDG_RUNTIME_DIR (the tests set a
# private one themselves when it is unset).
add_executable(gpu_tests
  test_context.cpp
  test_render.cpp
  test_present.cpp
  test_report.cpp
  test_streaming.cpp
  test_stability_gpu.cpp
  test_look.cpp
  ${PROJECT_SOURCE_DIR}/tools/worldgen/report_cmd.cpp
)
# test_look.cpp reads the look's GPU resources (engine/src/look_gpu.hpp) directly.
target_include_directories(gpu_tests PRIVATE ${PROJECT_SOURCE_DIR}/tools/worldgen
  ${PROJECT_SOURCE_DIR}/engine/src ${PROJECT_SOURCE_DIR}/shaders)
regolith_add_shaders(TARGET gpu_tests
  SOURCES shaders/scale.comp shaders/texel_fetch.comp shaders/sample_tiles.comp shaders/noise_eval.comp
          shaders/project_face.comp
  INCLUDE_DIRS shaders ${PROJECT_SOURCE_DIR}/shaders)
target_compile_definitions(gpu_tests PRIVATE REGOLITH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(gpu_tests PRIVATE regolith_tools_common glfw TBB::tbb)
target_compile_definitions(gpu_tests PRIVATE
  REGOLITH_GPU_SHADER_DIR="${CMAKE_CURRENT_SOURCE_DIR}/shaders"
  REGOLITH_ENGINE_SPV_DIR="${PROJECT_BINARY_DIR}/engine/shaders")
target_link_libraries(gpu_tests PRIVATE regolith::engine GTest::gtest_main Threads::Threads
  regolith_warnings)
target_compile_options(gpu_tests PRIVATE $<$<CXX_COMPILER_ID:GNU,Clang>:-Wno-missing-field-initializers>)
gtest_discover_tests(gpu_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS gpu)

# The flythrough application end to end (tools/flythrough): runs the binaries under the X server.
if(TARGET flythrough AND TARGET worldgen)
  add_executable(flythrough_tests test_flythrough.cpp)
  add_dependencies(flythrough_tests flythrough worldgen)
  target_compile_definitions(flythrough_tests PRIVATE
    REGOLITH_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    FLYTHROUGH_BIN="$<TARGET_FILE:flythrough>"
    WORLDGEN_BIN="$<TARGET_FILE:worldgen>"
    FLYTHROUGH_TEST_WORK_DIR="${CMAKE_CURRENT_BINARY_DIR}/flythrough_work"
    FLYTHROUGH_SCREENSHOT_DIR="${PROJECT_BINARY_DIR}/screenshots")
  target_link_libraries(flythrough_tests PRIVATE OpenImageIO::OpenImageIO GTest::gtest_main
    regolith_warnings)
  gtest_discover_tests(flythrough_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS gpu TIMEOUT 180)
endif()
