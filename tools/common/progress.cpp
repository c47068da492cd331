#include "regolith/tools/progress.hpp"

#include <cstdio>

#include <unistd.h>

namespace regolith::tools {
namespace {
double since(std::chrono::steady_clock::time_point t) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t).count();
}
}  // namespace

Progress::Progress(std::string tool, std::string what, std::size_t total, bool quiet)
    : tool_(std::move(tool)), what_(std::move(what)), total_(total), quiet_(quiet),
      tty_(isatty(fileno(stderr)) == 1), start_(std::chrono::steady_clock::now()), last_(start_) {}

Progress::~Progress() { finish(); }

void Progress::add(std::size_t n) {
  done_ += n;
  maybePrint(false);
}
void Progress::set(std::size_t done) {
  done_ = done;
  maybePrint(false);
}
void Progress::setTotal(std::size_t total) { total_ = total; }
void Progress::setNote(const std::string& note) {
  std::lock_guard<std::mutex> lk(mu_);
  note_ = note;
}

void Progress::finish() {
  if (finished_) return;
  maybePrint(true);
  finished_ = true;
}

void Progress::maybePrint(bool final) {
  if (quiet_) return;
  std::unique_lock<std::mutex> lk(mu_, std::try_to_lock);
  if (!lk.owns_lock() && !final) return;  // another thread is printing
  if (!lk.owns_lock()) lk.lock();
  if (finished_) return;
  const double t = since(start_), dt = since(last_);
  // A terminal redraws 5 times a second; a log gets a line every 5 s. Work under a second prints
  // nothing, not even the final line.
  if (!final && (t < 1.0 || dt < (tty_ ? 0.2 : 5.0))) return;
  if (final && !printed_ && t < 1.0) return;
  last_ = std::chrono::steady_clock::now();
  printed_ = true;
  const std::size_t done = done_, total = total_;
  const double rate = t > 0 ? double(done) / t : 0.0;
  char counts[160];
  if (total > 0) {
    const double eta = rate > 0 ? double(total - std::min(done, total)) / rate : 0.0;
    const int e = int(eta + 0.5);
    std::snprintf(counts, sizeof counts, "%zu/%zu %5.1f%% %.0f s, ETA %d:%02d", done, total,
                  100.0 * double(done) / double(total), t, e / 60, e % 60);
  } else {
    std::snprintf(counts, sizeof counts, "%zu, %.0f s", done, t);
  }
  const std::string note = note_.empty() ? "" : " (" + note_ + ")";
  if (tty_) {
    constexpr int W = 24;
    std::string bar;
    if (total > 0) {
      const int fill = int(W * std::min(1.0, double(done) / double(total)));
      bar = "[" + std::string(fill, '#') + std::string(W - fill, '.') + "] ";
    }
    std::fprintf(stderr, "\r%s: %s %s%s%s\033[K%s", tool_.c_str(), what_.c_str(), bar.c_str(), counts,
                 note.c_str(), final ? "\n" : "");
  } else {
    std::fprintf(stderr, "%s: %s %s%s%s\n", tool_.c_str(), what_.c_str(), counts, note.c_str(),
                 final ? " done" : "");
  }
  std::fflush(stderr);
}

}  // namespace regolith::tools
