add_subdirectory(worldgen)
