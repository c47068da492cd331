cmake_minimum_required(VERSION 3.25)
project(regolith VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

get_directory_property(_has_parent PARENT_DIRECTORY)
if(_has_parent)
  set(_top OFF)
else()
  set(_top ON)
endif()

option(REGOLITH_WITH_OPENVDB "Shape-model asteroids and .vdb export (needs OpenVDB)" ON)
option(REGOLITH_BUILD_TOOLS "Build worldgen and flythrough" ${_top})
option(REGOLITH_BUILD_TESTS "Build the test tiers and benchmarks" ${_top})
option(REGOLITH_BUILD_GPU_TESTS "Build the Vulkan (lavapipe) test tier" ${_top})

if(NOT CMAKE_RUNTIME_OUTPUT_DIRECTORY)
  set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)
endif()

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(RegolithDependencies)
include(RegolithWarnings)

add_subdirectory(terrain)
if(REGOLITH_BUILD_TOOLS)
  add_subdirectory(tools)
endif()
if(REGOLITH_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()

include(RegolithInstall)
