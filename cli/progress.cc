#include "cli/progress.h"

#include <unistd.h>

#include <algorithm>
#include <cstdio>

namespace higher {
namespace {

constexpr int kBarWidth = 30;
constexpr double kRedrawSeconds = 0.1;  // a terminal is redrawn at most 10 times a second

std::string Duration(double seconds) {
  char text[32];
  if (seconds < 60) {
    std::snprintf(text, sizeof(text), "%.0fs", seconds);
  } else {
    std::snprintf(text, sizeof(text), "%dm%02ds", static_cast<int>(seconds) / 60, static_cast<int>(seconds) % 60);
  }
  return text;
}

}  // namespace

Progress::Progress(std::string label, int64_t total)
    : label_(std::move(label)),
      total_(total > 0 ? total : 1),
      terminal_(isatty(STDERR_FILENO) == 1),
      start_(std::chrono::steady_clock::now()),
      last_draw_(start_ - std::chrono::seconds(1)) {}

std::string Progress::Line(int64_t done, const std::string& status) const {
  const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
  // A run may end a little past its total (whole vector steps): the bar stops at 100% and the
  // ETA at 0 (#37: 102% with "ETA -0s").
  const double fraction = std::min(1.0, static_cast<double>(done) / total_);
  const double rate = elapsed > 0 ? done / elapsed : 0;
  const double eta = rate > 0 ? std::max<double>(0, static_cast<double>(total_ - done)) / rate : 0;
  std::string bar;
  if (terminal_) {
    const int filled = static_cast<int>(fraction * kBarWidth);
    bar = "[" + std::string(filled, '#') + std::string(kBarWidth - filled, '.') + "] ";
  }
  char numbers[160];
  std::snprintf(numbers, sizeof(numbers), "%3.0f%% %lld/%lld  %.0f/s  elapsed %s  ETA %s", 100 * fraction,
                static_cast<long long>(done), static_cast<long long>(total_), rate, Duration(elapsed).c_str(),
                Duration(eta).c_str());
  return label_ + " " + bar + numbers + (status.empty() ? "" : "  " + status);
}

void Progress::Update(int64_t done, const std::string& status) {
  const auto now = std::chrono::steady_clock::now();
  if (terminal_) {
    if (std::chrono::duration<double>(now - last_draw_).count() < kRedrawSeconds) return;
    last_draw_ = now;
    std::fprintf(stderr, "\r%s\033[K", Line(done, status).c_str());
  } else {
    const int decile = static_cast<int>(10 * done / total_);
    if (decile == last_decile_) return;
    last_decile_ = decile;
    std::fprintf(stderr, "%s\n", Line(done, status).c_str());
  }
  std::fflush(stderr);
}

void Progress::Finish(const std::string& status, int64_t done) {
  if (finished_) return;
  finished_ = true;
  if (done < 0) done = total_;
  if (terminal_) {
    std::fprintf(stderr, "\r%s\033[K\n", Line(done, status).c_str());
  } else if (last_decile_ != static_cast<int>(10 * std::min(done, total_) / total_)) {
    std::fprintf(stderr, "%s\n", Line(done, status).c_str());
  }
  std::fflush(stderr);
}

}  // namespace higher
