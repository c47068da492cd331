add_executable(worldgen main.cpp)
target_link_libraries(worldgen PRIVATE regolith::terrain CLI11::CLI11 regolith_warnings)
