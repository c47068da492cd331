#pragma once
// Progress of long work on stderr: a bar redrawn in place on a terminal, and plain lines (every
// few seconds) otherwise, so logs stay readable. Thread-safe: add() may be called from workers.
#include <atomic>
#include <chrono>
#include <cstddef>
#include <mutex>
#include <string>

namespace regolith::tools {

class Progress {
 public:
  // total 0: unknown (counts without a bar or an ETA). quiet: prints nothing.
  Progress(std::string tool, std::string what, std::size_t total, bool quiet = false);
  ~Progress();  // finishes the line if finish() did not run
  Progress(const Progress&) = delete;
  Progress& operator=(const Progress&) = delete;

  void add(std::size_t n = 1);
  void set(std::size_t done);
  void setTotal(std::size_t total);
  void setNote(const std::string& note);  // shown after the counts (e.g. "level 9")
  void finish();

 private:
  void maybePrint(bool force);
  std::string tool_, what_, note_;
  std::atomic<std::size_t> done_{0}, total_{0};
  bool quiet_, tty_, finished_ = false, printed_ = false;
  std::chrono::steady_clock::time_point start_, last_;
  std::mutex mu_;
};

}  // namespace regolith::tools
