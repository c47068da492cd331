# Tools tier: worldgen end to end (bake/merge/verify/export; docs/bake.md). CPU only, label `tools`.
add_executable(tools_tests test_export.cpp)
target_compile_definitions(tools_tests PRIVATE REGOLITH_WORLDGEN="$<TARGET_FILE:worldgen>")
target_link_libraries(tools_tests PRIVATE regolith::terrain OpenImageIO::OpenImageIO GTest::gtest_main
                      regolith_warnings)
if(REGOLITH_WITH_OPENVDB)
  target_link_libraries(tools_tests PRIVATE OpenVDB::openvdb)
  target_compile_definitions(tools_tests PRIVATE REGOLITH_HAS_OPENVDB=1)
endif()
add_dependencies(tools_tests worldgen)
gtest_discover_tests(tools_tests DISCOVERY_TIMEOUT 60 PROPERTIES LABELS tools TIMEOUT 120)

# Kill -9 / resume, shards + merge, corruption and another world's store (needs the sqlite3 CLI).
find_program(REGOLITH_SQLITE3_CLI sqlite3)
if(REGOLITH_SQLITE3_CLI)
  add_test(NAME tools.bake_kill_resume
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/test_bake.sh $<TARGET_FILE:worldgen> 7)
  set_tests_properties(tools.bake_kill_resume PROPERTIES LABELS tools TIMEOUT 300)
  # bake --mpi under mpirun (3 ranks, two of them killed in turn), and job-array shards.
  get_property(_has_mpi GLOBAL PROPERTY REGOLITH_HAS_MPI)
  if(_has_mpi AND MPIEXEC_EXECUTABLE)
    add_test(NAME tools.bake_mpi
             COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/test_bake_mpi.sh $<TARGET_FILE:worldgen> ${MPIEXEC_EXECUTABLE})
    # Three ranks on two cores: run alone, so its ranks do not compete with another test.
    set_tests_properties(tools.bake_mpi PROPERTIES LABELS tools TIMEOUT 300 RUN_SERIAL TRUE)
  else()
    message(STATUS "worldgen has no MPI: tools.bake_mpi is not registered (apt-get install openmpi-bin libopenmpi-dev)")
  endif()
else()
  message(STATUS "sqlite3 CLI not found: tools.bake_kill_resume is not registered (apt-get install sqlite3)")
endif()

# The installed package, moved to another prefix, with the source and build trees hidden.
add_test(NAME tools.installed_copy
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/test_installed_copy.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
set_tests_properties(tools.installed_copy PROPERTIES LABELS tools TIMEOUT 600)

# Hostile input, one case per class of bad behaviour (exit code, one error line, files untouched).
add_test(NAME tools.hostile_input COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/test_hostile.sh $<TARGET_FILE:worldgen>)
set_tests_properties(tools.hostile_input PROPERTIES LABELS tools TIMEOUT 300)
