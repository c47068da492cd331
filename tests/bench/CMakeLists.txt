# Benchmarks print figures; they never assert timing.
add_executable(bench_terrain bench_terrain.cpp)
target_link_libraries(bench_terrain PRIVATE regolith::terrain benchmark::benchmark TBB::tbb)
target_compile_definitions(bench_terrain PRIVATE REGOLITH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")

if(REGOLITH_WITH_ENGINE AND REGOLITH_BUILD_TOOLS)
  add_executable(bench_render bench_render.cpp)
  target_compile_definitions(bench_render PRIVATE REGOLITH_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  target_link_libraries(bench_render PRIVATE regolith::engine regolith_tools_common)
endif()

# The measurement that chose the band-limit margins (docs/streaming.md).
add_executable(bench_bandlimit bench_bandlimit.cpp)
target_link_libraries(bench_bandlimit PRIVATE regolith::terrain)
