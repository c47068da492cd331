# Stability tier: stiff and extreme cases on the CPU.
add_executable(stability_tests test_stability.cpp)
target_include_directories(stability_tests PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/..)
target_compile_definitions(stability_tests PRIVATE REGOLITH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
target_link_libraries(stability_tests PRIVATE regolith::terrain GTest::gtest_main regolith_warnings)
gtest_discover_tests(stability_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS stability)
