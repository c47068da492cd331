#pragma once
// The GPU tier's shared Vulkan context (one per test binary), with a private XDG_RUNTIME_DIR
// when the environment has none (the validation layer and WSI want one).
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>

#include "regolith/engine/context.hpp"

inline const regolith::engine::Context& ctx() {
  static std::unique_ptr<regolith::engine::Context> c = [] {
    if (!std::getenv("XDG_RUNTIME_DIR")) {
      static std::string dir = "/tmp/regolith-gpu-test-xdg";
      std::filesystem::create_directories(dir);
      std::filesystem::permissions(dir, std::filesystem::perms::owner_all);
      setenv("XDG_RUNTIME_DIR", dir.c_str(), 1);
    }
    return std::make_unique<regolith::engine::Context>();
  }();
  return *c;
}
