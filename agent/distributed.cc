#include "agent/distributed.h"

#include <gloo/allreduce_ring.h>
#include <gloo/allreduce_ring_chunked.h>
#include <gloo/rendezvous/context.h>
#include <gloo/rendezvous/store.h>
#include <glog/logging.h>
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>
#include <torch/torch.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <chrono>
#include <condition_variable>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <map>
#include <mutex>
#include <string>
#include <thread>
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

// Gloo's own rendezvous, over the c10d store, under a prefix of its own.
class StoreForGloo : public gloo::rendezvous::Store {
 public:
  StoreForGloo(c10::intrusive_ptr<c10d::Store> store, std::string prefix) : store_(std::move(store)), prefix_(std::move(prefix)) {}
  void set(const std::string& key, const std::vector<char>& data) override {
    store_->set(prefix_ + key, std::vector<uint8_t>(data.begin(), data.end()));
  }
  std::vector<char> get(const std::string& key) override {
    const std::vector<uint8_t> data = store_->get(prefix_ + key);
    return std::vector<char>(data.begin(), data.end());
  }
  void wait(const std::vector<std::string>& keys) override { store_->wait(Prefixed(keys)); }
  void wait(const std::vector<std::string>& keys, const std::chrono::milliseconds& timeout) override {
    store_->wait(Prefixed(keys), timeout);
  }

 private:
  std::vector<std::string> Prefixed(const std::vector<std::string>& keys) const {
    std::vector<std::string> prefixed;
    for (const std::string& key : keys) prefixed.push_back(prefix_ + key);
    return prefixed;
  }
  c10::intrusive_ptr<c10d::Store> store_;
  std::string prefix_;
};

// The network device the ranks meet on: loopback for a master on this machine; else the
// interface GLOO_SOCKET_IFNAME names (as torch reads it), or the one this machine's hostname has.
std::shared_ptr<gloo::transport::Device> MeetingDevice(const std::string& master_host) {
  if (master_host == "localhost" || master_host.rfind("127.", 0) == 0) {
    return c10d::ProcessGroupGloo::createDeviceForHostname("127.0.0.1");
  }
  if (const char* interface = std::getenv("GLOO_SOCKET_IFNAME")) {
    return c10d::ProcessGroupGloo::createDeviceForInterface(interface);
  }
  return c10d::ProcessGroupGloo::createDefaultDevice();
}

// Every rank's host address as Gloo's errors print it ("[10.0.0.2]"), rank by rank: each rank puts
// its own in the store and reads the others'. (Each of this Gloo's pairs listens on a port of its
// own, so only the host part names a rank.)
std::vector<std::string> ShareAddresses(c10d::Store& store, gloo::rendezvous::Context& context, int rank, int world_size) {
  if (world_size < 2) return {};
  std::string own = context.getPair(rank == 0 ? 1 : 0)->address().str();
  own.resize(std::min(own.size(), own.find(']') + 1));
  store.set("address/" + std::to_string(rank), std::vector<uint8_t>(own.begin(), own.end()));
  std::vector<std::string> addresses;
  for (int other = 0; other < world_size; ++other) {
    const std::vector<uint8_t> bytes = store.get("address/" + std::to_string(other));
    addresses.emplace_back(bytes.begin(), bytes.end());
  }
  return addresses;
}

// The peer of a failed connection, from the host address in Gloo's error: "rank 2 at
// [10.0.0.3]" when that rank alone has it (not on one machine's loopback); else, with two ranks,
// the other one; else "another rank".
std::string PeerInError(const std::string& error, const std::vector<std::string>& addresses, int rank) {
  int found = -1, matches = 0;
  for (size_t other = 0; other < addresses.size(); ++other) {
    if (!addresses[other].empty() && error.find(addresses[other]) != std::string::npos) {
      found = static_cast<int>(other);
      ++matches;
    }
  }
  if (matches == 1 && found != rank) return "rank " + std::to_string(found) + " at " + addresses[static_cast<size_t>(found)];
  if (addresses.size() == 2) return "rank " + std::to_string(1 - rank);
  return "another rank";
}

}  // namespace

struct RankGroup::Impl {
  c10::intrusive_ptr<c10d::TCPStore> store;
  c10::intrusive_ptr<c10d::ProcessGroupGloo> group;
  // The sums (gradients every update, flags every round): Gloo's ring on pairs in synchronous
  // mode, run on the calling thread. ProcessGroupGloo hands each collective to a worker thread,
  // and on two busy cores those hand-offs cost 3x the sum itself (docs/distributed.md). One ring
  // per type and size, over a buffer of its own; rings are made in the same order on every rank,
  // at the first sum of each size. ProcessGroupGloo carries the byte messages.
  std::shared_ptr<gloo::rendezvous::Context> sync_context;
  // Each rank's host address ("[IP]", as Gloo's errors print a peer), so a broken connection is
  // named by the rank at its other end.
  std::vector<std::string> addresses;
  template <typename T>
  struct Ring {
    std::vector<T> buffer;
    std::unique_ptr<gloo::Algorithm> ring;
  };
  std::map<int64_t, Ring<float>> float_rings;
  std::map<int64_t, Ring<double>> double_rings;

  // values summed in place over the ranks, on the ring of their size.
  template <typename T>
  void SumOnRing(std::map<int64_t, Ring<T>>* rings, T* values, int64_t count) {
    Ring<T>& ring = (*rings)[count];
    if (ring.ring == nullptr) {
      ring.buffer.resize(static_cast<size_t>(count));
      const std::vector<T*> buffers = {ring.buffer.data()};
      // Two ranks: the plain ring, one exchange of the whole message, and a + b is b + a to the
      // bit. From three on, the plain ring adds in another order on every rank, so their sums
      // differ in the last bits and the networks drift apart; the chunked ring reduces each
      // chunk once, along one path, and then copies it to every rank.
      if (sync_context->size == 2) {
        ring.ring = std::make_unique<gloo::AllreduceRing<T>>(sync_context, buffers, static_cast<int>(count));
      } else {
        ring.ring = std::make_unique<gloo::AllreduceRingChunked<T>>(sync_context, buffers, static_cast<int>(count));
      }
    }
    std::copy(values, values + count, ring.buffer.begin());
    ring.ring->run();
    std::copy(ring.buffer.begin(), ring.buffer.end(), values);
  }
};

namespace {

// Ends the process with a one-line error when the rendezvous outlasts its time: a master that
// accepts connections but never answers leaves c10d waiting past every timeout it was given
// (#37: the rank hung). Nothing is written before the rendezvous, so nothing is lost.
class RendezvousWatchdog {
 public:
  RendezvousWatchdog(double seconds, std::string message) : thread_([this, seconds, message] {
    std::unique_lock<std::mutex> lock(mutex_);
    if (!done_cv_.wait_for(lock, std::chrono::duration<double>(seconds), [this] { return done_; })) {
      std::fprintf(stderr, "higher: error: %s\n", message.c_str());
      std::fflush(stderr);
      std::_Exit(1);
    }
  }) {}
  ~RendezvousWatchdog() {
    {
      const std::lock_guard<std::mutex> lock(mutex_);
      done_ = true;
    }
    done_cv_.notify_one();
    thread_.join();
  }

 private:
  std::mutex mutex_;
  std::condition_variable done_cv_;
  bool done_ = false;
  std::thread thread_;  // last: it starts once the members it uses exist
};

}  // namespace

RankGroup::RankGroup(const RankOptions& options) : options_(options), impl_(std::make_unique<Impl>()) {
  // c10d logs its retries and failures through glog on stderr; the errors below say them in one line.
  FLAGS_minloglevel = google::GLOG_FATAL;
  const std::string master = options.master_host + ":" + std::to_string(options.master_port);
  const auto timeout = std::chrono::milliseconds(static_cast<int64_t>(options.timeout_s * 1000));
  // The store's wait and the mesh's each have the timeout; past both, and a margin, it is a hang.
  const RendezvousWatchdog watchdog(
      2 * options.timeout_s + 5,
      "rank " + std::to_string(options.rank) + ": the rendezvous at " + master + " did not finish within " +
          std::to_string(static_cast<int>(2 * options.timeout_s + 5)) +
          " s (something at that address accepts connections but does not answer: is it rank 0 of this run?)");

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
    std::shared_ptr<gloo::transport::Device> device = MeetingDevice(options.master_host);
    group_options->devices.push_back(device);
    group_options->threads = 1;
    impl_->group = c10::make_intrusive<c10d::ProcessGroupGloo>(impl_->store, options.rank, options.world_size, group_options);
    StoreForGloo gloo_store(impl_->store, "sync/");
    impl_->sync_context = std::make_shared<gloo::rendezvous::Context>(options.rank, options.world_size);
    impl_->sync_context->setTimeout(timeout);
    impl_->sync_context->connectFullMesh(gloo_store, device);
    for (int other = 0; other < options.world_size; ++other) {
      if (other != options.rank) impl_->sync_context->getPair(other)->setSync(/*sync=*/true, /*busyPoll=*/false);
    }
    impl_->addresses = ShareAddresses(*impl_->store, *impl_->sync_context, options.rank, options.world_size);
  } catch (const std::exception& e) {
    throw RankError("rank " + std::to_string(options.rank) + ": the ranks found each other at " + master +
                    " but could not connect: " + FirstLine(e));
  }
}

RankGroup::~RankGroup() = default;

template <typename Collective>
void RankGroup::Run(const char* what, Collective collective) {
  const auto start = std::chrono::steady_clock::now();
  try {
    collective();
    seconds_ += std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  } catch (const std::exception& e) {
    const std::string error = FirstLine(e);
    throw RankError("rank " + std::to_string(options_.rank) + ": " + what + " failed: " +
                    PeerInError(error, impl_->addresses, options_.rank) + " ended or the network broke (no answer within " +
                    std::to_string(static_cast<int>(options_.timeout_s)) + " s or a closed connection): " + error);
  }
}

void RankGroup::Sum(float* values, int64_t count) {
  Run("summing across ranks", [&] { impl_->SumOnRing(&impl_->float_rings, values, count); });
}

void RankGroup::Sum(double* values, int64_t count) {
  Run("summing across ranks", [&] { impl_->SumOnRing(&impl_->double_rings, values, count); });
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
