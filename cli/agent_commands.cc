// higher run | shell | eval | export: a trained agent given text commands, and measured.
#include <editline/readline.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <iostream>
#include <map>
#include <memory>
#include <set>
#include <sstream>

#include "agent/evaluate.h"
#include "agent/trained_agent.h"
#include "agent/train.h"
#include "cli/command_line.h"
#include "cli/commands.h"
#include "base/file_util.h"
#include "envs/language.h"
#include "envs/render.h"
#include "base/text_util.h"
#include "instruction_gen/offline.h"

namespace higher {
namespace {

// A GIF's frame (MuJoCo renders ~39 fps at the default 320x240 here).
struct FrameSize {
  int width = 320;
  int height = 240;
};
// "WxH", the width 64 to 1280 and the height 64 to 960 pixels (the renderer's offscreen buffer,
// envs/block_world.cc); false when text is not one. Digits only, at most 4 a side, so that no
// number wraps around ("4294967360x64" was read as 64x64).
bool ParseFrameSize(const std::string& text, FrameSize* size) {
  const size_t x = text.find('x');
  auto side = [&](const std::string& digits, int low, int high, int* value) {
    if (digits.empty() || digits.size() > 4 || digits.find_first_not_of("0123456789") != std::string::npos) return false;
    *value = std::stoi(digits);
    return *value >= low && *value <= high;
  };
  return x != std::string::npos && side(text.substr(0, x), 64, 1280, &size->width) &&
         side(text.substr(x + 1), 64, 960, &size->height);
}
// An option's size, which FrameSizeText has checked.
FrameSize FrameOf(const std::string& text) {
  FrameSize size;
  ParseFrameSize(text, &size);
  return size;
}
CLI::Validator FrameSizeText() {
  return CLI::Validator(
      [](std::string& text) {
        FrameSize size;
        return ParseFrameSize(text, &size) ? std::string()
                                           : "expected WxH, the width 64 to 1280 and the height 64 to 960 (e.g. 640x480), got " + Quoted(text);
      },
      "WxH");
}
constexpr int kPhysicsPerFrame = 8;                  // physics steps between GIF frames within a push
constexpr int kFrameDelayCs = 8;                     // 8 cs for 8 physics steps of 10 ms: real time
constexpr int kLastFrameDelayCs = 150;               // hold the verdict
constexpr int kSceneAttempts = 1000;                 // scenes tried for an open instruction

// A trained agent in one world of its own config.
struct Session {
  TrainedAgent agent;
  std::shared_ptr<const WorldModel> model;
  std::unique_ptr<BlockWorld> world;
  std::vector<float> observation;
};

// blocks > 0: a world of that many blocks, whatever the agent was trained with.
Session OpenSession(const std::string& run, int max_steps, int blocks) {
  Session s;
  s.agent = LoadTrainedAgent(run, blocks);
  EnvConfig env = s.agent.env;
  if (max_steps > 0) env.max_steps = max_steps;
  s.model = std::make_shared<const WorldModel>(env);
  s.world = std::make_unique<BlockWorld>(s.model);
  s.observation.resize(s.world->observation_size());
  return s;
}

// Frames of an episode: one at each push's start, every kPhysicsPerFrame physics steps during
// it, and the last one with the verdict.
class Film {
 public:
  Film(Session* session, FrameSize size) : session_(session), renderer_(*session->model, size.width, size.height) {}
  ~Film() { session_->world->SetPhysicsObserver(nullptr); }

  // Films the world from now on with this overlay and status.
  void Roll(const std::string& overlay, const std::string& status) {
    overlay_ = overlay;
    status_ = status;
    physics_steps_ = 0;
    session_->world->SetPhysicsObserver([this] {
      if (++physics_steps_ % kPhysicsPerFrame == 0) Capture();
    });
  }
  void Capture() { frames_.push_back(renderer_.Render(*session_->world, overlay_, status_)); }
  void Write(const std::string& path) const { WriteGif(path, frames_, kFrameDelayCs, kLastFrameDelayCs); }
  size_t size() const { return frames_.size(); }

 private:
  Session* session_;
  Renderer renderer_;
  std::vector<Image> frames_;
  std::string overlay_, status_;
  int physics_steps_ = 0;
};

// Draws the first scene from `seed` on where the goal is open; says why earlier ones were skipped.
uint64_t DrawOpenScene(Session* s, const Goal& goal, uint64_t seed, std::vector<std::string>* notes) {
  for (int attempt = 0; attempt < kSceneAttempts; ++attempt) {
    s->world->Reset(seed + attempt, s->observation.data());
    const WorldState state = s->world->State();
    if (GoalOpen(s->world->oracle(), goal, state)) {
      s->world->SetGoal(goal);
      return seed + attempt;
    }
    if (notes != nullptr && notes->size() < 3) {
      notes->push_back("scene " + std::to_string(seed + attempt) +
                       (GoalBlocksPresent(goal, state) ? ": the instruction already holds" : ": a block it names is not in it") +
                       "; drawing another");
    }
  }
  throw std::runtime_error("no scene among " + std::to_string(kSceneAttempts) + " from seed " + std::to_string(seed) +
                           " leaves the instruction open");
}

struct ActedStep {
  int action = 0;
  std::string text;  // the push in words
  bool done = false;
};

// "1 push", "3 pushes".
std::string PushCount(size_t n) { return std::to_string(n) + (n == 1 ? " push" : " pushes"); }

// Where each push comes from: the agent, or a recorded episode; t counts from 0.
using ChoosePush = std::function<int(int t)>;

ChoosePush AgentPushes(Session* s, const std::string& instruction) {
  return [s, instruction](int) { return s->agent.Act(s->observation.data(), instruction); };
}

// Pushes on the session's world until the goal holds or after max_steps; each push is reported
// to on_step (if given), and filmed when a film is given.
std::vector<ActedStep> ActOut(Session* s, const std::string& instruction, int max_steps, const ChoosePush& choose,
                              Film* film, const std::function<void(int, const ActedStep&)>& on_step) {
  std::vector<ActedStep> steps;
  for (int t = 0; t < max_steps; ++t) {
    ActedStep step;
    step.action = choose(t);
    step.text = DescribePush(step.action, s->world->State());
    const std::string status = "step " + std::to_string(t + 1) + ": " + step.text;
    if (film != nullptr) {
      film->Roll(instruction, status);
      film->Capture();
    }
    StepResult result;
    s->world->Step(step.action, s->observation.data(), &result);
    step.done = s->world->oracle().Satisfied(s->world->goal(), s->world->State());
    steps.push_back(step);
    if (on_step) on_step(t + 1, step);
    if (step.done) break;
  }
  if (film != nullptr) {
    const bool done = !steps.empty() && steps.back().done;
    film->Roll(instruction, done ? "DONE in " + PushCount(steps.size()) : "NOT DONE after " + PushCount(steps.size()));
    film->Capture();
  }
  return steps;
}

// One line per push, as `run` and `shell` print them.
void PrintStep(int t, const ActedStep& step) {
  std::printf("  step %2d  %-34s %s\n", t, step.text.c_str(), step.done ? "done" : "not yet");
}

// Parses, or reports in one line the parser's error (word, position, suggestion) and the nearest
// whole instruction; false when it does not parse.
bool ParseOrReport(const std::string& text, ParseResult* result, std::ostream& report) {
  const ParseResult& parsed = *result = Parse(text);
  if (!parsed.ok) {
    report << "higher: cannot parse " << Quoted(text) << ": " << parsed.error.message;
    const std::string closest = ClosestInstruction(text);
    if (!closest.empty()) report << "; did you mean: \"" << closest << "\"?";
    report << "\n";
    return false;
  }
  for (const std::string& note : parsed.notes) report << "higher: note: " << note << "\n";
  return true;
}

// The tokenizer's error for a text longer than its max_length; "" when the text fits.
std::string LengthError(const Tokenizer& tokenizer, const std::string& text) {
  std::vector<int32_t> ids(static_cast<size_t>(tokenizer.max_length()));
  try {
    tokenizer.EncodePadded(text, ids.data());
    return "";
  } catch (const TokenizerError& e) {
    return e.what();
  }
}

// Whether the agent can read the command whole (its tokenizer's max_length), said before any
// scene is drawn; a longer one gets the goal's shortest wording.
bool FitsTheAgent(const Session& s, const ParseResult& parsed, std::ostream& report) {
  const std::string too_long = LengthError(*s.agent.tokenizer, parsed.reading);
  if (too_long.empty()) return true;
  report << "higher: " << too_long << ": longer than this agent reads; say it shorter, e.g. \"" << Describe(parsed.goal)
         << "\"\n";
  return false;
}

}  // namespace

int RunAgentCommand(const AgentRunOptions& options) {
  ParseResult parsed;
  if (!ParseOrReport(options.instruction, &parsed, std::cerr)) return 2;
  const Goal goal = parsed.goal;
  const std::string& instruction = parsed.reading;  // what the agent reads
  // The GIF's place is checked before the episode: a probe beside it, dropped.
  if (!options.render.empty()) { const AtomicFile probe(options.render); }
  Session s = OpenSession(options.run, options.max_steps, options.blocks);
  if (!FitsTheAgent(s, parsed, std::cerr)) return 2;
  const int max_steps = s.model->config().max_steps;

  // The scene: the first from --seed on where the instruction is still open.
  std::vector<std::string> notes;
  const uint64_t seed = DrawOpenScene(&s, goal, options.seed, &notes);
  std::unique_ptr<Film> film;
  if (!options.render.empty()) film = std::make_unique<Film>(&s, FrameOf(options.render_size));
  if (!options.json) {
    for (const std::string& note : notes) std::cout << note << "\n";
    std::cout << "scene " << seed << ": " << Quoted(instruction) << " (" << Statement(goal) << ")\n";
  }
  const std::vector<ActedStep> steps = ActOut(&s, instruction, max_steps, AgentPushes(&s, instruction),
                                              film.get(), options.json ? nullptr : PrintStep);
  const bool success = !steps.empty() && steps.back().done;
  if (film != nullptr) film->Write(options.render);

  if (options.json) {
    nlohmann::json out = {{"instruction", options.instruction}, {"agent_reads", instruction}, {"goal", GoalKey(goal)},
                          {"statement", Statement(goal)},       {"seed", seed},
                          {"redrawn", seed - options.seed},     {"success", success},
                          {"steps", nlohmann::json::array()},   {"max_steps", max_steps}};
    for (const ActedStep& step : steps) {
      out["steps"].push_back({{"action", step.action}, {"push", step.text}, {"done", step.done}});
    }
    if (film != nullptr) out["render"] = options.render;
    std::cout << out.dump(2) << "\n";
  } else {
    std::cout << (success ? "success" : "failure") << ": " << Statement(goal)
              << (success ? " after " : " not reached in ") << PushCount(steps.size()) << "\n";
    if (film != nullptr) std::cout << "wrote " << options.render << " (" << film->size() << " frames)\n";
  }
  return success ? 0 : 1;
}

namespace {

constexpr char kShellHelp[] =
    "  <instruction>    the agent acts on it in this scene (e.g. push the red block left of the blue block)\n"
    "  describe         what holds now (the oracle) and what the run's generator says was achieved since reset\n"
    "  render FILE      write the scene as a PNG\n"
    "  reset [SEED]     a new scene (the next seed, or SEED)\n"
    "  help             this list\n"
    "  quit             leave (also end of input)\n";

// Splits off the first word.
std::pair<std::string, std::string> FirstWord(const std::string& line) {
  const std::string trimmed = NormalizeText(line);
  const size_t space = trimmed.find(' ');
  if (space == std::string::npos) return {trimmed, ""};
  return {trimmed.substr(0, space), trimmed.substr(space + 1)};
}

// What the shell keeps between commands: the scene, its seed and its start for describe.
struct Shell {
  Session s;
  OpenedGenerator generator;
  uint64_t seed = 0;
  std::vector<float> start;
};

// A new scene from `seed`, its blocks printed.
void ResetShell(Shell* shell, uint64_t seed) {
  shell->seed = seed;
  shell->s.world->Reset(seed, shell->s.observation.data());
  shell->start = shell->s.observation;
  std::cout << "scene " << seed << ": ";
  const WorldState state = shell->s.world->State();
  for (int slot = 0; slot < state.num_blocks; ++slot) {
    std::printf("%s%s at (%+.2f, %+.2f)", slot > 0 ? ", " : "", ColorName(state.colors[slot]),
                state.positions[slot].x(), state.positions[slot].y());
  }
  std::cout << "\n";
}

// `render FILE`: the file name keeps its case, so it is taken from the raw line.
void RenderShell(const Shell& shell, const std::string& line) {
  const size_t at = line.find_first_not_of(" \t", line.find("render") + 6);
  if (at == std::string::npos) {
    std::cout << "render: expected a file name\n";
    return;
  }
  // A name with control bytes is refused: it would reach the terminal and the file system as
  // they are (#37).
  const std::string path = line.substr(at);
  if (std::any_of(path.begin(), path.end(), [](char c) { return static_cast<unsigned char>(c) < 0x20 || c == 0x7f; })) {
    std::cout << "render: expected a file name without control bytes, got " << Quoted(path) << "\n";
    return;
  }
  try {
    Renderer renderer(*shell.s.model, 640, 480);
    WritePng(path, renderer.Render(*shell.s.world, ""));
    std::cout << "wrote " << Quoted(path) << "\n";
  } catch (const std::runtime_error& e) {
    std::cout << "render: " << e.what() << "\n";
  }
}

// `describe`: the oracle's truths now, and the generator's words for what changed since the reset.
void DescribeShell(const Shell& shell) {
  const WorldState state = shell.s.world->State();
  std::cout << "true now:\n";
  for (const Goal& goal : shell.s.world->oracle().Enumerate(state)) std::cout << "  " << Statement(goal) << "\n";
  if (shell.generator.network == nullptr) return;
  const Descriptions d = shell.generator.network->Greedy(shell.start.data(), shell.s.observation.data(), 1);
  std::cout << "the generator says, since the reset: \""
            << shell.generator.tokenizer->Decode(d.ids(0, 0), d.count(0, 0)) << "\" (p = " << std::exp(d.log_prob(0, 0))
            << ")\n";
}

// An instruction: parsed, checked open in this scene, then acted out step by step.
void InstructShell(Shell* shell, const std::string& line) {
  Session& s = shell->s;
  ParseResult parsed;
  if (!ParseOrReport(line, &parsed, std::cout) || !FitsTheAgent(s, parsed, std::cout)) return;
  const Goal goal = parsed.goal;
  if (!GoalOpen(s.world->oracle(), goal, s.world->State())) {
    std::cout << (s.world->oracle().Satisfied(goal, s.world->State()) ? "already true: " : "not in this scene: ")
              << Statement(goal) << " (try another instruction, or reset)\n";
    return;
  }
  s.world->SetGoal(goal);
  const std::vector<ActedStep> steps =
      ActOut(&s, parsed.reading, s.model->config().max_steps, AgentPushes(&s, parsed.reading), nullptr, PrintStep);
  std::cout << (steps.back().done ? "success" : "failure") << ": " << Statement(goal) << "\n";
}

// The next line: a terminal gets line editing and history (libedit); piped input is read line by line.
// A line over kMaxInstructionLineBytes is reported and read as empty.
bool ReadShellLine(bool interactive, std::string* line) {
  size_t length = 0;
  if (!interactive) {
    if (!ReadLineBounded(std::cin, kMaxInstructionLineBytes, line, &length)) return false;
  } else {
    char* read = readline("> ");
    if (read == nullptr) return false;
    *line = read;
    length = line->size();
    if (!line->empty() && length <= kMaxInstructionLineBytes) add_history(read);
    free(read);
  }
  if (length > kMaxInstructionLineBytes) {
    std::cout << "a line of " << length << " bytes (expected at most " << kMaxInstructionLineBytes << ")\n";
    line->clear();
  }
  return true;
}

}  // namespace

int RunShell(const ShellOptions& options) {
  Shell shell{OpenSession(options.run, 0, options.blocks), {}, options.seed, {}};
  try {
    shell.generator =
        OpenGenerator(options.run, shell.s.agent.env.num_blocks, shell.s.agent.tokenizer->max_length());
  } catch (const std::runtime_error& e) {
    // A run without a generator (--relabel none or oracle): describe gives the oracle's truths
    // only. A generator that is there but does not load is named (#37: it was dropped silently).
    namespace fs = std::filesystem;
    const fs::path run = fs::is_directory(options.run) ? fs::path(options.run) : fs::path(options.run).parent_path();
    if (fs::exists(run / "generator") || fs::exists(run / "generator.json")) {
      std::cerr << "shell: " << e.what() << "; describe gives the oracle's truths only\n";
    }
  }
  const bool interactive = isatty(STDIN_FILENO) != 0;
  if (interactive) std::cout << "higher shell: type an instruction, or help\n";
  ResetShell(&shell, shell.seed);

  // One command a line until quit or the end of input; a bad line is reported, never fatal.
  std::string line;
  while (ReadShellLine(interactive, &line)) {
    const auto [command, rest] = FirstWord(line);
    if (command.empty()) continue;
    // Only the whole line "quit": piped input that merely begins with it is not an end.
    if ((command == "quit" || command == "exit") && rest.empty()) break;
    if (command == "help") {
      std::cout << kShellHelp;
    } else if (command == "reset") {
      if (rest.empty()) {
        ResetShell(&shell, shell.seed + 1);
      } else if (uint64_t new_seed = 0; ParseSeed(rest, &new_seed)) {
        ResetShell(&shell, new_seed);
      } else {
        std::cout << "reset: expected a seed (a whole number from 0 to 2^64 - 1), got " << Quoted(rest) << "\n";
      }
    } else if (command == "render") {
      RenderShell(shell, line);
    } else if (command == "describe") {
      DescribeShell(shell);
    } else {
      InstructShell(&shell, line);
    }
  }
  return 0;
}

namespace {

// The splits `eval --split` names, in report order.
struct NamedSplit {
  const char* name;
  GoalSplit goals;
  PhrasingSplit phrasings;
};
constexpr NamedSplit kSplits[] = {{"train", GoalSplit::kTrain, PhrasingSplit::kTrain},
                                  {"heldout-goals", GoalSplit::kHeldout, PhrasingSplit::kTrain},
                                  {"heldout-phrasings", GoalSplit::kTrain, PhrasingSplit::kHeldout},
                                  {"heldout-combinations", GoalSplit::kTrain, PhrasingSplit::kHeldoutCombination},
                                  {"parse-only", GoalSplit::kTrain, PhrasingSplit::kParseOnly}};

std::string Percent(double rate) {
  char text[16];
  std::snprintf(text, sizeof(text), "%.1f%%", 100 * rate);
  return text;
}

// One split's section of eval.md: the rate, then a table by goal kind and one by relation.
std::string SplitMarkdown(const std::string& name, const nlohmann::json& r) {
  char steps[32];
  std::snprintf(steps, sizeof(steps), "%.2f", r["mean_steps_to_success"].get<double>());
  std::ostringstream md;
  md << "## " << name << "\n\n"
     << "success " << Percent(r["success"]) << " (95% CI " << Percent(r["success_ci95"][0]) << " – "
     << Percent(r["success_ci95"][1]) << ") over " << r["episodes"] << " episodes; mean pushes to success " << steps
     << "\n";
  for (const auto& [part, header] : {std::pair<std::string, std::string>{"by_kind", "goal kind"},
                                     {"by_relation", "relation goals by relation"}}) {
    if (r[part].empty()) continue;
    md << "\n| " << header << " | episodes | success | 95% CI |\n|---|---|---|---|\n";
    for (const auto& [key, rate] : r[part].items()) {
      md << "| " << key << " | " << r["episodes_" + part][key] << " | " << Percent(rate) << " | "
         << Percent(r[part + "_ci95"][key][0]) << " – " << Percent(r[part + "_ci95"][key][1]) << " |\n";
    }
  }
  return md.str() + "\n";
}

// Replays a finished evaluation episode in the session's world, filmed, into a GIF.
void FilmEpisode(Session* s, const EvalEpisode& episode, const std::string& path, FrameSize size) {
  Film film(s, size);
  s->world->Reset(episode.seed, s->observation.data());
  s->world->SetGoal(episode.goal);
  ActOut(s, episode.text, static_cast<int>(episode.actions.size()), [&](int t) { return episode.actions[t]; }, &film,
         nullptr);
  film.Write(path);
}

// Where eval writes without --out: beside a run's checkpoint; but an exported model (agent.bin,
// e.g. the shipped models/default) stays as it was shipped, so its reports go to
// runs/eval-NAME instead, and the command says so. In a world of another block count than the
// agent's own, the reports go one folder down, blocks-N, and never replace the agent's own.
std::string EvalReportDirectory(const EvalOptions& options, const TrainedAgent& agent) {
  if (!options.out.empty()) return options.out;
  const std::filesystem::path model = std::filesystem::path(agent.path).parent_path();
  const std::string count = agent.env.num_blocks == agent.trained_blocks
                                ? std::string()
                                : "/blocks-" + std::to_string(agent.env.num_blocks);
  if (std::filesystem::path(agent.path).filename() != "agent.bin") return model.string() + count;
  const std::string out =
      "runs/eval-" + std::filesystem::absolute(model).lexically_normal().filename().string() + count;
  std::cerr << "eval: " << model.string() << " is an exported model and stays as shipped; the reports go to " << out
            << " (--out to choose)\n";
  return out;
}

// Where the reports and GIFs go is checked before any episode: probes, dropped.
void CheckEvalFolders(const std::string& out_dir, const std::string& render_failures) {
  for (const std::string& dir : {out_dir, render_failures}) {
    if (dir.empty()) continue;
    std::error_code made;
    std::filesystem::create_directories(dir, made);
    if (made) throw FileError(dir + ": cannot make the folder (" + made.message() + ")");
    const AtomicFile probe(dir + "/eval.json");
  }
}

// The user's instructions as one split, each line that does not parse or is longer than the
// agent reads said on stderr. 0, or 2 when a bad line stops it (no --skip-bad) or none is left.
int InstructionSpec(const EvalOptions& options, const Tokenizer& tokenizer, EvalSpec* spec) {
  spec->episodes = options.episodes;
  std::vector<std::string> bad_lines;
  spec->instructions = ReadInstructionFile(options.instructions, &bad_lines);
  // A command longer than this agent reads is a bad line too, found before any episode runs.
  std::vector<std::pair<std::string, Goal>> fitting;
  for (auto& instruction : spec->instructions) {
    const std::string too_long = LengthError(tokenizer, instruction.first);
    if (too_long.empty()) {
      fitting.push_back(std::move(instruction));
    } else {
      bad_lines.push_back(options.instructions + ": " + too_long + " (longer than this agent reads)");
    }
  }
  spec->instructions = std::move(fitting);
  for (const std::string& bad : bad_lines) std::cerr << "higher: " << bad << "\n";
  if (!bad_lines.empty() && !options.skip_bad) {
    std::cerr << "higher: " << bad_lines.size() << " line(s) of " << options.instructions
              << " do not parse; mend them, or pass --skip-bad to evaluate the others\n";
    return 2;
  }
  if (spec->instructions.empty()) {
    std::cerr << "higher: " << options.instructions << ": no instruction parses\n";
    return 2;
  }
  return 0;
}

// The report's fields before any split, and the Markdown report's opening.
nlohmann::json EvalReportHead(const EvalOptions& options, const TrainedAgent& agent) {
  nlohmann::json report = {{"format", "higher.eval/1"},
                           {"run", options.run},
                           {"checkpoint", agent.path},
                           {"env_steps", agent.meta.value("env_steps", 0)},
                           {"blocks", agent.env.num_blocks},
                           {"trained_blocks", agent.trained_counts == std::to_string(agent.trained_blocks)
                                                  ? nlohmann::json(agent.trained_blocks)
                                                  : nlohmann::json(agent.trained_counts)},
                           {"relabel", agent.meta.value("relabel", "")},
                           {"episodes_per_split", options.episodes},
                           {"splits", nlohmann::json::object()}};
  if (!options.instructions.empty()) report["instructions"] = options.instructions;
  return report;
}

std::string EvalMarkdownHead(const EvalOptions& options, const TrainedAgent& agent, const nlohmann::json& report) {
  return "# Evaluation of " + options.run + "\n\n" + std::to_string(options.episodes) +
         " greedy episodes per split in scenes of " + std::to_string(agent.env.num_blocks) + " blocks (trained with " +
         agent.trained_counts + "), at " + std::to_string(report["env_steps"].get<int64_t>()) +
         " env steps of training (relabel " + report["relabel"].get<std::string>() + ").\n\n";
}

// The split's failures filmed into --render-failures, up to --max-failures across splits
// (*filmed counts them). A GIF that cannot be written is added to *errors and ends the split's
// filming; the reports are written all the same.
void FilmFailures(Session* s, const EvalOptions& options, const std::string& split, const std::vector<EvalEpisode>& episodes,
                  int* filmed, std::vector<std::string>* errors) {
  if (options.render_failures.empty()) return;
  std::filesystem::create_directories(options.render_failures);
  for (size_t e = 0; e < episodes.size() && *filmed < options.max_failures; ++e) {
    if (episodes[e].success) continue;
    try {
      FilmEpisode(s, episodes[e], options.render_failures + "/" + split + "_" + std::to_string(e) + ".gif",
                  FrameOf(options.render_size));
      ++*filmed;
    } catch (const std::runtime_error& error) {
      errors->push_back(error.what());
      return;
    }
  }
}

}  // namespace

std::vector<FilmedEpisode> FilmSampleEpisodes(const std::string& run, const std::string& dir, int successes, int failures) {
  Session s = OpenSession(run, 0, 0);
  EvalSpec spec;
  spec.goals = GoalSplit::kHeldout;
  spec.episodes = 60;
  std::vector<EvalEpisode> episodes;
  Evaluate(*s.agent.learner, s.model, *s.agent.tokenizer, spec, &episodes);
  std::vector<FilmedEpisode> filmed;
  int filmed_successes = 0, filmed_failures = 0;
  for (size_t e = 0; e < episodes.size(); ++e) {
    int& count = episodes[e].success ? filmed_successes : filmed_failures;
    if (count >= (episodes[e].success ? successes : failures)) continue;
    ++count;
    const std::string file = std::string(episodes[e].success ? "success" : "failure") + "_" + std::to_string(e) + ".gif";
    FilmEpisode(&s, episodes[e], dir + "/" + file, FrameSize{});
    filmed.push_back({file, episodes[e].text, episodes[e].success});
  }
  return filmed;
}

int RunEval(const EvalOptions& options) {
  Session s = OpenSession(options.run, 0, options.blocks);
  const std::string out_dir = EvalReportDirectory(options, s.agent);
  CheckEvalFolders(out_dir, options.render_failures);

  // The splits asked for (or the user's instructions), each evaluated on its own scenes.
  std::vector<std::pair<std::string, EvalSpec>> specs;
  if (!options.instructions.empty()) {
    EvalSpec spec;
    if (const int bad = InstructionSpec(options, *s.agent.tokenizer, &spec); bad != 0) return bad;
    specs.emplace_back("instructions", spec);
  } else {
    for (const NamedSplit& split : kSplits) {
      if (options.split != "all" && options.split != split.name) continue;
      EvalSpec spec;
      spec.goals = split.goals;
      spec.phrasings = split.phrasings;
      spec.episodes = options.episodes;
      specs.emplace_back(split.name, spec);
    }
  }

  // Each split's episodes, its line on stdout and its failures filmed.
  nlohmann::json report = EvalReportHead(options, s.agent);
  std::string markdown = EvalMarkdownHead(options, s.agent, report);
  int filmed = 0;
  std::vector<std::string> film_errors;  // GIFs that could not be written
  for (const auto& [name, spec] : specs) {
    std::vector<EvalEpisode> episodes;
    const nlohmann::json result = Evaluate(*s.agent.learner, s.model, *s.agent.tokenizer, spec, &episodes).ToJson();
    report["splits"][name] = result;
    markdown += SplitMarkdown(name, result);
    if (!options.json) {
      const nlohmann::json& ci = result["success_ci95"];
      std::printf("%-18s success %6s  [%s, %s]  relation %s\n", name.c_str(), Percent(result["success"]).c_str(),
                  Percent(ci[0]).c_str(), Percent(ci[1]).c_str(),
                  result["by_kind"].contains("relation") ? Percent(result["by_kind"]["relation"]).c_str() : "-");
    }
    FilmFailures(&s, options, name, episodes, &filmed, &film_errors);
  }

  // Reports next to the checkpoint (or in --out), atomically.
  std::filesystem::create_directories(out_dir);
  WriteFileAtomically(out_dir + "/eval.json", report.dump(2) + "\n");
  WriteFileAtomically(out_dir + "/eval.md", markdown);
  if (options.json) {
    std::cout << report.dump() << "\n";
  } else {
    std::cout << "wrote " << out_dir << "/eval.json and eval.md";
    if (filmed > 0) std::cout << ", " << filmed << " failure GIFs in " << options.render_failures;
    std::cout << "\n";
  }
  for (const std::string& error : film_errors) std::cerr << "higher: eval: a failure GIF was not written: " << error << "\n";
  return film_errors.empty() ? 0 : 1;
}


namespace {

// What an exported model directory may hold: export's own files, what eval writes beside them
// (eval.json, eval.md, and blocks-N/ with those two for scenes of another count) and
// scripts/make-default-model.sh's COMMAND. Only such a directory, an
// empty one or none may be replaced by export; anything else is refused by name, so that a
// mistyped --out (the run itself, its parent, a folder being trained) loses nothing.
void CheckReplaceableByExport(const std::filesystem::path& out) {
  namespace fs = std::filesystem;
  const std::string where = "export --out " + out.string();
  const fs::file_status status = fs::symlink_status(out);
  if (!fs::exists(status)) return;
  if (fs::is_symlink(status)) throw std::runtime_error(where + " is a symbolic link; give the directory itself");
  if (!fs::is_directory(status)) throw std::runtime_error(where + " is a file, not a model directory; give a new --out");
  static const std::set<std::string> model_files = {"agent.bin", "config.json", "metrics.jsonl", "eval.json", "eval.md", "COMMAND"};
  static const std::set<std::string> generator_files = {"generator.bin", "generator.json", "tokenizer.model"};
  static const std::set<std::string> report_files = {"eval.json", "eval.md"};
  auto refuse = [&](const fs::path& entry) {
    throw std::runtime_error(where + " holds " + entry.string() + ", which is not part of an exported model; export " +
                             "replaces only an earlier export (agent.bin, config.json, metrics.jsonl, generator/, " +
                             "eval.json, eval.md, blocks-N/, COMMAND): give a new --out");
  };
  // A folder whose files are all in `allowed`, none of them a link or a folder.
  auto check_folder = [&](const fs::path& folder, const std::set<std::string>& allowed) {
    for (const fs::directory_entry& file : fs::directory_iterator(folder)) {
      if (!allowed.count(file.path().filename().string()) || !file.is_regular_file() || file.is_symlink()) {
        refuse(file.path());
      }
    }
  };
  auto is_folder = [](const fs::directory_entry& entry) { return entry.is_directory() && !entry.is_symlink(); };
  bool has_agent = false, has_anything = false;
  for (const fs::directory_entry& entry : fs::directory_iterator(out)) {
    const std::string name = entry.path().filename().string();
    has_anything = true;
    if (name == "generator" && is_folder(entry)) {
      check_folder(entry.path(), generator_files);
      continue;
    }
    if (name.size() == 8 && name.compare(0, 7, "blocks-") == 0 && name[7] >= '2' && name[7] <= '5' && is_folder(entry)) {
      check_folder(entry.path(), report_files);
      continue;
    }
    if (!model_files.count(name) || !entry.is_regular_file() || entry.is_symlink()) refuse(entry.path());
    has_agent = has_agent || name == "agent.bin";
  }
  if (has_anything && !has_agent) {
    throw std::runtime_error(where + " has no agent.bin, so it is not an earlier export; give a new --out");
  }
}

// A new directory beside `path` named PATH.SUFFIX.XXXXXX, unique (mkdtemp), so that no file of
// the user's can be in its way.
std::filesystem::path MakeDirectoryBeside(const std::filesystem::path& path, const std::string& suffix) {
  std::string name = path.string() + suffix + ".XXXXXX";
  if (mkdtemp(name.data()) == nullptr) {
    throw std::runtime_error(path.string() + ": cannot create a folder beside it: " + std::strerror(errno));
  }
  // mkdtemp's 0700 would become the model's own mode once renamed: the umask's, as mkdir gives.
  const mode_t mask = umask(0);
  umask(mask);
  chmod(name.c_str(), 0777 & ~mask);
  return name;
}

}  // namespace

int RunExport(const ExportOptions& options) {
  // The model is written whole: into a directory beside OUT, then renamed to OUT, so that a
  // failure half-way (a full disk) leaves no model without its generator, and OUT as it was.
  namespace fs = std::filesystem;
  fs::path out = fs::path(options.out).lexically_normal();
  if (out.filename().empty() && out.has_parent_path()) out = out.parent_path();  // "models/default/"
  CheckReplaceableByExport(out);
  if (out.has_parent_path()) fs::create_directories(out.parent_path());
  const fs::path staging = MakeDirectoryBeside(out, ".export");
  uint64_t bytes_written = 0;
  int64_t env_steps = 0;
  try {
    // The agent without its replay buffer, and what documents it.
    ExportAgent(options.run, (staging / "agent.bin").string());
    env_steps = LoadTrainedAgent((staging / "agent.bin").string()).meta.value("env_steps", int64_t{0});
    bytes_written = fs::file_size(staging / "agent.bin");
    for (const char* name : {"config.json", "metrics.jsonl"}) {
      std::string bytes;
      if (ReadFile(options.run + "/" + name, &bytes)) WriteFileAtomically((staging / name).string(), bytes);
    }
    if (fs::exists(options.run + "/generator/generator.json")) {
      // The generator's files, each checked against generator.json's checksums as it loads.
      LoadGeneratorDir(options.run + "/generator");
      fs::create_directories(staging / "generator");
      for (const auto& entry : fs::directory_iterator(options.run + "/generator")) {
        std::string bytes;
        if (!entry.is_regular_file()) continue;
        if (!ReadFile(entry.path().string(), &bytes)) throw std::runtime_error(entry.path().string() + ": cannot read");
        WriteFileAtomically((staging / "generator" / entry.path().filename()).string(), bytes);
      }
      RecordGeneratorChecksums((staging / "generator").string());
    }
    // The old model steps aside only once the new one is complete.
    // Checked again at the last moment: a run may have started in OUT since.
    CheckReplaceableByExport(out);
    const bool replacing = fs::exists(out);
    const fs::path aside = replacing ? MakeDirectoryBeside(out, ".old") : fs::path();
    if (replacing) fs::rename(out, aside);
    fs::rename(staging, out);
    if (replacing) fs::remove_all(aside);
  } catch (...) {
    std::error_code ignored;
    fs::remove_all(staging, ignored);
    throw;
  }
  std::cout << "wrote " << out.string() << "/agent.bin (" << bytes_written << " bytes, " << env_steps << " env steps)\n";
  return 0;
}

namespace {

// --blocks for the commands that act with a trained agent (run, shell, eval).
constexpr char kAgentBlocksHelp[] = "Blocks in the scene (default: as trained; the blocks network takes 2 to 5)";

// --run for the commands that act with a trained agent (shell, eval).
void AddTrainedAgentOption(CLI::App* command, std::string* run) {
  command->add_option("--run", *run, "A run or model directory, or a checkpoint")->required()->check(CLI::ExistingPath);
}

}  // namespace

void AddAgentCommands(CLI::App* app, int* exit_code) {
  const auto run_options = std::make_shared<AgentRunOptions>();
  CLI::App* run_command = app->add_subcommand("run", "Give a trained agent a text instruction and watch it act");
  run_command->add_option("--run", run_options->run, "A run directory, a model directory (models/default) or a checkpoint")
      ->required()
      ->check(CLI::ExistingPath);
  run_command->add_option("instruction", run_options->instruction, "The instruction, in quotes")->required();
  AddSeed(run_command, &run_options->seed, "First scene tried (scenes where the instruction holds are skipped)");
  run_command->add_option("--max-steps", run_options->max_steps, "Pushes allowed (default: the run's env.max_steps)")
      ->check(CLI::Range(1, 1000));
  AddBlocks(run_command, &run_options->blocks, kAgentBlocksHelp);
  run_command->add_option("--render", run_options->render, "Write the episode as a GIF");
  run_command->add_option("--size", run_options->render_size, "The GIF's frame, WxH (width 64 to 1280, height 64 to 960); the captions take a band below the scene, at most a fifth of the height: the instruction and the step from 220 pixels high, the instruction alone from 120, none below")->check(FrameSizeText());
  run_command->add_flag("--json", run_options->json, "Print the steps and verdict as JSON");
  run_command->callback([=] { *exit_code = RunAgentCommand(*run_options); });

  const auto shell_options = std::make_shared<ShellOptions>();
  CLI::App* shell_command = app->add_subcommand("shell", "An interactive session with a trained agent in one scene (reads stdin)");
  AddTrainedAgentOption(shell_command, &shell_options->run);
  AddSeed(shell_command, &shell_options->seed, "The first scene");
  AddBlocks(shell_command, &shell_options->blocks, kAgentBlocksHelp);
  shell_command->callback([=] { *exit_code = RunShell(*shell_options); });

  const auto eval_options = std::make_shared<EvalOptions>();
  CLI::App* eval_command = app->add_subcommand("eval", "Greedy success of a trained agent with Wilson 95% intervals; writes eval.json and eval.md");
  AddTrainedAgentOption(eval_command, &eval_options->run);
  eval_command->add_option("--episodes", eval_options->episodes, "Episodes per split")->check(CLI::Range(1, 1000000));
  AddBlocks(eval_command, &eval_options->blocks,
            "Blocks in the scenes (default: as trained; the blocks network takes 2 to 5). With another count than "
            "the agent's own, the default report folder is blocks-N inside the usual one");
  eval_command
      ->add_option("--split", eval_options->split,
                   "train, heldout-goals, heldout-phrasings, heldout-combinations (trained words and templates in "
                   "combinations training never has), parse-only (forms the parser takes that training never "
                   "says: docs/language.md) or all")
      ->check(CLI::IsMember({"train", "heldout-goals", "heldout-phrasings", "heldout-combinations", "parse-only", "all"}));
  eval_command->add_option("--instructions", eval_options->instructions, "Evaluate these instruction lines instead")
      ->check(CLI::ExistingFile);
  eval_command->add_flag("--skip-bad", eval_options->skip_bad,
                         "With --instructions: report the lines that do not parse and evaluate the others");
  eval_command->add_option("--out", eval_options->out,
                           "Folder for eval.json and eval.md (default: the run's; for an exported model, runs/eval-NAME)");
  eval_command->add_option("--render-failures", eval_options->render_failures, "Folder for GIFs of failed episodes");
  eval_command->add_option("--size", eval_options->render_size, "Their frame, WxH (width 64 to 1280, height 64 to 960); captions as for run --size")->check(FrameSizeText());
  eval_command->add_option("--max-failures", eval_options->max_failures, "At most this many failure GIFs")
      ->check(CLI::Range(0, 10000));
  eval_command->add_flag("--json", eval_options->json, "Print the report as one line of JSON");
  eval_command->callback([=] { *exit_code = RunEval(*eval_options); });

  const auto export_options = std::make_shared<ExportOptions>();
  CLI::App* export_command = app->add_subcommand("export", "Write a run's agent without its replay buffer (a model to ship)");
  export_command->add_option("--run", export_options->run, "A run directory")->required()->check(CLI::ExistingDirectory);
  export_command
      ->add_option("--out", export_options->out,
                   "The model directory (agent.bin, config, metrics, generator/); written whole and renamed into "
                   "place. It may exist only as an earlier export (or empty): anything else there is refused")
      ->required();
  export_command->callback([=] { *exit_code = RunExport(*export_options); });
}

}  // namespace higher
