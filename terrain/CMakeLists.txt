# regolith::terrain - the embeddable core. No Vulkan, no window, no CLI.
# Shared by default so an installed regolith::terrain carries its private dependencies (toml++,
# GeographicLib, OpenVDB, Highway, TBB) itself and consumers need only GLM.
# The height layers, one file per group of kinds (a new kind is a new file here, docs/worlds.md).
file(GLOB REGOLITH_LAYER_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/layers/*.cpp)
add_library(regolith_terrain ${REGOLITH_LIBRARY_TYPE}
  src/body.cpp
  src/mesh.cpp
  src/shape_model.cpp
  src/world.cpp
  src/look.cpp
  src/cube_sphere.cpp
  src/tile_key.cpp
  src/noise.cpp
  src/noise_simd.cpp
  ${REGOLITH_LAYER_SOURCES}
  src/hermite_tile.cpp
  src/tile_simd.cpp
  src/graph_simd.cpp
  src/samplers.cpp
  src/streaming.cpp
  src/tile_store.cpp
  src/sh.cpp
)
add_library(regolith::terrain ALIAS regolith_terrain)
# The glue's SIMD lanes must give the scalar code's bits (graph_simd.cpp): no FMA contraction.
set_source_files_properties(src/graph_simd.cpp PROPERTIES COMPILE_OPTIONS -ffp-contract=off)
set_target_properties(regolith_terrain PROPERTIES EXPORT_NAME terrain OUTPUT_NAME regolith_terrain
  POSITION_INDEPENDENT_CODE ON)
target_include_directories(regolith_terrain
  PUBLIC $<BUILD_INTERFACE:${CMAKE_CURRENT_SOURCE_DIR}/include> $<INSTALL_INTERFACE:include>
  PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_compile_features(regolith_terrain PUBLIC cxx_std_20)
target_link_libraries(regolith_terrain
  PUBLIC glm::glm
  PRIVATE hwy::hwy TBB::tbb Threads::Threads tomlplusplus::tomlplusplus
          GeographicLib::GeographicLib SQLite::SQLite3 PkgConfig::ZSTD
          $<BUILD_INTERFACE:regolith_nifti2>
          $<BUILD_INTERFACE:regolith_warnings>)
if(REGOLITH_WITH_OPENVDB)
  target_link_libraries(regolith_terrain PRIVATE OpenVDB::openvdb)
  target_compile_definitions(regolith_terrain PRIVATE REGOLITH_HAS_OPENVDB=1)
endif()
