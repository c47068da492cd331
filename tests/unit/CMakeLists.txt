add_executable(unit_tests
  test_noise.cpp
  test_cube_sphere.cpp
  test_tile_key.cpp
  test_layers.cpp
  test_hermite.cpp
  test_noise_simd.cpp
  test_world.cpp
  test_body.cpp
  test_streaming.cpp
  test_tile_store.cpp
  test_sh.cpp
  test_queries.cpp
)
target_compile_definitions(unit_tests PRIVATE REGOLITH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_include_directories(unit_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_link_libraries(unit_tests PRIVATE regolith::terrain GTest::gtest_main regolith_warnings)
# The atmosphere's CPU twin lives in the engine library (no device is created); builds without
# the engine (the sanitizer and no-OpenVDB presets) leave its test out.
if(TARGET regolith::engine)
  target_sources(unit_tests PRIVATE test_atmosphere.cpp)
  target_link_libraries(unit_tests PRIVATE regolith::engine)
endif()
# test_tile_store.cpp edits store files behind the store's back to test corruption.
target_link_libraries(unit_tests PRIVATE SQLite::SQLite3)
gtest_discover_tests(unit_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS unit)
