# The default world is embedded in the binary and the shipped worlds are found next to it
# (tools/common), so `worldgen` runs from anywhere, installed or not.
add_executable(worldgen main.cpp)
target_link_libraries(worldgen PRIVATE regolith::terrain regolith_tools_common CLI11::CLI11 regolith_warnings)
# bake / merge / verify (tile store) and export (OpenImageIO images, meshes, OpenVDB level sets).
# OpenImageIO is found whenever tools are built (cmake/RegolithDependencies.cmake).
target_sources(worldgen PRIVATE bake_cmd.cpp bake_mpi.cpp export_cmd.cpp)
# bake --mpi (bake_mpi.cpp): Open MPI from Debian. Without it `--mpi` says how to enable it.
set(REGOLITH_HAS_MPI OFF)
if(REGOLITH_WITH_MPI)
  find_package(MPI COMPONENTS CXX)  # the C API, compiled as C++
  if(MPI_CXX_FOUND)
    set(REGOLITH_HAS_MPI ON)
    target_link_libraries(worldgen PRIVATE MPI::MPI_CXX)
  else()
    message(STATUS "worldgen: built without MPI, so `bake --mpi` is off (needs libopenmpi-dev: scripts/setup.sh installs it)")
  endif()
endif()
set_property(GLOBAL PROPERTY REGOLITH_HAS_MPI ${REGOLITH_HAS_MPI})  # tests/tools registers the MPI bake test
# Only bake_mpi.cpp sees MPI; the C API alone (no MPI C++ bindings).
set_source_files_properties(bake_mpi.cpp PROPERTIES COMPILE_DEFINITIONS
                            "REGOLITH_HAS_MPI=$<BOOL:${REGOLITH_HAS_MPI}>;OMPI_SKIP_MPICXX=1;MPICH_SKIP_MPICXX=1")
target_link_libraries(worldgen PRIVATE TBB::tbb OpenImageIO::OpenImageIO)
if(REGOLITH_WITH_OPENVDB)
  target_link_libraries(worldgen PRIVATE OpenVDB::openvdb)
  target_compile_definitions(worldgen PRIVATE REGOLITH_HAS_OPENVDB=1)
endif()
if(REGOLITH_WITH_ENGINE)
  # Rendering lives in its own TU so shader or engine changes do not recompile the CLI11 TU.
  target_sources(worldgen PRIVATE render_cmd.cpp report_cmd.cpp)
  target_compile_definitions(worldgen PRIVATE REGOLITH_HAS_ENGINE=1)
  target_link_libraries(worldgen PRIVATE regolith::engine OpenImageIO::OpenImageIO)
endif()
