// The ranks of one data-parallel training run and what they exchange, on libtorch's c10d:
// a TCPStore rendezvous at the master's address, then a ProcessGroupGloo. Every call but the
// accessors is collective: all ranks make it, in the same order. Torch stays in distributed.cc.
#pragma once

#include <cstdint>
#include <memory>
#include <stdexcept>
#include <string>

namespace higher {

struct RankOptions {
  int rank = 0;
  int world_size = 1;
  std::string master_host = "127.0.0.1";  // rank 0 listens here; the others connect to it
  int master_port = 29500;
  double timeout_s = 30;  // a collective that waits longer fails (a rank or the network is gone)
};

// A collective that failed: a rank ended, or the network between them broke. The message names
// the rank at the connection's other end and its address when Gloo's error gives the address
// (two ranks: the other one in any case).
struct RankError : std::runtime_error {
  using std::runtime_error::runtime_error;
};

class RankGroup {
 public:
  // The rendezvous: waits up to timeout_s for all world_size ranks. Throws RankError, one line,
  // when the master cannot be reached or rank 0 cannot listen on the port.
  explicit RankGroup(const RankOptions& options);
  ~RankGroup();
  RankGroup(const RankGroup&) = delete;
  RankGroup& operator=(const RankGroup&) = delete;

  int rank() const { return options_.rank; }
  int size() const { return options_.world_size; }
  // Seconds this rank spent in collectives so far, waiting for slower ranks included.
  double seconds() const { return seconds_; }

  // values[i] becomes the sum over ranks of values[i] (allreduce); every rank gets the same bits.
  void Sum(float* values, int64_t count);
  void Sum(double* values, int64_t count);
  // Bytes from one rank to another (both call it, with the same from and to).
  void Send(const std::string& bytes, int to);
  std::string Receive(int from);

 private:
  struct Impl;
  RankOptions options_;
  std::unique_ptr<Impl> impl_;
  double seconds_ = 0;
  // Runs a collective; turns c10d's and Gloo's errors into one RankError line saying what.
  template <typename Collective>
  void Run(const char* what, Collective collective);
};

// A loopback port no process listens on now (the kernel's pick), for a rendezvous on this machine.
// Throws RankError when there is none.
int FreeLoopbackPort();

// "HOST:PORT" into its parts; false when it is not one (port 1-65535).
bool ParseMasterAddress(const std::string& text, std::string* host, int* port);

}  // namespace higher
