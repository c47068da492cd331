# An outside project built against the installed Regolith package (CI builds it after
# `cmake --install`): proves find_package(regolith) and its targets work on their own.
# -DCONSUMER_TERRAIN_ONLY=ON asks for the terrain component alone; CI configures that with
# Vulkan made unfindable (-DCMAKE_DISABLE_FIND_PACKAGE_Vulkan=ON), so it proves a terrain-only
# consumer needs no Vulkan development files.
cmake_minimum_required(VERSION 3.25)
project(regolith_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
option(CONSUMER_TERRAIN_ONLY "find_package(regolith COMPONENTS terrain)" OFF)
if(CONSUMER_TERRAIN_ONLY)
  find_package(regolith 0.1 CONFIG REQUIRED COMPONENTS terrain)
  if(TARGET regolith::engine)
    message(FATAL_ERROR "COMPONENTS terrain loaded regolith::engine too")
  endif()
else()
  find_package(regolith 0.1 CONFIG REQUIRED)
endif()
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE regolith::terrain)
if(TARGET regolith::engine)
  # The engine target is exported too; link it in a second program so both targets are proven.
  add_executable(consumer_engine engine_main.cpp)
  target_link_libraries(consumer_engine PRIVATE regolith::engine)
endif()
