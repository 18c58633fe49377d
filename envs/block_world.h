// The MuJoCo block world: one compiled model shared read-only, one environment per mjData.
// Interface after EnvPool: Reset/Step write into buffers the caller owns; terminated (the
// instruction holds) and truncated (step limit) are reported apart.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include <mujoco/mujoco.h>

#include "envs/config.h"
#include "envs/goal.h"
#include "envs/oracle.h"

namespace higher {

// Discrete push actions: action = slot * kNumDirections + direction, where direction d
// pushes along angle d * 45° counter-clockwise from +x (0 right, 2 behind, 4 left, 6 front).
constexpr int kNumDirections = 8;
Eigen::Vector2d PushDirection(int direction);
// "right", "back-right", "back", ..., "front-right": where a direction pushes (back is +y).
const char* DirectionName(int direction);
// A push with the block's colour, written so that it cannot be read as an instruction:
// "red block -> left".
std::string DescribePush(int action, const WorldState& state);

// The block world's MJCF, generated from the config (`higher scene --xml` prints it).
std::string GenerateMjcf(const EnvConfig& config);

// The compiled model of one configuration. Parse once; share among all environments.
class WorldModel {
 public:
  explicit WorldModel(const EnvConfig& config);  // throws std::runtime_error on compile errors
  ~WorldModel();
  WorldModel(const WorldModel&) = delete;
  WorldModel& operator=(const WorldModel&) = delete;

  const mjModel* model() const { return model_; }
  const EnvConfig& config() const { return config_; }
  const std::string& xml() const { return xml_; }

  // Addresses into qpos / qvel / ctrl and ids, resolved once by name.
  int block_body(int slot) const { return block_body_[slot]; }
  int block_geom(int slot) const { return block_geom_[slot]; }
  int block_qpos(int slot) const { return block_qpos_[slot]; }
  int block_qvel(int slot) const { return block_qvel_[slot]; }
  int pusher_qpos(int axis) const { return pusher_qpos_[axis]; }
  int pusher_qvel(int axis) const { return pusher_qvel_[axis]; }
  int pusher_actuator(int axis) const { return pusher_actuator_[axis]; }

 private:
  EnvConfig config_;
  std::string xml_;
  mjModel* model_ = nullptr;
  std::array<int, kMaxBlocks> block_body_{}, block_geom_{}, block_qpos_{}, block_qvel_{};
  std::array<int, 2> pusher_qpos_{}, pusher_qvel_{}, pusher_actuator_{};
};

// What one step reports besides the observation.
struct StepResult {
  float reward = 0;         // 1 when the step satisfied the goal, else 0
  bool terminated = false;  // the goal holds after this step
  bool truncated = false;   // the step limit was reached with the goal still false
  int physics_steps = 0;    // mj_step calls this step made
};

// The compiled models of a config's block counts, in BlockCounts order: one for a fixed count.
using WorldModels = std::vector<std::shared_ptr<const WorldModel>>;
WorldModels MakeWorldModels(const EnvConfig& config);
// Which of them the episode with this scene seed plays in (EpisodeBlocks).
int ModelForEpisode(const WorldModels& models, uint64_t seed);

class BlockWorld {
 public:
  // Tasks are drawn from `split`; the config's task weights choose the goal kind.
  explicit BlockWorld(std::shared_ptr<const WorldModel> model,
                      GoalSplit split = GoalSplit::kTrain);
  ~BlockWorld();
  BlockWorld(const BlockWorld&) = delete;
  BlockWorld& operator=(const BlockWorld&) = delete;

  int observation_size() const { return ObservationSize(config().num_blocks); }
  int num_actions() const { return config().num_blocks * kNumDirections; }  // discrete mode
  const EnvConfig& config() const { return model_->config(); }

  // New scene from the seed: distinct random colours, blocks placed uniformly with the minimum
  // separation, and a task false at reset. Same seed, same scene and task.
  void Reset(uint64_t seed, float* observation);
  // Discrete push mode: one push of the block in `slot` along the direction.
  void Step(int action, float* observation, StepResult* result);
  // Continuous mode: pusher velocity (vx, vy) in [-1, 1]^2 times max_speed for control_steps.
  void StepContinuous(const float velocity[2], float* observation, StepResult* result);

  // Replaces the task (e.g. a user's instruction); the step count is not reset.
  void SetGoal(const Goal& goal) { goal_ = goal; }
  const Goal& goal() const { return goal_; }
  int steps() const { return steps_; }

  WorldState State() const;
  // Places blocks and pusher by hand (yaw 0, at rest); for tests and replays.
  void SetState(const WorldState& state);
  void Observe(float* observation) const;

  // Called after every physics step of Step (e.g. to film a push); empty: nothing is called.
  void SetPhysicsObserver(std::function<void()> observer) { physics_observer_ = std::move(observer); }

  const Oracle& oracle() const { return oracle_; }
  const TaskSampler& sampler() const { return sampler_; }
  TaskSampler& mutable_sampler() { return sampler_; }
  const WorldModel& world_model() const { return *model_; }
  mjData* data() { return data_; }

 private:
  void PlaceBlocks(std::mt19937_64& rng);
  // One mj_step, after which a block the contact solver threw (faster than kMaxBlockSpeed: no
  // push moves a block that fast) is put back where it was, at rest.
  void PhysicsStep();
  void FinishStep(float* observation, StepResult* result);

  std::shared_ptr<const WorldModel> model_;
  mjData* data_ = nullptr;
  Oracle oracle_;
  TaskSampler sampler_;
  std::array<Color, kMaxBlocks> colors_{};
  Goal goal_;
  int steps_ = 0;
  std::vector<mjtNum> block_qpos_before_;  // PhysicsStep's copy of the blocks' positions
  std::function<void()> physics_observer_;
};

}  // namespace higher
