#include "agent/learner.h"

#include <dlfcn.h>
#include <malloc.h>

#include <algorithm>
#include <cmath>
#include <functional>
#include <limits>
#include <mutex>
#include <sstream>
#include <stdexcept>

#include "agent/action_likelihood.h"
#include "agent/adam_in_one_pass.h"
#include "agent/polyak_average.h"
#include "agent/q_network.h"
#include "envs/goal.h"
#include "base/random_state.h"

namespace higher {

namespace {
// Blocks up to this size come from the heap and go back to it (not to the system) when freed.
constexpr int kHeapBlockLimit = 256 << 20;
}  // namespace

void UseOneComputeThread() {
  torch::set_num_threads(1);
  // OpenBLAS reads OPENBLAS_NUM_THREADS when it loads, before main: set it through its API.
  using SetThreads = void (*)(int);
  if (auto set = reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"))) set(1);
  // Keep freed tensors' memory in the heap: by default glibc maps each block above 128 KiB
  // afresh and unmaps it when freed, so every update paid page faults and zeroing for its
  // intermediate tensors (an update took 1.6x longer; docs/performance-history.md).
  mallopt(M_MMAP_THRESHOLD, kHeapBlockLimit);
  mallopt(M_TRIM_THRESHOLD, kHeapBlockLimit);
}

namespace {

// Floats in all of a network's parameters.
int64_t CountParameters(const QNetwork& network) {
  int64_t count = 0;
  for (const auto& parameter : network->parameters()) count += parameter.numel();
  return count;
}

// Makes every parameter of the network a view into `flat` (and, given `grads`, every gradient a
// view into it), keeping the parameters' values. Then Adam, gradient clipping, the target's
// Polyak average and copies are one operation on one tensor instead of one per parameter.
void BindToFlat(QNetwork& network, const torch::Tensor& flat, const torch::Tensor& grads) {
  torch::NoGradGuard no_grad;
  int64_t offset = 0;
  for (auto& parameter : network->parameters()) {
    const int64_t n = parameter.numel();
    const torch::Tensor place = flat.narrow(0, offset, n).view(parameter.sizes());
    place.copy_(parameter);
    parameter.set_data(place);
    if (grads.defined()) parameter.mutable_grad() = grads.narrow(0, offset, n).view(parameter.sizes());
    offset += n;
  }
}

// A copy of parameters as one flat tensor, in order.
torch::Tensor Flattened(const std::vector<torch::Tensor>& parameters) {
  std::vector<torch::Tensor> pieces;
  for (const auto& parameter : parameters) pieces.push_back(parameter.detach().reshape(-1));
  return torch::cat(pieces);
}

// Adam's state for the flat parameter vector, read from a checkpoint's optimizer archive, or
// null before the first update. `parameters` are the checkpoint's network's, `flat` the same as
// one tensor (Flattened). Checkpoints written before the parameters were flat hold one state per
// parameter: those are joined in the same order.
std::unique_ptr<torch::optim::OptimizerParamState> ReadAdamState(torch::serialize::InputArchive& archive,
                                                                 const std::vector<torch::Tensor>& parameters,
                                                                 const torch::Tensor& flat) {
  try {
    torch::optim::Adam flat_adam(std::vector<torch::Tensor>{flat});
    flat_adam.load(archive);
    auto found = flat_adam.state().find(ParameterKey(flat));
    return found == flat_adam.state().end() ? nullptr : std::move(found->second);
  } catch (const c10::Error&) {
    // not the flat layout: try the per-parameter one below
  }
  torch::optim::Adam per_parameter(parameters);
  per_parameter.load(archive);
  std::vector<torch::Tensor> exp_avg, exp_avg_sq;
  int64_t step = 0;
  for (const auto& parameter : parameters) {
    auto found = per_parameter.state().find(ParameterKey(parameter));
    if (found == per_parameter.state().end()) return nullptr;
    const auto& state = static_cast<const torch::optim::AdamParamState&>(*found->second);
    exp_avg.push_back(state.exp_avg().reshape(-1));
    exp_avg_sq.push_back(state.exp_avg_sq().reshape(-1));
    step = state.step();
  }
  auto joined = std::make_unique<torch::optim::AdamParamState>();
  joined->step(step);
  joined->exp_avg(torch::cat(exp_avg));
  joined->exp_avg_sq(torch::cat(exp_avg_sq));
  return joined;
}

}  // namespace

struct Learner::Impl {
  AgentConfig config;
  QNetworkShape shape;
  QNetwork online{nullptr}, target{nullptr};
  // Each network's parameters as one tensor (BindToFlat), and the online one's gradients.
  torch::Tensor online_flat, online_grads, target_flat;
  std::unique_ptr<torch::optim::Adam> optimizer;  // over online_flat
  int64_t updates = 0;
  // Networks the blocks kernel covers compute the update's loss and gradients with it; its
  // buffers are kept between updates.
  bool use_kernel = false;
  BlocksLayout layout;
  // The same layout for each block count (its slots and observation scale; the parameters are
  // the same for every count), indexed by count.
  std::vector<BlocksLayout> layouts;
  BlocksCode online_code, target_code;
  BlocksHead head, next_head, target_head;
  BlocksScratch scratch;
  std::vector<float> d_q;
  // Data-parallel: the sum of every rank's gradient (SumGradientsWith), and how many ranks.
  std::function<void(float*, int64_t)> sum_gradients;
  int ranks = 1;

  // The kernel's layout for rows of this observation size.
  const BlocksLayout& LayoutFor(int observation_size) const {
    return observation_size == layout.observation_size() ? layout : layouts.at(BlockCountOf(observation_size));
  }

  // What the update minimises (agent.loss).
  enum class Objective { kTd, kConservative, kCloning } objective = Objective::kTd;

  // The batch's double-DQN loss; its gradient into online_grads (which it zeroes first).
  UpdateStats TorchLossAndGradients(const Batch& batch);
  UpdateStats KernelLossAndGradients(const Batch& batch);
  // Adds the gradient of agent.loss's action-likelihood term to d_q (rows x actions, dLoss/dQ)
  // and returns the term: none for dqn, cql_weight x its batch mean for cql, its mean over the
  // imitable rows for bc.
  double AddOfflineTerm(const float* q, const Batch& batch, int num_actions, float* d_q) const {
    const int n = batch.size;
    if (objective == Objective::kConservative) {
      const double scale = config.cql_weight / n;
      return scale * AddActionLikelihoodTerm(q, n, num_actions, batch.actions.data(), nullptr, scale, d_q);
    }
    if (objective != Objective::kCloning) return 0;
    double imitable = 0;
    for (int b = 0; b < n; ++b) imitable += batch.imitable[b];
    if (imitable == 0) return 0;
    return AddActionLikelihoodTerm(q, n, num_actions, batch.actions.data(), batch.imitable.data(), 1.0 / imitable, d_q) /
           imitable;
  }
  // The target clip: the returns the rewards allow, [min(0, r)/(1-gamma), max(0, r)/(1-gamma)].
  double TargetLow() const {
    return std::min({0.0, config.success_reward, config.step_reward}) / (1.0 - config.gamma);
  }
  double TargetHigh() const {
    return std::max({0.0, config.success_reward, config.step_reward}) / (1.0 - config.gamma);
  }
};

Learner::Learner(const AgentConfig& config, int observation_size, int num_actions, int vocab_size,
                 int token_length, uint64_t seed, std::vector<int32_t> colour_tokens)
    : impl_(std::make_unique<Impl>()) {
  // The weights come from torch's global generator, seeded and drawn under its lock.
  const std::lock_guard<std::mutex> lock(TorchGeneratorLock());
  torch::manual_seed(seed);
  Impl& m = *impl_;
  m.config = config;
  m.shape = {observation_size, num_actions, vocab_size, token_length, std::move(colour_tokens)};
  m.online = QNetwork(config, m.shape);
  m.target = QNetwork(config, m.shape);
  const int64_t size = CountParameters(m.online);
  m.online_flat = torch::empty({size});
  m.online_grads = torch::zeros({size});
  m.online_flat.mutable_grad() = m.online_grads;
  m.target_flat = torch::empty({size});
  BindToFlat(m.online, m.online_flat, m.online_grads);
  // The target starts as a copy and never trains.
  BindToFlat(m.target, m.target_flat, {});
  m.target_flat.copy_(m.online_flat);
  for (auto& parameter : m.target->parameters()) parameter.set_requires_grad(false);
  m.optimizer = std::make_unique<torch::optim::Adam>(std::vector<torch::Tensor>{m.online_flat},
                                                     torch::optim::AdamOptions(config.learning_rate));
  m.use_kernel = m.online->KernelLayout(&m.layout);
  if (m.use_kernel) {
    m.layouts.assign(kMaxBlocks + 1, m.layout);
    for (int n = 1; n <= kMaxBlocks; ++n) {
      m.layouts[n].num_blocks = n;
      m.layouts[n].observation_scale = ObservationScale(ObservationSize(n), static_cast<float>(config.position_scale));
    }
  }
  m.objective = config.loss == "bc" ? Impl::Objective::kCloning
                : config.loss == "cql" ? Impl::Objective::kConservative
                                       : Impl::Objective::kTd;
}

Learner::~Learner() = default;

void Learner::SumGradientsWith(std::function<void(float*, int64_t)> sum, int ranks) {
  impl_->sum_gradients = std::move(sum);
  impl_->ranks = ranks;
}

int64_t Learner::updates() const { return impl_->updates; }
int Learner::num_actions() const { return impl_->shape.num_actions; }
int Learner::observation_size() const { return impl_->shape.observation_size; }

int Learner::ActionsFor(int observation_size) const {
  const Impl& m = *impl_;
  if (observation_size == m.shape.observation_size) return m.shape.num_actions;
  const int n = BlockCountOf(observation_size), own = BlockCountOf(m.shape.observation_size);
  if (m.config.state_net != "blocks" || n < 1 || n > kMaxBlocks || ObservationSize(n) != observation_size) {
    throw std::invalid_argument("the agent's network reads observations of " + std::to_string(m.shape.observation_size) +
                                " floats, not " + std::to_string(observation_size) +
                                (m.config.state_net == "blocks" ? "" : " (agent.state_net \"mlp\" reads one block count)"));
  }
  return m.shape.num_actions / own * n;
}

void Learner::QValues(const float* observations, const int32_t* tokens, const int32_t* lengths,
                      int n, int token_length, float* q, int observation_size) const {
  Impl& m = *impl_;  // forward() is not const in torch, though it changes nothing here
  if (observation_size == 0) observation_size = m.shape.observation_size;
  const int num_actions = ActionsFor(observation_size);
  if (m.use_kernel) {
    // Buffers of this call's own: evaluation may ask from several threads.
    BlocksCode code;
    BlocksHead head;
    const BlocksInput input{n, observations, tokens, lengths, token_length};
    const BlocksLayout& layout = m.LayoutFor(observation_size);
    BlocksEncode(layout, m.online_flat.data_ptr<float>(), input, &code);
    BlocksForward(layout, m.online_flat.data_ptr<float>(), input, code, &head);
    std::copy_n(head.q.data(), static_cast<size_t>(n) * num_actions, q);
    return;
  }
  torch::NoGradGuard no_grad;
  torch::Tensor length_tensor;
  const torch::Tensor token_tensor = InstructionTokens(tokens, lengths, n, token_length, &length_tensor);
  const torch::Tensor obs = torch::from_blob(const_cast<float*>(observations), {n, observation_size}, torch::kFloat32);
  const torch::Tensor values = m.online->forward(obs, token_tensor, length_tensor).contiguous();
  std::copy_n(values.data_ptr<float>(), static_cast<size_t>(n) * num_actions, q);
}

void Learner::GreedyActions(const float* observations, const int32_t* tokens, const int32_t* lengths,
                            int n, int token_length, int* actions, int observation_size) const {
  const int a = ActionsFor(observation_size == 0 ? impl_->shape.observation_size : observation_size);
  std::vector<float> q(static_cast<size_t>(n) * a);
  QValues(observations, tokens, lengths, n, token_length, q.data(), observation_size);
  for (int i = 0; i < n; ++i) {
    actions[i] = static_cast<int>(std::max_element(q.begin() + i * a, q.begin() + (i + 1) * a) - (q.begin() + i * a));
  }
}

void GreedyActionsByRow(const Learner& learner, const float* observations, int stride, const int* observation_sizes,
                        const int32_t* tokens, const int32_t* lengths, int n, int token_length, int* actions) {
  if (std::all_of(observation_sizes, observation_sizes + n, [&](int size) { return size == stride; })) {
    learner.GreedyActions(observations, tokens, lengths, n, token_length, actions, stride);
    return;
  }
  // Gather each count's rows, act on them together, and put their actions back.
  std::vector<int> sizes(observation_sizes, observation_sizes + n);
  std::sort(sizes.begin(), sizes.end());
  sizes.erase(std::unique(sizes.begin(), sizes.end()), sizes.end());
  std::vector<float> rows;
  std::vector<int32_t> row_tokens, row_lengths;
  std::vector<int> members, chosen;
  for (const int size : sizes) {
    rows.clear();
    row_tokens.clear();
    row_lengths.clear();
    members.clear();
    for (int i = 0; i < n; ++i) {
      if (observation_sizes[i] != size) continue;
      members.push_back(i);
      rows.insert(rows.end(), observations + static_cast<size_t>(i) * stride, observations + static_cast<size_t>(i) * stride + size);
      row_tokens.insert(row_tokens.end(), tokens + static_cast<size_t>(i) * token_length,
                        tokens + static_cast<size_t>(i + 1) * token_length);
      row_lengths.push_back(lengths[i]);
    }
    chosen.resize(members.size());
    learner.GreedyActions(rows.data(), row_tokens.data(), row_lengths.data(), static_cast<int>(members.size()),
                          token_length, chosen.data(), size);
    for (size_t j = 0; j < members.size(); ++j) actions[members[j]] = chosen[j];
  }
}

UpdateStats Learner::Update(const Batch& batch) {
  Impl& m = *impl_;
  const AgentConfig& c = m.config;
  UpdateStats stats = m.use_kernel ? m.KernelLossAndGradients(batch) : m.TorchLossAndGradients(batch);
  if (m.sum_gradients) {
    // Data-parallel: every rank steps with the mean gradient; a rank's non-finite one is sent
    // as NaN, so that all ranks skip the update together and their networks stay the same.
    if (!stats.finite) m.online_grads.fill_(std::numeric_limits<float>::quiet_NaN());
    m.sum_gradients(m.online_grads.data_ptr<float>(), m.online_grads.numel());
    m.online_grads.div_(m.ranks);
    stats.finite = stats.finite && torch::isfinite(m.online_grads).all().item<bool>();
  }
  if (!stats.finite) return stats;  // skipped: a non-finite step would poison every weight
  // The global norm clip, then Adam: each one pass over the flat gradient (adam_in_one_pass.h).
  const float clip = ClipFactor(m.online_grads.data_ptr<float>(), m.online_grads.numel(), c.grad_clip);
  StepAdamInOnePass(*m.optimizer, clip);
  ++m.updates;

  // Target network: Polyak average every update, or a hard copy every target_every.
  torch::NoGradGuard no_grad;
  if (c.target_update == TargetUpdate::kPolyak) {
    PolyakAverage(m.target_flat.numel(), m.online_flat.data_ptr<float>(), c.tau, m.target_flat.data_ptr<float>());
  } else if (m.updates % c.target_every == 0) {
    m.target_flat.copy_(m.online_flat);
  }
  return stats;
}

UpdateStats Learner::Impl::TorchLossAndGradients(const Batch& batch) {
  const AgentConfig& c = config;
  const int n = batch.size;
  torch::Tensor lengths;
  const torch::Tensor tokens = InstructionTokens(batch.tokens.data(), batch.lengths.data(), n, batch.token_length, &lengths);
  auto rows = [&](const std::vector<float>& data) {
    return torch::from_blob(const_cast<float*>(data.data()), {n, batch.observation_size}, torch::kFloat32);
  };
  const torch::Tensor obs = rows(batch.observations);
  const torch::Tensor next_obs = rows(batch.next_observations);
  const torch::Tensor actions = torch::from_blob(const_cast<int64_t*>(batch.actions.data()), {n, 1}, torch::kInt64);
  const torch::Tensor returns = torch::from_blob(const_cast<float*>(batch.returns.data()), {n}, torch::kFloat32);
  const torch::Tensor discounts = torch::from_blob(const_cast<float*>(batch.discounts.data()), {n}, torch::kFloat32);

  // Target: r + discount * Q_target(s', argmax_a Q_online(s', a)) (double DQN), clipped to the
  // returns the rewards allow, so Q stays bounded. Behaviour cloning has none.
  const InstructionCode codes = online->EncodeInstruction(tokens, lengths);
  const torch::Tensor all_q = online->Head(obs, codes);
  const torch::Tensor q = all_q.gather(1, actions).squeeze(1);
  torch::Tensor loss = torch::zeros({});
  if (objective != Objective::kCloning) {
    torch::Tensor target_q;
    {
      torch::NoGradGuard no_grad;
      const torch::Tensor next_target = target->forward(next_obs, tokens, lengths);
      torch::Tensor next_action;
      if (c.double_dqn) {
        next_action = online->Head(next_obs, codes.Detached()).argmax(1, true);
      } else {
        next_action = next_target.argmax(1, true);
      }
      target_q = returns + discounts * next_target.gather(1, next_action).squeeze(1);
      if (c.clip_target) target_q = target_q.clamp(TargetLow(), TargetHigh());
    }
    loss = torch::nn::functional::huber_loss(q, target_q, torch::nn::functional::HuberLossFuncOptions().delta(c.huber_delta));
  }
  // The action-likelihood term (cql, bc) through its gradient: sum(d_q * Q) has dLoss/dQ = d_q.
  double term = 0;
  torch::Tensor surrogate = torch::zeros({});
  if (objective != Objective::kTd) {
    const torch::Tensor values = all_q.detach().contiguous();
    const int num_actions = static_cast<int>(values.size(1));
    std::vector<float> d_q(static_cast<size_t>(n) * num_actions, 0.0f);
    term = AddOfflineTerm(values.data_ptr<float>(), batch, num_actions, d_q.data());
    surrogate = (all_q * torch::from_blob(d_q.data(), {n, num_actions}, torch::kFloat32).clone()).sum();
  }

  UpdateStats stats;
  stats.loss = static_cast<float>(loss.item<double>() + term);
  stats.mean_q = q.mean().item<float>();
  stats.finite = std::isfinite(stats.loss) && std::isfinite(stats.mean_q);
  if (!stats.finite) return stats;
  // The parameters' gradients accumulate into online_grads, in place.
  online_grads.zero_();
  (loss + surrogate).backward();
  return stats;
}

UpdateStats Learner::Impl::KernelLossAndGradients(const Batch& batch) {
  const AgentConfig& c = config;
  const BlocksLayout& batch_layout = LayoutFor(batch.observation_size);
  const int n = batch.size, num_actions = batch_layout.num_actions();
  const BlocksInput now{n, batch.observations.data(), batch.tokens.data(), batch.lengths.data(), batch.token_length};
  BlocksInput next = now;
  next.observations = batch.next_observations.data();
  const float* online_weights = online_flat.data_ptr<float>();
  const float* target_weights = target_flat.data_ptr<float>();

  // Target: as TorchLossAndGradients (behaviour cloning has none). The online network encodes
  // the instructions once for both of its forwards.
  const bool cloning = objective == Objective::kCloning;
  if (!cloning) {
    BlocksEncode(batch_layout, target_weights, next, &target_code);
    BlocksForward(batch_layout, target_weights, next, target_code, &target_head);
  }
  BlocksEncode(batch_layout, online_weights, now, &online_code);
  BlocksForward(batch_layout, online_weights, now, online_code, &head);
  const BlocksHead* chooser = &target_head;
  if (c.double_dqn && !cloning) {
    // A block keeps its colour from one state to the next, so the next state's slots read the
    // instruction as this state's did (BlocksForward checks that).
    BlocksForward(batch_layout, online_weights, next, online_code, &next_head, &head);
    chooser = &next_head;
  }

  // Huber loss of Q(s, a) against the target, and its gradient per row (not for bc).
  d_q.assign(static_cast<size_t>(n) * num_actions, 0.0f);
  const float delta = static_cast<float>(c.huber_delta);
  double loss = 0, sum_q = 0;
  for (int b = 0; b < n; ++b) {
    const int64_t action = batch.actions[b];
    if (action < 0 || action >= num_actions) {
      throw std::out_of_range("batch row " + std::to_string(b) + ": action " + std::to_string(action) +
                              " is outside 0.." + std::to_string(num_actions - 1));
    }
    const float q = head.q[static_cast<size_t>(b) * num_actions + action];
    sum_q += q;
    if (cloning) continue;
    const float* choice = chooser->q.data() + static_cast<size_t>(b) * num_actions;
    const int64_t next_action = std::max_element(choice, choice + num_actions) - choice;
    float target_q = batch.returns[b] + batch.discounts[b] * target_head.q[static_cast<size_t>(b) * num_actions + next_action];
    if (c.clip_target) {
      target_q = std::clamp(target_q, static_cast<float>(TargetLow()), static_cast<float>(TargetHigh()));
    }
    const float error = q - target_q;
    const float size = std::fabs(error);
    loss += size <= delta ? 0.5 * error * error : delta * (size - 0.5 * delta);
    d_q[static_cast<size_t>(b) * num_actions + action] = (size <= delta ? error : std::copysign(delta, error)) / n;
  }
  loss = loss / n + AddOfflineTerm(head.q.data(), batch, num_actions, d_q.data());
  UpdateStats stats;
  stats.loss = static_cast<float>(loss);
  stats.mean_q = static_cast<float>(sum_q / n);
  stats.finite = std::isfinite(stats.loss) && std::isfinite(stats.mean_q);
  if (!stats.finite) return stats;
  online_grads.zero_();
  BlocksBackward(batch_layout, online_weights, now, online_code, head, d_q.data(), &scratch, online_grads.data_ptr<float>());
  return stats;
}

UpdateStats Learner::LossAndGradient(const Batch& batch, std::vector<float>* gradient) {
  Impl& m = *impl_;
  const UpdateStats stats = m.use_kernel ? m.KernelLossAndGradients(batch) : m.TorchLossAndGradients(batch);
  gradient->assign(m.online_grads.data_ptr<float>(), m.online_grads.data_ptr<float>() + m.online_grads.numel());
  return stats;
}

void Learner::SetOnlineWeights(const std::vector<float>& weights) {
  Impl& m = *impl_;
  if (static_cast<int64_t>(weights.size()) != m.online_flat.numel()) {
    throw std::invalid_argument("SetOnlineWeights: " + std::to_string(weights.size()) + " values for " +
                                std::to_string(m.online_flat.numel()) + " parameters");
  }
  torch::NoGradGuard no_grad;
  std::copy(weights.begin(), weights.end(), m.online_flat.data_ptr<float>());
}

void Learner::CopyOnlineFrom(const Learner& other) {
  if (other.impl_->online_flat.sizes() != impl_->online_flat.sizes()) {
    throw std::logic_error("copying parameters between networks of other shapes");
  }
  torch::NoGradGuard no_grad;
  impl_->online_flat.copy_(other.impl_->online_flat);
}

std::vector<float> Learner::Weights() const {
  const Impl& m = *impl_;
  std::vector<float> weights(m.online_flat.data_ptr<float>(), m.online_flat.data_ptr<float>() + m.online_flat.numel());
  weights.insert(weights.end(), m.target_flat.data_ptr<float>(), m.target_flat.data_ptr<float>() + m.target_flat.numel());
  return weights;
}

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
    torch::serialize::InputArchive online_archive, target_archive, optimizer_archive;
    archive.read("online", online_archive);
    archive.read("target", target_archive);
    archive.read("optimizer", optimizer_archive);
    torch::Tensor updates;
    archive.read("updates", updates);

    // Read everything into fresh networks and a fresh optimizer first, so that a checkpoint
    // that does not fit leaves this learner as it was. torch replaces parameters whatever
    // their shape: check them, so a checkpoint of another network size is refused.
    QNetwork online(m.config, m.shape), target(m.config, m.shape);
    online->load(online_archive);
    target->load(target_archive);
    const auto expected = m.online->parameters();
    const auto online_parameters = online->parameters();
    const auto target_parameters = target->parameters();
    if (online_parameters.size() != expected.size() || target_parameters.size() != expected.size()) {
      throw std::runtime_error("checkpoint networks have other parameters than this config makes");
    }
    for (size_t i = 0; i < expected.size(); ++i) {
      if (online_parameters[i].sizes() != expected[i].sizes() || target_parameters[i].sizes() != expected[i].sizes()) {
        throw std::runtime_error("checkpoint networks have other shapes than this config makes (parameter " +
                                 std::to_string(i) + ")");
      }
    }
    const torch::Tensor online_flat = Flattened(online_parameters);
    std::unique_ptr<torch::optim::OptimizerParamState> adam_state =
        ReadAdamState(optimizer_archive, online_parameters, online_flat);

    // Take it all.
    torch::NoGradGuard no_grad;
    m.online_flat.copy_(online_flat);
    m.target_flat.copy_(Flattened(target_parameters));
    m.optimizer->state().clear();
    if (adam_state) m.optimizer->state()[ParameterKey(m.online_flat)] = std::move(adam_state);
    m.updates = updates.item<int64_t>();
  } catch (const c10::Error& e) {
    // torch's message has a C++ backtrace after its first line: keep the first line.
    const std::string what = e.what();
    throw std::runtime_error("checkpoint networks do not load: " + what.substr(0, what.find('\n')));
  }
}

}  // namespace higher
