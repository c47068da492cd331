include(GNUInstallDirs)
include(CMakePackageConfigHelpers)
set(_regolith_targets regolith_terrain)
if(TARGET regolith_engine)
  list(APPEND _regolith_targets regolith_engine)
  install(DIRECTORY engine/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
  # The generated `reference` variant compiles shaders at run time from these sources.
  install(DIRECTORY shaders/ DESTINATION ${CMAKE_INSTALL_DATADIR}/regolith/shaders)
endif()
install(TARGETS ${_regolith_targets} EXPORT regolithTargets
  LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
install(DIRECTORY terrain/include/ DESTINATION ${CMAKE_INSTALL_INCLUDEDIR})
if(TARGET worldgen)
  install(TARGETS worldgen RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
  install(DIRECTORY worlds/ DESTINATION ${CMAKE_INSTALL_DATADIR}/regolith/worlds)
endif()
install(EXPORT regolithTargets NAMESPACE regolith:: DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/regolith)
configure_package_config_file(cmake/regolithConfig.cmake.in
  ${CMAKE_CURRENT_BINARY_DIR}/regolithConfig.cmake
  INSTALL_DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/regolith)
write_basic_package_version_file(${CMAKE_CURRENT_BINARY_DIR}/regolithConfigVersion.cmake
  COMPATIBILITY SameMinorVersion)
install(FILES ${CMAKE_CURRENT_BINARY_DIR}/regolithConfig.cmake
  ${CMAKE_CURRENT_BINARY_DIR}/regolithConfigVersion.cmake
  DESTINATION ${CMAKE_INSTALL_LIBDIR}/cmake/regolith)
