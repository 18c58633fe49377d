// A progress bar on stderr: redrawn in place on a terminal, plain lines (every 10%) otherwise.
#pragma once

#include <chrono>
#include <cstdint>
#include <string>

namespace higher {

class Progress {
 public:
  Progress(std::string label, int64_t total);
  // done out of total; `status` is appended (e.g. "success 0.42").
  void Update(int64_t done, const std::string& status = "");
  // Ends the bar's line at `done` (an interrupted run shows where it stopped, not 100%);
  // by default at the total.
  void Finish(const std::string& status = "", int64_t done = -1);

 private:
  std::string Line(int64_t done, const std::string& status) const;

  std::string label_;
  int64_t total_;
  bool terminal_;
  std::chrono::steady_clock::time_point start_;
  std::chrono::steady_clock::time_point last_draw_;
  int last_decile_ = -1;
  bool finished_ = false;
};

}  // namespace higher
