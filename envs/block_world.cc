#include "envs/block_world.h"

#include <algorithm>
#include <cmath>
#include <sstream>
#include <stdexcept>

namespace higher {
namespace {

constexpr double kPusherRadius = 0.01;     // m, the pusher is a small vertical cylinder
constexpr double kPusherMass = 1.0;        // kg, heavy next to a block: it pushes, not bounces
constexpr double kPusherGain = 50.0;       // velocity servo gain (N s/m): reaches speed in ~2 steps
constexpr double kPusherForce = 20.0;      // N, servo force limit
constexpr double kBlockMass = 0.1;         // kg
constexpr double kFriction = 0.4;          // sliding friction of blocks and table
constexpr double kWallThickness = 0.02;    // m
constexpr double kWallHeight = 0.06;       // m
// m/s: no push moves a block this fast (the pusher moves at 0.5 m/s), and at it a block could
// cross a wall in one physics step. The contact solver once threw a block resting against a wall
// at 14 m/s, over the table's edge (about one random-policy episode in 9,000).
constexpr double kMaxBlockSpeed = 2.0;
constexpr int kPlacementTries = 10000;     // rejection-sampling budget for one reset
constexpr int kTaskTries = 100;            // scenes drawn before giving up on finding a task
constexpr double kPi = 3.14159265358979323846;

// Range of the pusher's slide joints: past the walls, so it can reach behind a block there.
double PusherRange(const EnvConfig& config) { return config.table_size / 2 + config.push_gap; }

}  // namespace

Eigen::Vector2d PushDirection(int direction) {
  const double angle = direction * kPi / 4;
  return {std::cos(angle), std::sin(angle)};
}

const char* DirectionName(int direction) {
  static const char* const kNames[kNumDirections] = {"right", "back-right", "back", "back-left",
                                                     "left",  "front-left", "front", "front-right"};
  return direction >= 0 && direction < kNumDirections ? kNames[direction] : "?";
}

std::string DescribePush(int action, const WorldState& state) {
  const int slot = action / kNumDirections;
  const std::string block = slot < state.num_blocks ? ColorName(state.colors[slot]) : "?";
  // Not an instruction: "push the red block back-right" would read as a region command.
  return block + " block -> " + DirectionName(action % kNumDirections);
}

std::string GenerateMjcf(const EnvConfig& c) {
  const double half_table = c.table_size / 2;
  const double half_block = c.block_size / 2;
  const double control_limit = std::max(c.push_speed, c.max_speed);
  std::ostringstream xml;
  xml.precision(6);

  // Physics options (sparse Jacobians: each contact touches 6 of ~20 dofs; 15% faster here)
  // and a front camera (looking along +y, so +x is to the image's right).
  xml << "<mujoco model=\"higher_block_world\">\n"
      << "  <option timestep=\"" << c.timestep << "\" integrator=\"Euler\" jacobian=\"sparse\"/>\n"
      << "  <visual>\n    <global offwidth=\"1280\" offheight=\"960\"/>\n"
      << "    <quality shadowsize=\"2048\"/>\n  </visual>\n"
      << "  <asset>\n"
      << "    <texture name=\"grid\" type=\"2d\" builtin=\"checker\" rgb1=\".86 .82 .74\""
         " rgb2=\".80 .76 .68\" width=\"300\" height=\"300\"/>\n"
      << "    <material name=\"table\" texture=\"grid\" texrepeat=\"1.5 1.5\"/>\n"
      << "  </asset>\n"
      << "  <worldbody>\n"
      << "    <light pos=\"0 -0.4 1.6\" dir=\"0 0.25 -1\" directional=\"true\"/>\n"
      << "    <camera name=\"front\" pos=\"0 " << -1.15 * c.table_size << " " << 1.15 * c.table_size
      << "\" xyaxes=\"1 0 0 0 0.7071 0.7071\"/>\n";

  // Table top at z = 0; the 3 x 3 texture squares are the nine regions. Walls at the edge.
  // Collision bits: table and walls 1, pusher 2, blocks 1|2 — so the pusher touches only blocks.
  xml << "    <geom name=\"table\" type=\"plane\" size=\"" << half_table << " " << half_table
      << " 0.02\" material=\"table\" friction=\"" << kFriction
      << " 0.005 0.0001\" contype=\"1\" conaffinity=\"1\"/>\n";
  const double wall_offset = half_table + kWallThickness / 2;
  const double wall_length = half_table + kWallThickness;
  const struct { const char* name; double x, y, sx, sy; } walls[4] = {
      {"wall_left", -wall_offset, 0, kWallThickness / 2, wall_length},
      {"wall_right", wall_offset, 0, kWallThickness / 2, wall_length},
      {"wall_front", 0, -wall_offset, wall_length, kWallThickness / 2},
      {"wall_back", 0, wall_offset, wall_length, kWallThickness / 2}};
  for (const auto& wall : walls) {
    xml << "    <geom name=\"" << wall.name << "\" type=\"box\" size=\"" << wall.sx << " "
        << wall.sy << " " << kWallHeight / 2 << "\" pos=\"" << wall.x << " " << wall.y << " "
        << kWallHeight / 2 << "\" rgba=\".55 .45 .35 1\" contype=\"1\" conaffinity=\"1\"/>\n";
  }

  // Blocks on free joints, spread along x until the first reset places them.
  for (int slot = 0; slot < c.num_blocks; ++slot) {
    const double x = (slot - (c.num_blocks - 1) / 2.0) * 2 * c.block_size;
    xml << "    <body name=\"block" << slot << "\" pos=\"" << x << " 0 " << half_block << "\">\n"
        << "      <joint name=\"block" << slot << "\" type=\"free\"/>\n"
        << "      <geom name=\"block" << slot << "\" type=\"box\" size=\"" << half_block << " "
        << half_block << " " << half_block << "\" mass=\"" << kBlockMass << "\" friction=\""
        << kFriction << " 0.005 0.0001\" rgba=\".6 .6 .6 1\" contype=\"3\" conaffinity=\"3\"/>\n"
        << "    </body>\n";
  }

  // The pusher: two slide joints at block mid-height, driven by velocity servos.
  const double range = PusherRange(c);
  xml << "    <body name=\"pusher\" pos=\"0 0 " << half_block << "\">\n"
      << "      <joint name=\"pusher_x\" type=\"slide\" axis=\"1 0 0\" limited=\"true\" range=\""
      << -range << " " << range << "\"/>\n"
      << "      <joint name=\"pusher_y\" type=\"slide\" axis=\"0 1 0\" limited=\"true\" range=\""
      << -range << " " << range << "\"/>\n"
      << "      <geom name=\"pusher\" type=\"capsule\" size=\"" << kPusherRadius << " "
      << half_block * 0.6 << "\" mass=\"" << kPusherMass
      << "\" rgba=\".25 .25 .25 1\" contype=\"2\" conaffinity=\"2\"/>\n"
      << "    </body>\n"
      << "  </worldbody>\n"
      << "  <actuator>\n";
  for (const char* axis : {"x", "y"}) {
    xml << "    <velocity name=\"pusher_" << axis << "\" joint=\"pusher_" << axis << "\" kv=\""
        << kPusherGain << "\" ctrllimited=\"true\" ctrlrange=\"" << -control_limit << " "
        << control_limit << "\" forcelimited=\"true\" forcerange=\"" << -kPusherForce << " "
        << kPusherForce << "\"/>\n";
  }
  xml << "  </actuator>\n</mujoco>\n";
  return xml.str();
}

WorldModels MakeWorldModels(const EnvConfig& config) {
  WorldModels models;
  for (const int n : BlockCounts(config)) models.push_back(std::make_shared<const WorldModel>(WithBlocks(config, n)));
  return models;
}

int ModelForEpisode(const WorldModels& models, uint64_t seed) {
  if (models.size() == 1) return 0;
  std::vector<int> counts;
  for (const auto& model : models) counts.push_back(model->config().num_blocks);
  const int n = EpisodeBlocks(counts, seed);
  return static_cast<int>(std::find(counts.begin(), counts.end(), n) - counts.begin());
}

WorldModel::WorldModel(const EnvConfig& config) : config_(config) {
  ValidateEnvConfig(config_);
  xml_ = GenerateMjcf(config_);

  // Compile from memory through a virtual file system (mjVFS is large: keep it off the stack).
  auto vfs = std::make_unique<mjVFS>();
  mj_defaultVFS(vfs.get());
  const char* kFileName = "block_world.xml";
  if (mj_makeEmptyFileVFS(vfs.get(), kFileName, static_cast<int>(xml_.size())) != 0) {
    throw std::runtime_error("block world: cannot create the in-memory MJCF file");
  }
  const int file = mj_findFileVFS(vfs.get(), kFileName);
  std::copy(xml_.begin(), xml_.end(), static_cast<char*>(vfs->filedata[file]));
  char error[1000] = "";
  model_ = mj_loadXML(kFileName, vfs.get(), error, sizeof(error));
  mj_deleteVFS(vfs.get());
  if (model_ == nullptr) throw std::runtime_error(std::string("block world MJCF: ") + error);

  // Resolve every address once, by name.
  for (int slot = 0; slot < config_.num_blocks; ++slot) {
    const std::string name = "block" + std::to_string(slot);
    block_body_[slot] = mj_name2id(model_, mjOBJ_BODY, name.c_str());
    block_geom_[slot] = mj_name2id(model_, mjOBJ_GEOM, name.c_str());
    const int joint = mj_name2id(model_, mjOBJ_JOINT, name.c_str());
    block_qpos_[slot] = model_->jnt_qposadr[joint];
    block_qvel_[slot] = model_->jnt_dofadr[joint];
  }
  const char* axes[2] = {"pusher_x", "pusher_y"};
  for (int axis = 0; axis < 2; ++axis) {
    const int joint = mj_name2id(model_, mjOBJ_JOINT, axes[axis]);
    pusher_qpos_[axis] = model_->jnt_qposadr[joint];
    pusher_qvel_[axis] = model_->jnt_dofadr[joint];
    pusher_actuator_[axis] = mj_name2id(model_, mjOBJ_ACTUATOR, axes[axis]);
  }
}

WorldModel::~WorldModel() { mj_deleteModel(model_); }

BlockWorld::BlockWorld(std::shared_ptr<const WorldModel> model, GoalSplit split)
    : model_(std::move(model)),
      data_(mj_makeData(model_->model())),
      oracle_(model_->config()),
      sampler_(model_->config(), split) {
  if (data_ == nullptr) throw std::runtime_error("block world: mj_makeData failed");
}

BlockWorld::~BlockWorld() { mj_deleteData(data_); }

void BlockWorld::PlaceBlocks(std::mt19937_64& rng) {
  const EnvConfig& c = config();
  // Distinct colours: the first num_blocks of a shuffled palette.
  std::array<Color, kNumColors> palette;
  for (int i = 0; i < kNumColors; ++i) palette[i] = static_cast<Color>(i);
  std::shuffle(palette.begin(), palette.end(), rng);

  // Blocks and pusher uniformly on the table, a block's width clear of the walls, pairwise
  // at least min_separation apart (rejection sampling of the whole layout).
  const double limit = c.table_size / 2 - c.block_size;
  std::uniform_real_distribution<double> coordinate(-limit, limit);
  WorldState state;
  state.num_blocks = c.num_blocks;
  for (int attempt = 0;; ++attempt) {
    if (attempt == kPlacementTries) {
      throw std::runtime_error("block world: cannot place " + std::to_string(c.num_blocks) +
                               " blocks " + std::to_string(c.min_separation) +
                               " m apart on the table; lower env.min_separation");
    }
    std::array<Eigen::Vector2d, kMaxBlocks + 1> points;
    bool separated = true;
    for (int i = 0; i <= c.num_blocks && separated; ++i) {
      points[i] = {coordinate(rng), coordinate(rng)};
      for (int j = 0; j < i && separated; ++j) {
        separated = (points[i] - points[j]).norm() >= c.min_separation;
      }
    }
    if (!separated) continue;
    for (int slot = 0; slot < c.num_blocks; ++slot) {
      state.colors[slot] = palette[slot];
      state.positions[slot] = points[slot];
    }
    state.pusher = points[c.num_blocks];
    break;
  }
  SetState(state);
}

void BlockWorld::Reset(uint64_t seed, float* observation) {
  std::mt19937_64 rng(seed);
  // Draw scenes until one has a task that is still false in it.
  for (int attempt = 0; attempt < kTaskTries; ++attempt) {
    PlaceBlocks(rng);
    if (std::optional<Goal> goal = sampler_.Sample(State(), rng)) {
      goal_ = *goal;
      Observe(observation);
      return;
    }
  }
  throw std::runtime_error("block world: no scene with an unsatisfied task in " +
                           std::to_string(kTaskTries) + " draws; check env.task_weights");
}

void BlockWorld::SetState(const WorldState& state) {
  const mjModel* m = model_->model();
  const EnvConfig& c = config();
  if (state.num_blocks != c.num_blocks) {
    throw std::invalid_argument("block world: state has " + std::to_string(state.num_blocks) +
                                " blocks, the world " + std::to_string(c.num_blocks));
  }
  mj_resetData(m, data_);
  for (int slot = 0; slot < c.num_blocks; ++slot) {
    colors_[slot] = state.colors[slot];
    mjtNum* qpos = data_->qpos + model_->block_qpos(slot);
    qpos[0] = state.positions[slot].x();
    qpos[1] = state.positions[slot].y();
    qpos[2] = c.block_size / 2;
    qpos[3] = 1;  // identity quaternion: yaw 0
    qpos[4] = qpos[5] = qpos[6] = 0;
  }
  for (int axis = 0; axis < 2; ++axis) data_->qpos[model_->pusher_qpos(axis)] = state.pusher[axis];
  mj_forward(m, data_);
  steps_ = 0;
}

WorldState BlockWorld::State() const {
  // Read positions from qpos: after mj_step, xpos still holds the previous step's kinematics.
  WorldState state;
  state.num_blocks = config().num_blocks;
  for (int slot = 0; slot < state.num_blocks; ++slot) {
    const mjtNum* qpos = data_->qpos + model_->block_qpos(slot);
    state.colors[slot] = colors_[slot];
    state.positions[slot] = {qpos[0], qpos[1]};
  }
  state.pusher = {data_->qpos[model_->pusher_qpos(0)], data_->qpos[model_->pusher_qpos(1)]};
  return state;
}

void BlockWorld::Observe(float* observation) const { EncodeObservation(State(), observation); }

void BlockWorld::Step(int action, float* observation, StepResult* result) {
  const EnvConfig& c = config();
  if (c.action_mode != ActionMode::kDiscretePush) {
    throw std::logic_error("block world: Step(action) needs action_mode \"push\"");
  }
  if (action < 0 || action >= num_actions()) {
    throw std::out_of_range("block world: action " + std::to_string(action) + " outside 0.." +
                            std::to_string(num_actions() - 1));
  }
  const int slot = action / kNumDirections;
  const Eigen::Vector2d direction = PushDirection(action % kNumDirections);

  // Place the pusher just behind the block, at rest.
  const mjtNum* block = data_->qpos + model_->block_qpos(slot);
  const Eigen::Vector2d start = Eigen::Vector2d(block[0], block[1]) - c.push_gap * direction;
  const double range = PusherRange(c);
  for (int axis = 0; axis < 2; ++axis) {
    data_->qpos[model_->pusher_qpos(axis)] = std::clamp(start[axis], -range, range);
    data_->qvel[model_->pusher_qvel(axis)] = 0;
  }

  // Push, then retreat while the blocks settle, then stop the servos.
  for (int i = 0; i < c.push_steps + c.settle_steps; ++i) {
    const double speed = i < c.push_steps ? c.push_speed : -c.push_speed;
    for (int axis = 0; axis < 2; ++axis) {
      data_->ctrl[model_->pusher_actuator(axis)] = speed * direction[axis];
    }
    PhysicsStep();
    if (physics_observer_) physics_observer_();
  }
  for (int axis = 0; axis < 2; ++axis) data_->ctrl[model_->pusher_actuator(axis)] = 0;
  result->physics_steps = c.push_steps + c.settle_steps;
  FinishStep(observation, result);
}

void BlockWorld::StepContinuous(const float velocity[2], float* observation, StepResult* result) {
  const EnvConfig& c = config();
  if (c.action_mode != ActionMode::kContinuous) {
    throw std::logic_error("block world: StepContinuous needs action_mode \"continuous\"");
  }
  for (int axis = 0; axis < 2; ++axis) {
    const float v = std::isfinite(velocity[axis]) ? std::clamp(velocity[axis], -1.0f, 1.0f) : 0.0f;
    data_->ctrl[model_->pusher_actuator(axis)] = v * c.max_speed;
  }
  for (int i = 0; i < c.control_steps; ++i) PhysicsStep();
  result->physics_steps = c.control_steps;
  FinishStep(observation, result);
}

void BlockWorld::PhysicsStep() {
  const int blocks = config().num_blocks;
  block_qpos_before_.resize(static_cast<size_t>(blocks) * 7);
  for (int slot = 0; slot < blocks; ++slot) {
    std::copy_n(data_->qpos + model_->block_qpos(slot), 7, block_qpos_before_.data() + slot * 7);
  }
  mj_step(model_->model(), data_);
  for (int slot = 0; slot < blocks; ++slot) {
    mjtNum* velocity = data_->qvel + model_->block_qvel(slot);
    const double speed = std::sqrt(velocity[0] * velocity[0] + velocity[1] * velocity[1] + velocity[2] * velocity[2]);
    if (speed <= kMaxBlockSpeed) continue;
    std::copy_n(block_qpos_before_.data() + slot * 7, 7, data_->qpos + model_->block_qpos(slot));
    std::fill_n(velocity, 6, 0.0);
  }
}

void BlockWorld::FinishStep(float* observation, StepResult* result) {
  ++steps_;
  const WorldState state = State();
  EncodeObservation(state, observation);
  result->terminated = oracle_.Satisfied(goal_, state);
  result->truncated = !result->terminated && steps_ >= config().max_steps;
  result->reward = result->terminated ? 1.0f : 0.0f;
}

}  // namespace higher
