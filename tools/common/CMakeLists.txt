# What worldgen and flythrough share: the world lookup (shipped worlds found next to the
# executable, the embedded default world), option parsing, the tool boundary (every exception
# becomes one error line) and files written under a temporary name, checked, then renamed.
set(_default_world ${PROJECT_SOURCE_DIR}/worlds/default.toml)
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS ${_default_world})
file(READ ${_default_world} REGOLITH_DEFAULT_WORLD_TEXT)
configure_file(default_world.hpp.in ${CMAKE_CURRENT_BINARY_DIR}/generated/regolith/tools/default_world.hpp @ONLY)

add_library(regolith_tools_common STATIC cli.cpp files.cpp images.cpp progress.cpp worlds.cpp)
# Linked into the Python module (a shared object) too.
set_target_properties(regolith_tools_common PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_include_directories(regolith_tools_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                                        ${CMAKE_CURRENT_BINARY_DIR}/generated)
target_link_libraries(regolith_tools_common PUBLIC regolith::terrain CLI11::CLI11 OpenImageIO::OpenImageIO
                                            PRIVATE regolith_warnings)

# The build tree has the installed layout's data folder (bin/../share/regolith), so the tools
# find the shipped worlds the same way in both.
file(MAKE_DIRECTORY ${CMAKE_BINARY_DIR}/share/regolith)
if(NOT EXISTS ${CMAKE_BINARY_DIR}/share/regolith/worlds)
  file(CREATE_LINK ${PROJECT_SOURCE_DIR}/worlds ${CMAKE_BINARY_DIR}/share/regolith/worlds SYMBOLIC)
endif()
