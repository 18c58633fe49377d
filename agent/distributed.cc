#include "agent/distributed.h"

#include <glog/logging.h>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>
#include <torch/torch.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <cerrno>
#include <charconv>
#include <cstring>
#include <chrono>
#include <vector>

namespace higher {

namespace {

// c10d's message without its C++ backtrace, on one line.
std::string FirstLine(const std::exception& e) {
  const auto* c10_error = dynamic_cast<const c10::Error*>(&e);
  std::string text = c10_error != nullptr ? c10_error->what_without_backtrace() : e.what();
  const size_t end = text.find('\n');
  if (end != std::string::npos) text.resize(end);
  return text;
}

// Tags of the two messages a Send makes: the length, then the bytes.
constexpr int kLengthTag = 1, kBytesTag = 2;

}  // namespace

struct RankGroup::Impl {
  c10::intrusive_ptr<c10d::TCPStore> store;
  c10::intrusive_ptr<c10d::ProcessGroupGloo> group;
};

RankGroup::RankGroup(const RankOptions& options) : options_(options), impl_(std::make_unique<Impl>()) {
  // c10d logs its retries and failures through glog on stderr; the errors below say them in one line.
  FLAGS_minloglevel = google::GLOG_FATAL;
  const std::string master = options.master_host + ":" + std::to_string(options.master_port);
  const auto timeout = std::chrono::milliseconds(static_cast<int64_t>(options.timeout_s * 1000));

  // The store: rank 0 serves it and waits for every rank to connect.
  c10d::TCPStoreOptions store_options;
  store_options.port = static_cast<uint16_t>(options.master_port);
  store_options.isServer = options.rank == 0;
  store_options.numWorkers = options.world_size;
  store_options.waitWorkers = true;
  store_options.timeout = timeout;
  try {
    impl_->store = c10::make_intrusive<c10d::TCPStore>(options.master_host, store_options);
  } catch (const std::exception& e) {
    if (options.rank == 0) {
      throw RankError("rank 0 cannot serve the rendezvous on " + master + " (port in use, or not this machine's address?), " +
                      "or not all " + std::to_string(options.world_size) + " ranks joined within " +
                      std::to_string(static_cast<int>(options.timeout_s)) + " s: " + FirstLine(e));
    }
    throw RankError("rank " + std::to_string(options.rank) + " cannot reach the master at " + master + " within " +
                    std::to_string(static_cast<int>(options.timeout_s)) + " s (is rank 0 started, and the port open?): " +
                    FirstLine(e));
  }

  // The process group, on the interface that reaches the master.
  auto group_options = c10d::ProcessGroupGloo::Options::create(timeout);
  try {
    group_options->devices.push_back(c10d::ProcessGroupGloo::createDeviceForHostname(options.master_host));
    group_options->threads = 1;
    impl_->group = c10::make_intrusive<c10d::ProcessGroupGloo>(impl_->store, options.rank, options.world_size, group_options);
  } catch (const std::exception& e) {
    throw RankError("rank " + std::to_string(options.rank) + ": the ranks found each other at " + master +
                    " but could not connect: " + FirstLine(e));
  }
}

RankGroup::~RankGroup() = default;

template <typename Collective>
void RankGroup::Run(const char* what, Collective collective) {
  try {
    collective();
  } catch (const std::exception& e) {
    const std::string other = options_.world_size == 2 ? "rank " + std::to_string(1 - options_.rank) : "another rank";
    throw RankError("rank " + std::to_string(options_.rank) + ": " + what + " failed: " + other +
                    " ended or the network broke (no answer within " + std::to_string(static_cast<int>(options_.timeout_s)) +
                    " s or a closed connection): " + FirstLine(e));
  }
}

void RankGroup::Sum(float* values, int64_t count) {
  Run("summing across ranks", [&] {
    std::vector<at::Tensor> tensors = {torch::from_blob(values, {count}, torch::kFloat32)};
    impl_->group->allreduce(tensors)->wait();
  });
}

void RankGroup::Sum(double* values, int64_t count) {
  Run("summing across ranks", [&] {
    std::vector<at::Tensor> tensors = {torch::from_blob(values, {count}, torch::kFloat64)};
    impl_->group->allreduce(tensors)->wait();
  });
}

void RankGroup::Send(const std::string& bytes, int to) {
  Run("sending to a rank", [&] {
    int64_t length = static_cast<int64_t>(bytes.size());
    std::vector<at::Tensor> header = {torch::from_blob(&length, {1}, torch::kInt64)};
    impl_->group->send(header, to, kLengthTag)->wait();
    if (length == 0) return;
    std::vector<at::Tensor> body = {torch::from_blob(const_cast<char*>(bytes.data()), {length}, torch::kUInt8)};
    impl_->group->send(body, to, kBytesTag)->wait();
  });
}

std::string RankGroup::Receive(int from) {
  std::string bytes;
  Run("receiving from a rank", [&] {
    int64_t length = 0;
    std::vector<at::Tensor> header = {torch::from_blob(&length, {1}, torch::kInt64)};
    impl_->group->recv(header, from, kLengthTag)->wait();
    bytes.resize(static_cast<size_t>(length));
    if (length == 0) return;
    std::vector<at::Tensor> body = {torch::from_blob(bytes.data(), {length}, torch::kUInt8)};
    impl_->group->recv(body, from, kBytesTag)->wait();
  });
  return bytes;
}

int FreeLoopbackPort() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t length = sizeof(address);
  const bool bound = fd >= 0 && bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) == 0 &&
                     getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length) == 0;
  const int error = errno;
  if (fd >= 0) close(fd);
  if (!bound) throw RankError(std::string("no free loopback port: ") + std::strerror(error));
  return ntohs(address.sin_port);
}

bool ParseMasterAddress(const std::string& text, std::string* host, int* port) {
  const size_t colon = text.rfind(':');
  if (colon == std::string::npos || colon == 0 || colon + 1 == text.size()) return false;
  int value = 0;
  const char* first = text.data() + colon + 1;
  const char* last = text.data() + text.size();
  const auto [end, error] = std::from_chars(first, last, value);
  if (error != std::errc() || end != last || value < 1 || value > 65535) return false;
  *host = text.substr(0, colon);
  *port = value;
  return true;
}

}  // namespace higher
