# The installed package: libraries, headers, the CMake package with one component per library,
# the tools, and the shipped worlds in <prefix>/share/regolith/worlds (found by the tools from
# their own location, so a prefix can be moved). The engine's shaders are built into it; nothing
# installed refers to the source or build tree.
#
#   find_package(regolith COMPONENTS terrain)   # regolith::terrain only: needs GLM, not Vulkan
#   find_package(regolith COMPONENTS engine)    # regolith::engine (+ terrain): needs Vulkan
#   find_package(regolith)                      # every component this package was built with
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
set(_cmake_dir ${CMAKE_INSTALL_LIBDIR}/cmake/regolith)

install(TARGETS regolith_terrain EXPORT regolithTerrainTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY terrain/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(EXPORT regolithTerrainTargets NAMESPACE regolith:: DESTINATION ${_cmake_dir})

set(REGOLITH_PACKAGE_COMPONENTS terrain)
if(TARGET regolith_engine)
  install(TARGETS regolith_engine EXPORT regolithEngineTargets
    LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
    ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
    INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(DIRECTORY engine/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  install(EXPORT regolithEngineTargets NAMESPACE regolith:: DESTINATION ${_cmake_dir})
  list(APPEND REGOLITH_PACKAGE_COMPONENTS engine)
endif()

foreach(_tool worldgen flythrough)
  if(TARGET ${_tool})
    install(TARGETS ${_tool} RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  endif()
endforeach()
if(TARGET worldgen OR TARGET regolith_python)
  install(DIRECTORY worlds/ DESTINATION ${CMAKE_INSTALL_DATADIR}/regolith/worlds)
endif()
if(TARGET regolith_python)
  install(PROGRAMS examples/landing_dataset.py DESTINATION ${CMAKE_INSTALL_DATADIR}/regolith/examples)
endif()

configure_package_config_file(cmake/regolithConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/regolithConfig.cmake
  INSTALL_DESTINATION ${_cmake_dir})
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/regolithConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/regolithConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/regolithConfigVersion.cmake
  DESTINATION ${_cmake_dir})
