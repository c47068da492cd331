# Test tiers: unit (CPU, always), stability (extreme cases, CPU), gpu (lavapipe), bench (prints).
add_subdirectory(unit)
add_subdirectory(stability)
add_subdirectory(bench)
if(REGOLITH_BUILD_TOOLS)
  add_subdirectory(tools)  # worldgen end to end: bake, merge, verify, export
endif()
if(REGOLITH_BUILD_GPU_TESTS AND REGOLITH_WITH_ENGINE)
  add_subdirectory(gpu)
endif()
