add_subdirectory(worldgen)
if(REGOLITH_WITH_ENGINE)
  add_subdirectory(flythrough)
endif()
