// higher scene | render | oracle describe | oracle check
#include <cstdio>
#include <iostream>
#include <memory>
#include <vector>

#include "cli/command_line.h"
#include "cli/commands.h"
#include "cli/config_file.h"
#include "envs/block_world.h"
#include "envs/language.h"
#include "envs/render.h"
#include "base/text_util.h"

namespace higher {
namespace {

// The scene a seed draws, with its sampled task.
struct Scene {
  std::shared_ptr<const WorldModel> model;
  std::unique_ptr<BlockWorld> world;
  std::vector<float> observation;
};

Scene DrawScene(const std::string& config_path, int blocks, uint64_t seed) {
  Scene scene;
  scene.model = std::make_shared<const WorldModel>(LoadProjectConfig(config_path, blocks).env);
  scene.world = std::make_unique<BlockWorld>(scene.model);
  scene.observation.resize(scene.world->observation_size());
  scene.world->Reset(seed, scene.observation.data());
  return scene;
}

// Why a goal is or is not true, in numbers the user can check against the thresholds.
std::string Explain(const Goal& goal, const WorldState& state, const EnvConfig& config) {
  const int subject = state.SlotOf(goal.subject);
  if (subject < 0) return std::string("there is no ") + ColorName(goal.subject) + " block";
  char text[200];
  if (goal.kind == GoalKind::kRegion) {
    std::snprintf(text, sizeof(text), "the %s block is at x=%+.3f y=%+.3f",
                  ColorName(goal.subject), state.positions[subject].x(),
                  state.positions[subject].y());
    return text;
  }
  const int reference = state.SlotOf(goal.reference);
  if (reference < 0) return std::string("there is no ") + ColorName(goal.reference) + " block";
  const Eigen::Vector2d offset = state.positions[subject] - state.positions[reference];
  const double distance = offset.norm();
  if (goal.kind == GoalKind::kNear) {
    std::snprintf(text, sizeof(text), "distance %.3f m (near: < %.3f m)", distance,
                  config.near_distance);
  } else {
    const double cosine = distance > 0 ? offset.dot(RelationDirection(goal.relation)) / distance : 0;
    std::snprintf(text, sizeof(text), "distance %.3f m (< %.3f m), cosine %.3f (> %.3f)",
                  distance, config.relation_distance, cosine, config.relation_cos);
  }
  return text;
}

}  // namespace

int RunScene(const SceneOptions& options) {
  const EnvConfig config = LoadProjectConfig(options.config, options.blocks).env;
  const WorldModel model(config);
  if (options.xml) {
    std::cout << model.xml();
    return 0;
  }
  const mjModel* m = model.model();
  std::cout << "block world: " << config.num_blocks << " blocks, table " << config.table_size
            << " m, " << m->nbody << " bodies, " << m->ngeom << " geoms, " << m->nq
            << " qpos, " << m->nu << " actuators; observation size "
            << ObservationSize(config.num_blocks) << ", " << config.num_blocks * kNumDirections
            << " push actions\n(`higher scene --xml` prints the MJCF)\n";
  return 0;
}

int RunRender(const RenderOptions& options) {
  Scene scene = DrawScene(options.config, options.blocks, options.seed);
  std::string overlay = options.instruction;
  if (overlay.empty()) overlay = Describe(scene.world->goal());
  Renderer renderer(*scene.model, options.width, options.height);
  WritePng(options.out, renderer.Render(*scene.world, overlay));
  std::cout << "wrote " << options.out << " (" << options.width << "x" << options.height
            << ", seed " << options.seed << "): " << overlay << "\n";
  return 0;
}

int RunOracleDescribe(const OracleOptions& options) {
  Scene scene = DrawScene(options.config, options.blocks, options.seed);
  const WorldState state = scene.world->State();
  const Oracle& oracle = scene.world->oracle();
  const std::vector<Goal> truths = oracle.Enumerate(state);

  if (options.json) {
    nlohmann::json out = {{"seed", options.seed}, {"task", Describe(scene.world->goal())}};
    for (int slot = 0; slot < state.num_blocks; ++slot) {
      out["blocks"].push_back({{"slot", slot},
                               {"color", ColorName(state.colors[slot])},
                               {"x", state.positions[slot].x()},
                               {"y", state.positions[slot].y()},
                               {"region", RegionName(oracle.RegionOf(state.positions[slot]))}});
    }
    out["true"] = nlohmann::json::array();
    for (const Goal& goal : truths) {
      out["true"].push_back(
          {{"goal", GoalKey(goal)}, {"statement", Statement(goal)}, {"instruction", Describe(goal)}});
    }
    std::cout << out.dump(2) << "\n";
    return 0;
  }
  std::printf("scene (seed %llu): %d blocks\n", static_cast<unsigned long long>(options.seed),
              state.num_blocks);
  for (int slot = 0; slot < state.num_blocks; ++slot) {
    std::printf("  slot %d  %-6s  x=%+.3f  y=%+.3f\n", slot, ColorName(state.colors[slot]),
                state.positions[slot].x(), state.positions[slot].y());
  }
  std::printf("task: %s\n%zu true statements:\n", Describe(scene.world->goal()).c_str(),
              truths.size());
  for (const Goal& goal : truths) std::printf("  %s\n", Statement(goal).c_str());
  return 0;
}

int RunOracleCheck(const OracleOptions& options) {
  const ParseResult parsed = Parse(options.instruction);
  if (!parsed.ok) {
    std::cerr << "higher: cannot parse " << Quoted(options.instruction) << ": " << parsed.error.message
              << "\n";
    return 2;
  }
  Scene scene = DrawScene(options.config, options.blocks, options.seed);
  const WorldState state = scene.world->State();
  const bool holds = scene.world->oracle().Satisfied(parsed.goal, state);
  std::cout << (holds ? "true" : "false") << ": " << Statement(parsed.goal) << " — "
            << Explain(parsed.goal, state, scene.world->config()) << "\n";
  for (const std::string& note : parsed.notes) std::cout << "note: " << note << "\n";
  return holds ? 0 : 1;
}

void AddWorldCommands(CLI::App* app, int* exit_code) {
  const auto scene = std::make_shared<SceneOptions>();
  CLI::App* scene_command = app->add_subcommand("scene", "Describe the block world's model; --xml prints its MJCF");
  AddConfig(scene_command, &scene->config);
  AddBlocks(scene_command, &scene->blocks, kBlocksHelp);
  scene_command->add_flag("--xml", scene->xml, "Print the generated MJCF (open it in MuJoCo's simulate)");
  scene_command->callback([=] { *exit_code = RunScene(*scene); });

  const auto render = std::make_shared<RenderOptions>();
  CLI::App* render_command = app->add_subcommand("render", "Render a scene headless to a PNG");
  AddConfig(render_command, &render->config);
  AddBlocks(render_command, &render->blocks, kBlocksHelp);
  AddSeed(render_command, &render->seed, "Scene seed")->required();
  render_command->add_option("--out", render->out, "Output PNG path")->required();
  render_command->add_option("--instruction", render->instruction,
                             "Text captioned on a band below the scene, at most a fifth of the height (default: the scene's sampled task)");
  render_command->add_option("--width", render->width, "Image width")->check(CLI::Range(16, 1280));
  render_command->add_option("--height", render->height, "Image height")->check(CLI::Range(16, 960));
  render_command->callback([=] { *exit_code = RunRender(*render); });

  const auto oracle = std::make_shared<OracleOptions>();
  CLI::App* oracle_command = app->add_subcommand("oracle", "Ask the oracle about a scene");
  oracle_command->require_subcommand(1);
  CLI::App* describe = oracle_command->add_subcommand("describe", "List every true statement of a scene");
  AddConfig(describe, &oracle->config);
  AddBlocks(describe, &oracle->blocks, kBlocksHelp);
  AddSeed(describe, &oracle->seed, "Scene seed")->required();
  describe->add_flag("--json", oracle->json, "Print JSON");
  describe->callback([=] { *exit_code = RunOracleDescribe(*oracle); });
  CLI::App* check = oracle_command->add_subcommand(
      "check", "Whether an instruction holds in a scene (exit 0 true, 1 false, 2 unparseable)");
  AddConfig(check, &oracle->config);
  AddBlocks(check, &oracle->blocks, kBlocksHelp);
  AddSeed(check, &oracle->seed, "Scene seed")->required();
  check->add_option("instruction", oracle->instruction, "e.g. \"push the red block left of the blue block\"")
      ->required();
  check->callback([=] { *exit_code = RunOracleCheck(*oracle); });
}

}  // namespace higher
