# libFuzzer targets (the `fuzz` preset: clang, ASan + UBSan), run briefly by CI with a fixed seed,
# a fixed number of inputs and a fixed corpus: the shipped worlds and the malformed ones for the
# world parser, encoded tiles (fuzz_tile_seeds) for the tile decoder. A crash, a leak, an
# allocation over 1 GiB or an exception other than regolith::Error fails the test.
if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
  message(FATAL_ERROR "REGOLITH_BUILD_FUZZERS needs clang (libFuzzer): use the fuzz preset")
endif()
foreach(_f fuzz_world fuzz_tile_decode)
  add_executable(${_f} ${_f}.cpp)
  target_link_libraries(${_f} PRIVATE regolith::terrain)
  target_link_options(${_f} PRIVATE -fsanitize=fuzzer)
endforeach()
add_executable(fuzz_tile_seeds fuzz_tile_seeds.cpp)
target_link_libraries(fuzz_tile_seeds PRIVATE regolith::terrain)

add_test(NAME fuzz.world_parser
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/run_fuzz.sh $<TARGET_FILE:fuzz_world> 20000 -
                 ${PROJECT_SOURCE_DIR}/worlds ${PROJECT_SOURCE_DIR}/tests/unit/bad_worlds)
add_test(NAME fuzz.tile_decoder
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/run_fuzz.sh $<TARGET_FILE:fuzz_tile_decode> 200000
                 $<TARGET_FILE:fuzz_tile_seeds>)
set_tests_properties(fuzz.world_parser fuzz.tile_decoder PROPERTIES LABELS fuzz TIMEOUT 600)
