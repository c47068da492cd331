# An outside project built against the installed Regolith package (CI builds it after
# `cmake --install`): proves find_package(regolith) and regolith::terrain work on their own.
cmake_minimum_required(VERSION 3.25)
project(regolith_consumer LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
find_package(regolith 0.1 CONFIG REQUIRED)
add_executable(consumer main.cpp)
target_link_libraries(consumer PRIVATE regolith::terrain)
if(TARGET regolith::engine)
  # The engine target is exported too; link it in a second program so both targets are proven.
  add_executable(consumer_engine engine_main.cpp)
  target_link_libraries(consumer_engine PRIVATE regolith::engine)
endif()
