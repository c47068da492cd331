# regolith::terrain - the embeddable core. No Vulkan, no window, no CLI.
add_library(regolith_terrain
  src/cube_sphere.cpp
  src/tile_key.cpp
  src/noise.cpp
  src/noise_simd.cpp
  src/layers.cpp
  src/hermite_tile.cpp
  src/samplers.cpp
)
add_library(regolith::terrain ALIAS regolith_terrain)
set_target_properties(regolith_terrain PROPERTIES EXPORT_NAME terrain OUTPUT_NAME regolith_terrain
  POSITION_INDEPENDENT_CODE ON)
target_include_directories(regolith_terrain
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_compile_features(regolith_terrain PUBLIC cxx_std_20)
target_link_libraries(regolith_terrain
  PUBLIC glm::glm
  PRIVATE hwy::hwy TBB::tbb Threads::Threads $<BUILD_INTERFACE:regolith_warnings>)
