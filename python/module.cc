// The extension `higher._higher`: the block world, its oracle, tokenizer, generator, trained
// agents and datasets over numpy arrays. higher/__init__.py builds the Gymnasium-style API on
// it. Each entry point checks its arrays' shapes and dtypes and raises ValueError naming the
// argument; long C++ work (a vector step, a batch of actions) runs without the GIL.
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cmath>
#include <memory>
#include <random>
#include <stdexcept>
#include <string>
#include <vector>

#include "agent/trained_agent.h"
#include "base/json_fields.h"
#include "base/text_util.h"
#include "cli/config_file.h"
#include "data/records.h"
#include "envs/block_world.h"
#include "envs/language.h"
#include "envs/render.h"
#include "envs/vec_env.h"
#include "instruction_gen/offline.h"

namespace py = pybind11;

namespace higher {
namespace {

using FloatArray = py::array_t<float, py::array::c_style | py::array::forcecast>;
using IdArray = py::array_t<int32_t, py::array::c_style | py::array::forcecast>;

// An array of `rows` x `width` (rows 0: one row, 1-d) or a ValueError naming it.
const float* Rows(const FloatArray& array, int width, const char* name, int* rows) {
  const bool one = array.ndim() == 1 && array.shape(0) == width;
  const bool batch = array.ndim() == 2 && array.shape(1) == width;
  if (!one && !batch) {
    throw py::value_error(std::string(name) + ": expected an array of " + std::to_string(width) +
                          " floats or of N rows of them, got shape " + std::string(py::str(py::tuple(py::cast(
                              std::vector<py::ssize_t>(array.shape(), array.shape() + array.ndim()))))));
  }
  *rows = one ? 1 : static_cast<int>(array.shape(0));
  return array.data();
}

const int32_t* IdRows(const IdArray& array, int width, const char* name, int rows) {
  const bool one = rows == 1 && array.ndim() == 1 && array.shape(0) == width;
  const bool batch = array.ndim() == 2 && array.shape(0) == rows && array.shape(1) == width;
  if (!one && !batch) {
    throw py::value_error(std::string(name) + ": expected " + std::to_string(rows) + " rows of " + std::to_string(width) +
                          " token ids (the tokenizer's max_length), padded with 0");
  }
  return array.data();
}

// Every id of n rows within the vocabulary, or a ValueError naming the first that is not.
void CheckIds(const int32_t* ids, size_t n, int vocab_size, const char* name) {
  for (size_t i = 0; i < n; ++i) {
    if (ids[i] < 0 || ids[i] >= vocab_size) {
      throw py::value_error(std::string(name) + ": id " + std::to_string(ids[i]) + " at position " + std::to_string(i) +
                            " is outside the tokenizer's 0.." + std::to_string(vocab_size - 1));
    }
  }
}

// Ids before the padding (BOS ... EOS).
int IdCount(const int32_t* ids, int width) {
  int count = 0;
  while (count < width && ids[count] != 0) ++count;
  return count;
}

// The oracle's view of an observation, or a ValueError saying what is wrong with it.
WorldState StateOf(const float* observation, int num_blocks, const char* name) {
  WorldState state;
  const std::string problem = DecodeObservation(observation, num_blocks, &state);
  if (!problem.empty()) throw py::value_error(std::string(name) + ": " + problem);
  return state;
}

// A parsed instruction, or a ValueError with the CLI's message.
Goal ParsedGoal(const std::string& instruction) {
  const ParseResult parsed = Parse(instruction);
  if (!parsed.ok) throw py::value_error("cannot parse " + Quoted(instruction) + ": " + parsed.error.message);
  return parsed.goal;
}

// A fresh numpy array of n values (what BlockWorld returns, so nothing aliases its buffers).
template <typename T>
py::array_t<T> Copy(const T* data, int n) {
  py::array_t<T> out(n);
  std::copy_n(data, n, out.mutable_data());
  return out;
}

// The world and tokenizer of a config file (with --set overrides and --blocks) or of a run.
struct WorldSpec {
  EnvConfig env;
  std::shared_ptr<const Tokenizer> tokenizer;
};

WorldSpec SpecFor(const std::string& config_path, const std::vector<std::string>& overrides, int blocks,
                  const std::string& run) {
  WorldSpec spec;
  if (!run.empty()) {
    TrainedAgent agent = LoadTrainedAgent(run, blocks);
    spec.env = agent.env;
    spec.tokenizer = std::move(agent.tokenizer);
    return spec;
  }
  std::vector<std::string> all = overrides;
  if (blocks > 0) all.push_back("env.num_blocks=" + std::to_string(blocks));
  const ProjectConfig config = LoadProjectConfig(config_path, all);
  spec.env = config.env;
  if (MixedBlocks(spec.env)) spec.env = WithBlocks(spec.env, spec.env.num_blocks);
  spec.tokenizer = std::make_shared<const Tokenizer>(Tokenizer::Train(GrammarCorpus(), config.tokenizer));
  return spec;
}

// One world: what higher.BlockWorld wraps. The instruction is a training phrasing of the task the
// scene seed draws, or the one set_instruction gave.
class World {
 public:
  World(const WorldSpec& spec, GoalSplit split)
      : spec_(spec), model_(std::make_shared<const WorldModel>(spec.env)), world_(model_, split),
        observation_(world_.observation_size()), start_(observation_.size()),
        tokens_(spec.tokenizer->max_length()) {}

  py::dict Reset(uint64_t seed) {
    world_.Reset(seed, observation_.data());
    start_ = observation_;
    std::mt19937_64 rng(seed);
    SetText(RealizeRandom(world_.goal(), PhrasingSplit::kTrain, rng));
    return Info();
  }
  // A user's instruction for the scene (its blocks must be there); the step count stays.
  py::dict SetInstruction(const std::string& text) {
    const Goal goal = ParsedGoal(text);
    if (!GoalBlocksPresent(goal, world_.State())) {
      throw py::value_error(Quoted(text) + " names a block that is not in this scene");
    }
    world_.SetGoal(goal);
    SetText(text);
    return Info();
  }
  py::tuple Step(int action) {
    if (action < 0 || action >= world_.num_actions()) {
      throw py::value_error("action " + std::to_string(action) + " is outside 0.." + std::to_string(world_.num_actions() - 1) +
                            " (block slot x 8 + direction)");
    }
    StepResult result;
    world_.Step(action, observation_.data(), &result);
    return py::make_tuple(Copy(observation_.data(), static_cast<int>(observation_.size())), result.reward,
                          result.terminated, result.truncated);
  }
  py::array_t<uint8_t> Render(int width, int height) {
    if (!renderer_ || renderer_width_ != width || renderer_height_ != height) {
      renderer_ = std::make_unique<Renderer>(*model_, width, height);
      renderer_width_ = width, renderer_height_ = height;
    }
    const Image image = renderer_->Render(world_, text_);
    py::array_t<uint8_t> out({image.height, image.width, 3});
    std::copy(image.rgb.begin(), image.rgb.end(), out.mutable_data());
    return out;
  }
  const EnvConfig& env() const { return spec_.env; }
  const Tokenizer& tokenizer() const { return *spec_.tokenizer; }
  int num_actions() const { return world_.num_actions(); }
  int observation_size() const { return world_.observation_size(); }
  int steps() const { return world_.steps(); }

 private:
  void SetText(const std::string& text) {
    text_ = text;
    std::fill(tokens_.begin(), tokens_.end(), 0);
    spec_.tokenizer->EncodePadded(text, tokens_.data());
  }
  py::dict Info() const {
    py::dict info;
    info["observation"] = Copy(observation_.data(), static_cast<int>(observation_.size()));
    info["start"] = Copy(start_.data(), static_cast<int>(start_.size()));
    info["tokens"] = Copy(tokens_.data(), static_cast<int>(tokens_.size()));
    info["instruction"] = text_;
    info["goal"] = GoalKey(world_.goal());
    return info;
  }

  WorldSpec spec_;
  std::shared_ptr<const WorldModel> model_;
  BlockWorld world_;
  std::vector<float> observation_, start_;
  std::vector<int32_t> tokens_;
  std::string text_;
  std::unique_ptr<Renderer> renderer_;
  int renderer_width_ = 0, renderer_height_ = 0;
};

// N worlds stepped together with auto-reset: what higher.VecBlockWorld wraps. Its arrays are
// views of buffers the next step overwrites.
class VecWorld {
 public:
  VecWorld(const WorldSpec& spec, int n, uint64_t seed, int threads)
      : spec_(spec), envs_(std::make_shared<const WorldModel>(spec.env), n, GoalSplit::kTrain, threads), seed_(seed),
        size_(envs_.observation_size()), length_(spec.tokenizer->max_length()),
        observations_({n, size_}), starts_({n, size_}), finals_({n, size_}), tokens_({n, length_}), rewards_(n),
        terminated_(n), truncated_(n), results_(n), actions_(n), episodes_(0) {
    if (n < 1) throw py::value_error("n: expected at least 1 world");
    for (int i = 0; i < n; ++i) Begin(i);
  }
  int size() const { return envs_.size(); }
  py::tuple Arrays() { return py::make_tuple(observations_, starts_, tokens_); }
  py::tuple Step(const py::array_t<int64_t, py::array::c_style | py::array::forcecast>& actions) {
    const int n = size();
    if (actions.ndim() != 1 || actions.shape(0) != n) {
      throw py::value_error("actions: expected " + std::to_string(n) + " integers, one per world");
    }
    for (int i = 0; i < n; ++i) {
      const int64_t a = actions.data()[i];
      if (a < 0 || a >= envs_.num_actions()) {
        throw py::value_error("actions[" + std::to_string(i) + "]: " + std::to_string(a) + " is outside 0.." +
                              std::to_string(envs_.num_actions() - 1));
      }
      actions_[i] = static_cast<int>(a);
    }
    float* observations = observations_.mutable_data();
    {
      py::gil_scoped_release release;
      envs_.Step(actions_.data(), observations, results_.data());
    }
    float* finals = finals_.mutable_data();
    for (int i = 0; i < n; ++i) {
      rewards_.mutable_data()[i] = results_[i].reward;
      terminated_.mutable_data()[i] = results_[i].terminated;
      truncated_.mutable_data()[i] = results_[i].truncated;
      std::copy_n(observations + static_cast<size_t>(i) * size_, size_, finals + static_cast<size_t>(i) * size_);
      if (results_[i].terminated || results_[i].truncated) Begin(i);
    }
    return py::make_tuple(observations_, rewards_, terminated_, truncated_, finals_);
  }
  std::vector<std::string> Instructions() const { return texts_; }

 private:
  // A new episode in world i: the next seed's scene, a training phrasing of its task.
  void Begin(int i) {
    const uint64_t seed = seed_ * 1000003ULL + static_cast<uint64_t>(episodes_++);
    float* observation = observations_.mutable_data() + static_cast<size_t>(i) * size_;
    BlockWorld& world = envs_.Reset(i, seed, observation);
    std::copy_n(observation, size_, starts_.mutable_data() + static_cast<size_t>(i) * size_);
    std::mt19937_64 rng(seed);
    const std::string text = RealizeRandom(world.goal(), PhrasingSplit::kTrain, rng);
    if (texts_.size() < static_cast<size_t>(size())) texts_.resize(size());
    texts_[i] = text;
    int32_t* tokens = tokens_.mutable_data() + static_cast<size_t>(i) * length_;
    std::fill_n(tokens, length_, 0);
    spec_.tokenizer->EncodePadded(text, tokens);
  }

  WorldSpec spec_;
  VecEnv envs_;
  uint64_t seed_;
  int size_, length_;
  py::array_t<float> observations_, starts_, finals_;
  py::array_t<int32_t> tokens_;
  py::array_t<float> rewards_;
  py::array_t<bool> terminated_, truncated_;
  std::vector<StepResult> results_;
  std::vector<int> actions_;
  int64_t episodes_;
  std::vector<std::string> texts_;
};

// Rewards of N (start + state, instruction ids) rows: 1 where the instruction holds at the state.
py::array_t<float> ComputeReward(const World& world, const FloatArray& achieved, const IdArray& desired) {
  const int size = world.observation_size(), length = world.tokenizer().max_length();
  int rows = 0;
  const float* pairs = Rows(achieved, 2 * size, "achieved_goal", &rows);
  const int32_t* ids = IdRows(desired, length, "desired_goal", rows);
  CheckIds(ids, static_cast<size_t>(rows) * length, world.tokenizer().vocab_size(), "desired_goal");
  const Oracle oracle(world.env());
  py::array_t<float> rewards(rows);
  for (int r = 0; r < rows; ++r) {
    const int32_t* row = ids + static_cast<size_t>(r) * length;
    const Goal goal = ParsedGoal(world.tokenizer().Decode(row, IdCount(row, length)));
    const WorldState state = StateOf(pairs + static_cast<size_t>(r) * 2 * size + size, world.env().num_blocks, "achieved_goal");
    rewards.mutable_data()[r] = oracle.Satisfied(goal, state) ? 1.0f : 0.0f;
  }
  return rewards;
}

// Every goal true at the state, with whether it was false at the start (an achievement).
py::list OracleDescribe(const EnvConfig& env, const FloatArray& start, const FloatArray& state) {
  int rows = 0;
  const int size = ObservationSize(env.num_blocks);
  const WorldState from = StateOf(Rows(start, size, "start", &rows), env.num_blocks, "start");
  const WorldState to = StateOf(Rows(state, size, "state", &rows), env.num_blocks, "state");
  const Oracle oracle(env);
  py::list out;
  for (const Goal& goal : oracle.Enumerate(to)) {
    py::dict item;
    item["goal"] = GoalKey(goal);
    item["statement"] = Statement(goal);
    item["instruction"] = Describe(goal);
    item["achieved"] = !oracle.Satisfied(goal, from);
    out.append(item);
  }
  return out;
}

bool OracleCheck(const EnvConfig& env, const std::string& instruction, const FloatArray& state) {
  const Goal goal = ParsedGoal(instruction);
  int rows = 0;
  return Oracle(env).Satisfied(goal, StateOf(Rows(state, ObservationSize(env.num_blocks), "state", &rows), env.num_blocks, "state"));
}

// A trained agent (a run or an exported model): batched greedy actions and Q-values.
class Agent {
 public:
  Agent(const std::string& path, int blocks) : agent_(LoadTrainedAgent(path, blocks)) {}
  py::array_t<int64_t> Act(const FloatArray& observations, const IdArray& tokens) const {
    const Inputs in = Read(observations, tokens);
    std::vector<int> chosen(in.rows);
    {
      py::gil_scoped_release release;
      agent_.learner->GreedyActions(in.observations, in.ids, in.lengths.data(), in.rows, in.length, chosen.data(),
                                    observation_size());
    }
    py::array_t<int64_t> out(in.rows);
    std::copy(chosen.begin(), chosen.end(), out.mutable_data());
    return out;
  }
  py::array_t<float> QValues(const FloatArray& observations, const IdArray& tokens) const {
    const Inputs in = Read(observations, tokens);
    py::array_t<float> out({in.rows, agent_.learner->ActionsFor(observation_size())});
    float* q = out.mutable_data();
    {
      py::gil_scoped_release release;
      agent_.learner->QValues(in.observations, in.ids, in.lengths.data(), in.rows, in.length, q, observation_size());
    }
    return out;
  }
  std::string path() const { return agent_.path; }
  const EnvConfig& env() const { return agent_.env; }
  int observation_size() const { return ObservationSize(agent_.env.num_blocks); }

 private:
  // N observations and N instructions' ids, checked, with the instructions' lengths.
  struct Inputs {
    int rows = 0, length = 0;
    const float* observations = nullptr;
    const int32_t* ids = nullptr;
    std::vector<int32_t> lengths;
  };
  Inputs Read(const FloatArray& observations, const IdArray& tokens) const {
    Inputs in;
    in.observations = Rows(observations, observation_size(), "observation", &in.rows);
    in.length = agent_.tokenizer->max_length();
    in.ids = IdRows(tokens, in.length, "tokens", in.rows);
    CheckIds(in.ids, static_cast<size_t>(in.rows) * in.length, agent_.tokenizer->vocab_size(), "tokens");
    for (int r = 0; r < in.rows; ++r) in.lengths.push_back(IdCount(in.ids + static_cast<size_t>(r) * in.length, in.length));
    return in;
  }

  TrainedAgent agent_;
};

// The learned instruction generator of a run or generator directory.
class Generator {
 public:
  Generator(const std::string& path, int blocks, int max_length)
      : blocks_(blocks), opened_(OpenGenerator(path, blocks, max_length)) {}
  py::list Describe(const FloatArray& start, const FloatArray& state, int k) const {
    if (k < 1 || k > 64) throw py::value_error("k: expected 1 to 64 descriptions");
    int rows = 0;
    const int size = ObservationSize(blocks_);
    const float* from = Rows(start, size, "start", &rows);
    const float* to = Rows(state, size, "state", &rows);
    if (rows != 1) throw py::value_error("start, state: expected one observation each");
    StateOf(from, blocks_, "start");
    StateOf(to, blocks_, "state");
    const Descriptions d = opened_.network->Beam(from, to, 1, k, k);
    py::list out;
    for (int i = 0; i < d.per_row; ++i) {
      out.append(py::make_tuple(opened_.tokenizer->Decode(d.ids(0, i), d.count(0, i)), std::exp(d.log_prob(0, i))));
    }
    return out;
  }

 private:
  int blocks_;
  OpenedGenerator opened_;
};

// A dataset's episodes as dicts of numpy arrays; a bad line raises ValueError "FILE:LINE: ...".
py::list ReadEpisodes(const std::string& path) {
  RecordReader reader(path, false);
  Record record;
  py::list out;
  while (reader.Next(&record)) {
    if (record.kind != Record::Kind::kEpisode) continue;
    const EpisodeRecord& e = record.episode;
    const int size = ObservationSize(e.num_blocks);
    py::array_t<float> states({e.steps() + 1, size});
    std::copy(e.states.begin(), e.states.end(), states.mutable_data());
    py::array_t<int64_t> actions(e.steps());
    std::copy(e.actions.begin(), e.actions.end(), actions.mutable_data());
    py::dict episode;
    episode["num_blocks"] = e.num_blocks;
    episode["states"] = states;
    episode["actions"] = actions;
    episode["instruction"] = e.instruction;
    episode["success"] = e.success;
    episode["achieved"] = e.achieved;
    episode["goal"] = e.goal ? py::object(py::str(GoalKey(*e.goal))) : py::object(py::none());
    episode["seed"] = e.seed ? py::object(py::int_(*e.seed)) : py::object(py::none());
    out.append(episode);
  }
  return out;
}

py::dict EnvDict(const EnvConfig& env) {
  py::dict out;
  out["num_blocks"] = env.num_blocks;
  out["max_steps"] = env.max_steps;
  out["table_size"] = env.table_size;
  out["observation_size"] = ObservationSize(env.num_blocks);
  out["num_actions"] = env.num_blocks * kNumDirections;
  return out;
}

}  // namespace
}  // namespace higher

PYBIND11_MODULE(_higher, m) {
  using namespace higher;
  m.doc() = "The block world, its oracle, tokenizer, generator and trained agents (see higher/__init__.py)";
  // The CLI's one-line messages, as the Python exceptions they are.
  py::register_exception_translator([](std::exception_ptr error) {
    try {
      if (error) std::rethrow_exception(error);
    } catch (const ConfigError& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    } catch (const std::invalid_argument& e) {
      PyErr_SetString(PyExc_ValueError, e.what());
    } catch (const std::runtime_error& e) {
      // A bad file, line or checkpoint: the CLI's message ("FILE:LINE: ...", "RUN: ...").
      PyErr_SetString(PyExc_ValueError, e.what());
    }
  });

  py::class_<WorldSpec>(m, "WorldSpec")
      .def(py::init(&SpecFor), py::arg("config") = "", py::arg("overrides") = std::vector<std::string>{},
           py::arg("blocks") = 0, py::arg("run") = "")
      .def_property_readonly("env", [](const WorldSpec& s) { return EnvDict(s.env); })
      .def("encode",
           [](const WorldSpec& s, const std::string& text) {
             std::vector<int32_t> ids(s.tokenizer->max_length(), 0);
             s.tokenizer->EncodePadded(text, ids.data());
             return Copy(ids.data(), static_cast<int>(ids.size()));
           })
      .def("decode",
           [](const WorldSpec& s, const IdArray& ids) {
             const int length = s.tokenizer->max_length();
             const int32_t* row = IdRows(ids, length, "ids", 1);
             CheckIds(row, length, s.tokenizer->vocab_size(), "ids");
             return s.tokenizer->Decode(row, IdCount(row, length));
           })
      .def_property_readonly("max_length", [](const WorldSpec& s) { return s.tokenizer->max_length(); })
      .def("oracle_describe", [](const WorldSpec& s, const FloatArray& start, const FloatArray& state) {
        return OracleDescribe(s.env, start, state);
      })
      .def("oracle_check", [](const WorldSpec& s, const std::string& instruction, const FloatArray& state) {
        return OracleCheck(s.env, instruction, state);
      });

  py::class_<World>(m, "World")
      .def(py::init([](const WorldSpec& spec, bool heldout) { return new World(spec, heldout ? GoalSplit::kHeldout : GoalSplit::kTrain); }),
           py::arg("spec"), py::arg("heldout") = false)
      .def("reset", &World::Reset)
      .def("step", &World::Step)
      .def("set_instruction", &World::SetInstruction)
      .def("render", &World::Render, py::arg("width") = 320, py::arg("height") = 240)
      .def("compute_reward", [](const World& w, const FloatArray& a, const IdArray& d) { return ComputeReward(w, a, d); })
      .def_property_readonly("steps", &World::steps);

  py::class_<VecWorld>(m, "VecWorld")
      .def(py::init([](const WorldSpec& spec, int n, uint64_t seed, int threads) { return new VecWorld(spec, n, seed, threads); }),
           py::arg("spec"), py::arg("n"), py::arg("seed") = 0, py::arg("threads") = 0)
      .def("arrays", &VecWorld::Arrays)
      .def("step", &VecWorld::Step)
      .def("instructions", &VecWorld::Instructions)
      .def_property_readonly("size", &VecWorld::size);

  py::class_<Agent>(m, "Agent")
      .def(py::init<const std::string&, int>(), py::arg("path"), py::arg("blocks") = 0)
      .def("act", &Agent::Act)
      .def("q_values", &Agent::QValues)
      .def_property_readonly("path", &Agent::path)
      .def_property_readonly("env", [](const Agent& a) { return EnvDict(a.env()); });

  py::class_<Generator>(m, "Generator")
      .def(py::init<const std::string&, int, int>(), py::arg("path"), py::arg("blocks") = 3, py::arg("max_length") = 24)
      .def("describe", &Generator::Describe, py::arg("start"), py::arg("state"), py::arg("k") = 4);

  m.def("read_episodes", &ReadEpisodes, py::arg("path"));
}
