# Benchmarks print figures; they never assert timing.
add_executable(bench_terrain bench_terrain.cpp)
target_link_libraries(bench_terrain PRIVATE regolith::terrain benchmark::benchmark TBB::tbb)
