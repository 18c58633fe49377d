#include "agent/learner.h"

#include <dlfcn.h>

#include <sstream>

#include "agent/q_network.h"

namespace higher {

void UseOneComputeThread() {
  torch::set_num_threads(1);
  // OpenBLAS reads OPENBLAS_NUM_THREADS when it loads, before main: set it through its API.
  using SetThreads = void (*)(int);
  if (auto set = reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"))) set(1);
}

namespace {

// Copies one network's parameters into another of the same shape.
void CopyParameters(QNetwork& from, QNetwork& to) {
  torch::NoGradGuard no_grad;
  const auto source = from->parameters();
  auto destination = to->parameters();
  if (source.size() != destination.size()) throw std::logic_error("copying parameters between networks of other shapes");
  for (size_t i = 0; i < source.size(); ++i) destination[i].copy_(source[i]);
}

}  // namespace

struct Learner::Impl {
  AgentConfig config;
  QNetworkShape shape;
  QNetwork online{nullptr}, target{nullptr};
  std::unique_ptr<torch::optim::Adam> optimizer;
  int64_t updates = 0;

  // Batch rows as tensors; tokens trimmed to the longest instruction in the batch.
  torch::Tensor Tokens(const int32_t* tokens, const int32_t* lengths, int n, int token_length,
                       torch::Tensor* length_tensor) const {
    int longest = 1;
    for (int i = 0; i < n; ++i) longest = std::max(longest, static_cast<int>(lengths[i]));
    longest = std::min(longest, token_length);
    *length_tensor = torch::from_blob(const_cast<int32_t*>(lengths), {n}, torch::kInt32).to(torch::kInt64);
    return torch::from_blob(const_cast<int32_t*>(tokens), {n, token_length}, torch::kInt32)
        .narrow(1, 0, longest)
        .to(torch::kInt64);
  }
};

Learner::Learner(const AgentConfig& config, int observation_size, int num_actions, int vocab_size,
                 int token_length, uint64_t seed, std::vector<int32_t> colour_tokens)
    : impl_(std::make_unique<Impl>()) {
  torch::manual_seed(seed);
  Impl& m = *impl_;
  m.config = config;
  m.shape = {observation_size, num_actions, vocab_size, token_length, std::move(colour_tokens)};
  m.online = QNetwork(config, m.shape);
  m.target = QNetwork(config, m.shape);
  // The target starts as a copy and never trains.
  CopyParameters(m.online, m.target);
  for (auto& parameter : m.target->parameters()) parameter.set_requires_grad(false);
  m.optimizer = std::make_unique<torch::optim::Adam>(m.online->parameters(),
                                                     torch::optim::AdamOptions(config.learning_rate));
}

Learner::~Learner() = default;

int64_t Learner::updates() const { return impl_->updates; }
int Learner::num_actions() const { return impl_->shape.num_actions; }
int Learner::observation_size() const { return impl_->shape.observation_size; }

void Learner::QValues(const float* observations, const int32_t* tokens, const int32_t* lengths,
                      int n, int token_length, float* q) const {
  torch::NoGradGuard no_grad;
  Impl& m = *impl_;  // forward() is not const in torch, though it changes nothing here
  torch::Tensor length_tensor;
  const torch::Tensor token_tensor = m.Tokens(tokens, lengths, n, token_length, &length_tensor);
  const torch::Tensor obs =
      torch::from_blob(const_cast<float*>(observations), {n, m.shape.observation_size}, torch::kFloat32);
  const torch::Tensor values = m.online->forward(obs, token_tensor, length_tensor).contiguous();
  std::copy_n(values.data_ptr<float>(), static_cast<size_t>(n) * m.shape.num_actions, q);
}

void Learner::GreedyActions(const float* observations, const int32_t* tokens, const int32_t* lengths,
                            int n, int token_length, int* actions) const {
  std::vector<float> q(static_cast<size_t>(n) * impl_->shape.num_actions);
  QValues(observations, tokens, lengths, n, token_length, q.data());
  const int a = impl_->shape.num_actions;
  for (int i = 0; i < n; ++i) {
    actions[i] = static_cast<int>(std::max_element(q.begin() + i * a, q.begin() + (i + 1) * a) - (q.begin() + i * a));
  }
}

UpdateStats Learner::Update(const Batch& batch) {
  Impl& m = *impl_;
  const AgentConfig& c = m.config;
  const int n = batch.size;
  torch::Tensor lengths;
  const torch::Tensor tokens = m.Tokens(batch.tokens.data(), batch.lengths.data(), n, batch.token_length, &lengths);
  auto rows = [&](const std::vector<float>& data) {
    return torch::from_blob(const_cast<float*>(data.data()), {n, batch.observation_size}, torch::kFloat32);
  };
  const torch::Tensor obs = rows(batch.observations);
  const torch::Tensor next_obs = rows(batch.next_observations);
  const torch::Tensor actions = torch::from_blob(const_cast<int64_t*>(batch.actions.data()), {n, 1}, torch::kInt64);
  const torch::Tensor returns = torch::from_blob(const_cast<float*>(batch.returns.data()), {n}, torch::kFloat32);
  const torch::Tensor discounts = torch::from_blob(const_cast<float*>(batch.discounts.data()), {n}, torch::kFloat32);

  // Target: r + discount * Q_target(s', argmax_a Q_online(s', a)) (double DQN), clipped to the
  // returns the rewards allow, [min(0, r)/(1-gamma), max(0, r)/(1-gamma)], so Q stays bounded.
  torch::Tensor target;
  const InstructionCode codes = m.online->EncodeInstruction(tokens, lengths);
  {
    torch::NoGradGuard no_grad;
    const torch::Tensor next_target = m.target->forward(next_obs, tokens, lengths);
    torch::Tensor next_action;
    if (c.double_dqn) {
      next_action = m.online->Head(next_obs, codes.Detached()).argmax(1, true);
    } else {
      next_action = next_target.argmax(1, true);
    }
    target = returns + discounts * next_target.gather(1, next_action).squeeze(1);
    if (c.clip_target) {
      const double low = std::min({0.0, c.success_reward, c.step_reward}) / (1.0 - c.gamma);
      const double high = std::max({0.0, c.success_reward, c.step_reward}) / (1.0 - c.gamma);
      target = target.clamp(low, high);
    }
  }
  const torch::Tensor q = m.online->Head(obs, codes).gather(1, actions).squeeze(1);
  const torch::Tensor loss = torch::nn::functional::huber_loss(
      q, target, torch::nn::functional::HuberLossFuncOptions().delta(c.huber_delta));

  UpdateStats stats;
  stats.loss = loss.item<float>();
  stats.mean_q = q.mean().item<float>();
  if (!std::isfinite(stats.loss) || !std::isfinite(stats.mean_q)) {
    stats.finite = false;  // skip: a non-finite step would poison every weight
    return stats;
  }
  m.optimizer->zero_grad();
  loss.backward();
  torch::nn::utils::clip_grad_norm_(m.online->parameters(), c.grad_clip);
  m.optimizer->step();
  ++m.updates;

  // Target network: Polyak average every update, or a hard copy every target_every.
  if (c.target_update == TargetUpdate::kPolyak) {
    torch::NoGradGuard no_grad;
    auto source = m.online->parameters();
    auto destination = m.target->parameters();
    for (size_t i = 0; i < source.size(); ++i) destination[i].mul_(1 - c.tau).add_(source[i], c.tau);
  } else if (m.updates % c.target_every == 0) {
    CopyParameters(m.online, m.target);
  }
  return stats;
}

void Learner::CopyOnlineFrom(const Learner& other) { CopyParameters(other.impl_->online, impl_->online); }

std::string Learner::Serialize() const {
  const Impl& m = *impl_;
  torch::serialize::OutputArchive archive;
  torch::serialize::OutputArchive online, target, optimizer;
  m.online->save(online);
  m.target->save(target);
  m.optimizer->save(optimizer);
  archive.write("online", online);
  archive.write("target", target);
  archive.write("optimizer", optimizer);
  archive.write("updates", torch::tensor(m.updates, torch::kInt64));
  std::ostringstream out;
  archive.save_to(out);
  return out.str();
}

void Learner::Deserialize(const std::string& bytes) {
  Impl& m = *impl_;
  try {
    std::istringstream in(bytes);
    torch::serialize::InputArchive archive;
    archive.load_from(in);
    torch::serialize::InputArchive online, target, optimizer;
    archive.read("online", online);
    archive.read("target", target);
    archive.read("optimizer", optimizer);
    // torch replaces parameters whatever their shape: check it, so a checkpoint of another
    // network size is refused instead of loaded.
    std::vector<std::vector<int64_t>> shapes;
    for (const auto& parameter : m.online->parameters()) shapes.push_back(parameter.sizes().vec());
    m.online->load(online);
    m.target->load(target);
    const auto online_parameters = m.online->parameters();
    const auto target_parameters = m.target->parameters();
    for (size_t i = 0; i < shapes.size(); ++i) {
      if (online_parameters[i].sizes().vec() != shapes[i] || target_parameters[i].sizes().vec() != shapes[i]) {
        throw std::runtime_error("checkpoint networks have other shapes than this config makes (parameter " +
                                 std::to_string(i) + ")");
      }
    }
    m.optimizer->load(optimizer);
    torch::Tensor updates;
    archive.read("updates", updates);
    m.updates = updates.item<int64_t>();
  } catch (const c10::Error& e) {
    // torch's message has a C++ backtrace after its first line: keep the first line.
    const std::string what = e.what();
    throw std::runtime_error("checkpoint networks do not load: " + what.substr(0, what.find('\n')));
  }
}

}  // namespace higher
