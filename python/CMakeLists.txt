# The `regolith` Python module (pybind11, docs/python.md): the terrain library as NumPy arrays.
# Built where Python 3, NumPy and pybind11 are found; importable from the build tree with
# PYTHONPATH=build/python, installed to <prefix>/lib/python3/dist-packages.
pybind11_add_module(regolith_python MODULE regolith_module.cpp)
set_target_properties(regolith_python PROPERTIES OUTPUT_NAME regolith
  LIBRARY_OUTPUT_DIRECTORY ${CMAKE_CURRENT_BINARY_DIR}
  INSTALL_RPATH "$ORIGIN/../..")
target_link_libraries(regolith_python PRIVATE regolith::terrain regolith_tools_common regolith_warnings)
if(TARGET regolith::engine)
  target_link_libraries(regolith_python PRIVATE regolith::engine)
  target_compile_definitions(regolith_python PRIVATE REGOLITH_PY_ENGINE=1)
endif()
install(TARGETS regolith_python LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR}/python3/dist-packages)

if(REGOLITH_BUILD_TESTS)
  # The C++ side of the bit-for-bit comparison: the same queries through the C++ API, written raw.
  add_executable(python_oracle tests/oracle.cpp)
  target_link_libraries(python_oracle PRIVATE regolith::terrain regolith_warnings)
  # python/bench/bench_batch.py: the same batch of queries in C++ (prints; never asserts).
  add_executable(bench_batch_surface bench/batch_surface.cpp)
  target_link_libraries(bench_batch_surface PRIVATE regolith::terrain regolith_warnings)
  execute_process(COMMAND ${Python3_EXECUTABLE} -c "import pytest, numpy" RESULT_VARIABLE _no_pytest
                  OUTPUT_QUIET ERROR_QUIET)
  if(_no_pytest EQUAL 0)
    add_test(NAME python.module
             COMMAND ${CMAKE_COMMAND} -E env PYTHONPATH=${CMAKE_CURRENT_BINARY_DIR}
                     REGOLITH_PYTHON_ORACLE=$<TARGET_FILE:python_oracle>
                     REGOLITH_SOURCE_DIR=${PROJECT_SOURCE_DIR}
                     REGOLITH_WORLDGEN=$<$<TARGET_EXISTS:worldgen>:$<TARGET_FILE:worldgen>>
                     ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/tests)
    set_tests_properties(python.module PROPERTIES LABELS python TIMEOUT 300)
  else()
    message(STATUS "pytest or numpy missing for ${Python3_EXECUTABLE}: python.module is not registered "
                   "(apt-get install python3-pytest python3-numpy)")
  endif()
endif()
