#include "regolith/tools/files.hpp"

#include <atomic>
#include <cerrno>
#include <cstring>
#include <system_error>

#include <fcntl.h>
#include <unistd.h>

#include "regolith/terrain/error.hpp"

namespace regolith::tools {
namespace fs = std::filesystem;

PendingFile::PendingFile(fs::path destination) : dest_(std::move(destination)) {
  std::error_code ec;
  if (dest_.empty()) throw Error("an output path is required");
  if (fs::is_directory(dest_, ec)) throw Error(dest_.string() + ": is a folder, not a file to write");
  const fs::path dir = dest_.has_parent_path() ? dest_.parent_path() : fs::path(".");
  if (!fs::is_directory(dir, ec)) throw Error(dest_.string() + ": the folder " + dir.string() + " does not exist");
  static std::atomic<unsigned> counter{0};
  temp_ = dir / ("." + dest_.stem().string() + ".partial-" + std::to_string(::getpid()) + "-" +
                 std::to_string(counter++) + dest_.extension().string());
}

PendingFile::~PendingFile() {
  if (done_) return;
  std::error_code ec;
  fs::remove(temp_, ec);
}

void PendingFile::commit() {
  // fsync the data before the rename, so that a crash cannot leave a renamed but empty file.
  const int fd = ::open(temp_.c_str(), O_RDONLY);
  if (fd < 0) throw Error(dest_.string() + ": the written file vanished before it was renamed");
  const bool synced = ::fsync(fd) == 0;
  const int err = errno;
  ::close(fd);
  if (!synced) throw Error(dest_.string() + ": write failed: " + std::strerror(err));
  std::error_code ec;
  fs::rename(temp_, dest_, ec);
  if (ec) throw Error(dest_.string() + ": cannot rename the finished file into place: " + ec.message());
  done_ = true;
}

void writeFileAtomically(const fs::path& path, const std::function<void(std::FILE*)>& write) {
  PendingFile pf(path);
  std::FILE* f = std::fopen(pf.temp().c_str(), "wb");
  if (!f) throw Error(path.string() + ": cannot open for writing: " + std::strerror(errno));
  try {
    write(f);
  } catch (...) {
    std::fclose(f);
    throw;
  }
  const bool bad = std::ferror(f) != 0 || std::fflush(f) != 0;
  const int err = errno;
  if (std::fclose(f) != 0 || bad)
    throw Error(path.string() + ": write failed: " + std::strerror(bad ? err : errno) + " (disk full or over a file-size limit?)");
  pf.commit();
}

}  // namespace regolith::tools
