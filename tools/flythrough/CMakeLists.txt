# flythrough: the interactive application (owns GLFW and Dear ImGui; the engine only sees a
# VkSurfaceKHR and the Context's device/queue). Built only with the engine.
find_package(PkgConfig QUIET)
set(_imgui_found OFF)
if(PkgConfig_FOUND)
  pkg_check_modules(IMGUI QUIET IMPORTED_TARGET imgui)
  if(IMGUI_FOUND)
    set(_imgui_found ON)
  endif()
endif()
# Debian's libimgui-dev ships the core as libimgui.a; the GLFW and Vulkan backends come as
# sources under the doc folder and are compiled here.
set(_imgui_backends /usr/share/doc/libimgui-dev/examples/backends)
if(NOT _imgui_found OR NOT EXISTS ${_imgui_backends}/imgui_impl_vulkan.cpp)
  message(STATUS "flythrough: not built (needs libimgui-dev: scripts/setup.sh installs it)")
  return()
endif()

add_library(flythrough_imgui STATIC
  ${_imgui_backends}/imgui_impl_glfw.cpp
  ${_imgui_backends}/imgui_impl_vulkan.cpp)
target_include_directories(flythrough_imgui PUBLIC /usr/include/imgui /usr/include/imgui/backends)
target_link_libraries(flythrough_imgui PUBLIC PkgConfig::IMGUI glfw Vulkan::Vulkan)
target_compile_options(flythrough_imgui PRIVATE -w)

add_executable(flythrough
  main.cpp
  fly_app.cpp
  fly_camera.cpp
  camera_path.cpp
  benchmark.cpp)
target_link_libraries(flythrough PRIVATE regolith::engine regolith_tools_common flythrough_imgui OpenImageIO::OpenImageIO
                                         CLI11::CLI11 regolith_warnings)
