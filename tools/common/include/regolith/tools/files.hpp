#pragma once
// Output files that never leave a partial result under their name: each is written under a
// temporary name in the destination's folder, checked, and renamed into place (rename is atomic
// on one file system). A failure removes the temporary file and throws regolith::Error.
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <string>
#include <vector>

namespace regolith::tools {

class PendingFile {
 public:
  // The temporary name keeps the destination's extension (image writers choose their format by
  // it). Refuses a destination that is a folder, or in a folder that does not exist.
  explicit PendingFile(std::filesystem::path destination);
  ~PendingFile();  // removes the temporary file unless commit() ran
  PendingFile(const PendingFile&) = delete;
  PendingFile& operator=(const PendingFile&) = delete;

  const std::filesystem::path& temp() const { return temp_; }
  const std::filesystem::path& destination() const { return dest_; }
  // Flushes the temporary file to disk, and renames it over the destination.
  void commit();

 private:
  std::filesystem::path dest_, temp_;
  bool done_ = false;
};

// Writes a text or binary file through `write(FILE*)` under a temporary name; a short write, a
// failed flush or close (a full disk, a file-size limit) throws and keeps the old file.
void writeFileAtomically(const std::filesystem::path& path, const std::function<void(std::FILE*)>& write);

}  // namespace regolith::tools
