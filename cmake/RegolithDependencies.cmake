# Dependency lookups, in the order that avoids the known pitfalls of Debian 12's packages:
# Threads before glslang (its config uses Threads::Threads), TBB (CONFIG) before OpenVDB (whose
# Find module looks for TBB's targets), OpenVDB's Find module scoped.
find_package(Threads REQUIRED)
find_package(glm CONFIG REQUIRED)
find_package(TBB CONFIG REQUIRED)
find_package(hwy REQUIRED)
find_package(tomlplusplus CONFIG REQUIRED)

# The tile store (tile_store.hpp): SQLite for the file, zstd for the tile blobs. Both private to
# regolith::terrain. Debian's libzstd-dev ships a pkg-config file but no CMake config.
find_package(SQLite3 REQUIRED)               # SQLite::SQLite3
find_package(ZLIB REQUIRED)                  # ZLIB::ZLIB (for libznz's .nii.gz)
find_package(PkgConfig REQUIRED)
pkg_check_modules(ZSTD REQUIRED IMPORTED_TARGET libzstd)   # PkgConfig::ZSTD

# NIfTI coefficient volumes for spherical-harmonic shapes (sh.hpp), private to regolith::terrain
# (libnifti2-dev). Its CMake config (NIFTIConfig.cmake in Debian 12) names /usr/lib/libznz.so.3.0.0,
# which the package installs under the multiarch folder, so the library is found by hand.
find_path(NIFTI_INCLUDE_DIR nifti2_io.h PATH_SUFFIXES nifti REQUIRED)
find_library(NIFTI2_LIBRARY nifti2 REQUIRED)
find_library(NIFTI_ZNZ_LIBRARY znz REQUIRED)
if(NOT TARGET regolith_nifti2)
  add_library(regolith_nifti2 INTERFACE IMPORTED)
  target_include_directories(regolith_nifti2 INTERFACE ${NIFTI_INCLUDE_DIR})
  target_link_libraries(regolith_nifti2 INTERFACE ${NIFTI2_LIBRARY} ${NIFTI_ZNZ_LIBRARY} ZLIB::ZLIB m)
endif()

# GeographicLib ships a Find module that gives only variables; wrap them in a target.
list(APPEND CMAKE_MODULE_PATH /usr/share/cmake/geographiclib)
find_package(GeographicLib REQUIRED)
if(NOT TARGET GeographicLib::GeographicLib)
  add_library(GeographicLib::GeographicLib INTERFACE IMPORTED)
  target_include_directories(GeographicLib::GeographicLib INTERFACE ${GeographicLib_INCLUDE_DIRS})
  target_link_libraries(GeographicLib::GeographicLib INTERFACE ${GeographicLib_LIBRARIES})
endif()

if(REGOLITH_WITH_OPENVDB)
  set(_saved_module_path "${CMAKE_MODULE_PATH}")
  list(APPEND CMAKE_MODULE_PATH "/usr/lib/${CMAKE_LIBRARY_ARCHITECTURE}/cmake/OpenVDB")
  find_package(OpenVDB REQUIRED)
  set(CMAKE_MODULE_PATH "${_saved_module_path}")
endif()

if(REGOLITH_BUILD_TOOLS OR REGOLITH_BUILD_GPU_TESTS OR REGOLITH_BUILD_PYTHON)
  find_package(CLI11 CONFIG REQUIRED)
endif()
if(REGOLITH_BUILD_TOOLS OR REGOLITH_BUILD_GPU_TESTS OR REGOLITH_BUILD_PYTHON)
  find_package(glfw3 3.3 CONFIG REQUIRED)  # target `glfw`; windows live in tools/ and tests only
  find_package(OpenImageIO CONFIG REQUIRED)
  # Debian bug: the target lists /usr/include/opencv4, which does not exist.
  get_target_property(_oiio_inc OpenImageIO::OpenImageIO INTERFACE_INCLUDE_DIRECTORIES)
  list(FILTER _oiio_inc EXCLUDE REGEX "opencv4")
  set_target_properties(OpenImageIO::OpenImageIO PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_oiio_inc}")
endif()
if(REGOLITH_BUILD_TESTS)
  find_package(GTest CONFIG REQUIRED)
  find_package(benchmark CONFIG REQUIRED)
  include(GoogleTest)
endif()
