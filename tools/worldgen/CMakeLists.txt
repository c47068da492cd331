# The default world is embedded in the binary, so `worldgen` runs from anywhere.
set(_default_world ${PROJECT_SOURCE_DIR}/worlds/default.toml)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${_default_world})
file(READ ${_default_world} REGOLITH_DEFAULT_WORLD_TEXT)
configure_file(default_world.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/default_world.hpp @ONLY)

add_executable(worldgen main.cpp)
target_include_directories(worldgen PRIVATE ${CMAKE_CURRENT_BINARY_DIR})
target_compile_definitions(worldgen PRIVATE REGOLITH_WORLDS_DIR="${PROJECT_SOURCE_DIR}/worlds")
target_link_libraries(worldgen PRIVATE regolith::terrain CLI11::CLI11 regolith_warnings)
