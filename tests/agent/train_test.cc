#include "agent/train.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <thread>

#include "agent/checkpoint.h"
#include "agent/evaluate.h"
#include "agent/trained_agent.h"
#include "envs/goal.h"
#include "data/dataset_tools.h"
#include "data/records.h"
#include "envs/block_world.h"
#include "base/file_util.h"
#include "tests/agent/quick_train.h"

namespace higher {
namespace {

std::string TempRun(const std::string& name) { return FreshRunDirectory("train_test_" + name); }

// A quick run with an evaluation and a checkpoint every 1000 env steps.
TrainOptions CheckpointedOptions(const std::string& run, int64_t steps) {
  TrainOptions options = QuickOptions(run);
  options.agent.eval_every = 1000;
  options.agent.eval_episodes = 10;
  options.steps = steps;
  return options;
}

// A run checkpointed at 1000 env steps, and the options that resume it to 2000.
TrainOptions CheckpointedToResume(const std::string& run) {
  TrainOptions options = CheckpointedOptions(run, 1000);
  Train(options);
  options.resume = true;
  options.steps = 2000;
  return options;
}

std::vector<nlohmann::json> Metrics(const std::string& run) {
  std::ifstream in(run + "/metrics.jsonl");
  std::vector<nlohmann::json> lines;
  for (std::string line; std::getline(in, line);) lines.push_back(nlohmann::json::parse(line));
  return lines;
}

TEST(Train, AShortRunOnTwoBlocksBeatsTheRandomPolicy) {
  const std::string run = TempRun("short");
  const nlohmann::json last = Train(QuickOptions(run));
  // A random policy solves 0.16 of region goals with three blocks (higher bench random);
  // greedy after 6,000 steps of oracle hindsight does far better.
  EXPECT_GT(last["success_train"].get<double>(), 0.5) << last.dump();
  EXPECT_LT(std::abs(last["mean_q"].get<double>()), 2.0);  // bounded: rewards are 0 or 1, gamma 0.5
  const std::vector<nlohmann::json> metrics = Metrics(run);
  ASSERT_EQ(metrics.size(), 2u);
  for (const char* key : {"env_steps", "updates", "wall_s", "success_train", "success_heldout", "success_heldout_by_kind",
                          "success_train_by_kind", "loss", "mean_q", "epsilon", "relabel_share"}) {
    EXPECT_TRUE(metrics[1].contains(key)) << key;
  }
  EXPECT_GT(metrics[1]["relabel_share"].get<double>(), 0.3);
  // Each rate has the episodes it was measured on beside it, for its interval.
  for (const std::string split : {"train", "heldout", "heldout_phrasings"}) {
    const nlohmann::json& line = metrics[1];
    EXPECT_EQ(line["episodes_" + split], QuickOptions(run).agent.eval_episodes) << split;
    int by_kind = 0;
    for (const auto& [kind, episodes] : line["episodes_" + split + "_by_kind"].items()) {
      by_kind += episodes.get<int>();
      EXPECT_TRUE(line["success_" + split + "_by_kind"].contains(kind)) << split << " " << kind;
    }
    EXPECT_EQ(by_kind, line["episodes_" + split]) << split;
  }
  EXPECT_TRUE(std::filesystem::exists(run + "/checkpoint.bin"));
  EXPECT_TRUE(std::filesystem::exists(run + "/tokenizer.model"));
}

TEST(Train, ResumeContinuesFromTheCheckpoint) {
  const std::string run = TempRun("resume");
  TrainOptions options = CheckpointedOptions(run, 2000);
  Train(options);
  EXPECT_THROW(Train(options), std::runtime_error);  // the run exists: --resume or another --out
  options.resume = true;
  options.steps = 3000;
  // A checkpoint write killed half-way left its temporary; the resumed run removes it.
  std::ofstream(run + "/checkpoint.bin.higher-tmp.k1lled") << "half";
  const nlohmann::json last = Train(options);
  EXPECT_FALSE(std::filesystem::exists(run + "/checkpoint.bin.higher-tmp.k1lled"));
  const std::vector<nlohmann::json> metrics = Metrics(run);
  ASSERT_EQ(metrics.size(), 3u);
  EXPECT_EQ(metrics[0]["env_steps"], 1000);
  EXPECT_EQ(metrics[1]["env_steps"], 2000);
  EXPECT_EQ(metrics[2]["env_steps"], 3000);
  EXPECT_GT(metrics[2]["updates"].get<int64_t>(), metrics[1]["updates"].get<int64_t>());
}

// A run stopped and resumed goes on exactly as if it had not stopped (issue #19: a killed and
// resumed run diverged, held-out 0.60 against 0.50 and 0.57): stopped at three points, with and
// without the actor thread, its metrics.jsonl is the uninterrupted run's, wall time aside.
TEST(Train, AResumedRunIsTheUninterruptedRun) {
  for (const bool actor_thread : {false, true}) {
    SCOPED_TRACE(actor_thread ? "actor thread" : "one thread");
    TrainOptions options = CheckpointedOptions(TempRun("exact_straight"), 4000);
    options.agent.actor_thread = actor_thread;
    Train(options);
    const std::string straight = options.out;
    options.out = TempRun("exact_resumed");
    for (const int64_t stop : {1000, 2000, 3000, 4000}) {
      options.steps = stop;
      options.resume = stop > 1000;
      Train(options);
    }
    EXPECT_EQ(MetricsWithoutWallTime(options.out), MetricsWithoutWallTime(straight));
  }
}

// A mixed world (2 or 3 blocks an episode): the run draws both counts, reports success per count,
// and a resume replays the episodes under way in their own count, so it is the uninterrupted run.
TEST(Train, AMixedWorldRunReportsEachCountAndResumesExactly) {
  TrainOptions options = CheckpointedOptions(TempRun("mixed_straight"), 2000);
  options.env.block_counts = {2, 3};
  options.env.num_blocks = 3;
  options.agent.eval_episodes = 40;
  Train(options);
  const std::vector<nlohmann::json> lines = Metrics(options.out);
  ASSERT_EQ(lines.size(), 2u);
  const nlohmann::json& episodes = lines.back().at("episodes_heldout_by_blocks");
  EXPECT_GT(episodes.at("2").get<int>(), 0);
  EXPECT_GT(episodes.at("3").get<int>(), 0);
  EXPECT_EQ(episodes.at("2").get<int>() + episodes.at("3").get<int>(), 40);
  EXPECT_TRUE(lines.back().at("success_heldout_by_blocks").contains("3"));
  const std::string straight = options.out;
  options.out = TempRun("mixed_resumed");
  for (const int64_t stop : {1000, 2000}) {
    options.steps = stop;
    options.resume = stop > 1000;
    Train(options);
  }
  EXPECT_EQ(MetricsWithoutWallTime(options.out), MetricsWithoutWallTime(straight));
  // The learned generator's achievement checker and the MLP state network read one count's
  // observation: refused by name.
  options.resume = false;
  options.out = TempRun("mixed_refused");
  options.relabel = RelabelKind::kHigher;
  options.extra_config["generator"] = {{"checker_reward", true}};
  EXPECT_THROW(
      try { Train(options); } catch (const std::runtime_error& e) {
        EXPECT_NE(std::string(e.what()).find("env.num_blocks \"2,3\" is a world of several block counts, and "
                                             "generator.checker_reward's achievement checker"),
                  std::string::npos) << e.what();
        throw;
      },
      std::runtime_error);
  options.extra_config.erase("generator");
  options.relabel = RelabelKind::kOracle;
  options.agent.state_net = "mlp";
  EXPECT_THROW(Train(options), std::runtime_error);
  EXPECT_FALSE(std::filesystem::exists(options.out));
}

// A run the machine cannot hold is refused before anything is allocated (issue #19: a huge
// replay gave std::bad_alloc, many envs under a memory cap "Could not allocate memory").
TEST(Train, ARunTooBigForTheMachineIsRefusedByName) {
  TrainOptions options = QuickOptions(TempRun("too_big"));
  const int64_t small = EstimateRunBytes(options);
  options.agent.replay_capacity *= 100;
  const int64_t bigger_replay = EstimateRunBytes(options);
  // The replay buffer dominates a large run, counted twice: in place and serialized for a checkpoint.
  const int64_t states_added = options.agent.replay_capacity - options.agent.replay_capacity / 100;
  EXPECT_GT(bigger_replay - small, 2 * states_added * (ObservationSize(options.env.num_blocks) * 4 + 16));
  options.relabel = RelabelKind::kHigher;
  EXPECT_GT(EstimateRunBytes(options), bigger_replay);  // and the labels
  EXPECT_NO_THROW(CheckRunMemory(small, small));
  EXPECT_NO_THROW(CheckRunMemory(small, -1));  // unknown: not refused
  try {
    CheckRunMemory(3LL << 30, 1LL << 30);
    FAIL() << "not refused";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("about 3.0 GiB"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("agent.replay_capacity"), std::string::npos) << e.what();
  }
  EXPECT_GT(AvailableMemoryBytes(), 0);
  // The defaults fit the machine the suite runs on.
  EXPECT_LT(EstimateRunBytes(TrainOptions{}), AvailableMemoryBytes());
}

// --resume needs a checkpoint to continue from and steps beyond it (issue #19: an empty or
// missing directory started a fresh run; fewer steps ended in a raw JSON error).
TEST(Train, ResumeNeedsACheckpointAndStepsBeyondIt) {
  const std::string run = TempRun("resume_checks");
  TrainOptions options = CheckpointedOptions(run, 1000);
  options.resume = true;
  auto expect_error = [&](const std::string& expected) {
    try {
      Train(options);
      FAIL() << "no error; expected " << expected;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
    }
  };
  expect_error("does not exist (start without --resume");  // no directory
  std::filesystem::create_directories(run);
  expect_error("checkpoint.bin does not exist");  // a directory without a checkpoint
  EXPECT_FALSE(std::filesystem::exists(run + "/metrics.jsonl"));
  options.resume = false;
  Train(options);
  options.resume = true;
  expect_error("is already at 1000 env steps");
}

// A resumed run is the run that was checkpointed: its relabel source and config (issue #19:
// --resume --relabel none on an oracle run switched source mid-run; a config.json that
// disagreed with the checkpoint was ignored).
TEST(Train, ResumeRefusesAnotherSourceOrConfig) {
  const std::string run = TempRun("resume_same");
  const TrainOptions options = CheckpointedToResume(run);
  auto expect_error = [&](const TrainOptions& changed, const std::string& expected) {
    try {
      Train(changed);
      FAIL() << "no error; expected " << expected;
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find(expected), std::string::npos) << e.what();
    }
  };
  TrainOptions other_source = options;
  other_source.relabel = RelabelKind::kNone;
  expect_error(other_source, "was trained with --relabel oracle");
  TrainOptions other_config = options;
  other_config.agent.learning_rate *= 2;
  expect_error(other_config, "agent.learning_rate is");
  // How it runs may change: the actor thread is not part of what it learns.
  TrainOptions other_execution = options;
  other_execution.agent.actor_thread = !options.agent.actor_thread;
  other_execution.steps = 1500;
  {
    // config.json edited after the start: refused until it is put back.
    std::string original;
    ASSERT_TRUE(ReadFile(run + "/config.json", &original));
    nlohmann::json edited = nlohmann::json::parse(original);
    edited["agent"]["gamma"] = 0.9;
    std::ofstream(run + "/config.json") << edited.dump(2);
    expect_error(options, "config.json: agent.gamma is 0.9 but the checkpoint was trained with 0.5");
    std::ofstream(run + "/config.json") << original;
  }
  EXPECT_NO_THROW(Train(other_execution));
}

// Pair records are the generator's: a --dataset of pairs alone is refused rather than ignored.
TEST(Train, ADatasetOfPairsAloneIsRefused) {
  const std::string run = TempRun("pairs_dataset");
  TrainOptions options = CheckpointedOptions(run, 1000);
  const auto model = std::make_shared<const WorldModel>(options.env);
  BlockWorld world(model);
  PairRecord pair;
  pair.num_blocks = options.env.num_blocks;
  pair.start_state.resize(world.observation_size());
  world.Reset(1, pair.start_state.data());
  pair.end_state = pair.start_state;  // nothing achieved: no instruction, no goal
  const std::string pairs = testing::TempDir() + "/train_test_pairs.jsonl";
  std::ofstream(pairs) << PairToJson(pair) << "\n" << PairToJson(pair) << "\n";
  options.datasets = {pairs};
  try {
    Train(options);
    FAIL() << "a file of pairs was accepted";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("2 pair records and no episodes"), std::string::npos) << e.what();
  }
}

// A dataset of expert episodes in the quick options' world; with `failed`, each is written as
// having missed its instruction.
std::string ExpertDataset(const TrainOptions& options, const std::string& name, int episodes, bool failed = false) {
  const std::string generated = testing::TempDir() + "/train_test_" + name + "_generated.jsonl";
  GenerateOptions generate;
  generate.episodes = episodes;
  generate.policy = DataPolicy::kExpert;
  AtomicFile out(generated);
  GenerateDataset(options.env, generate, &out, nullptr);
  out.Commit();
  const std::string path = testing::TempDir() + "/train_test_" + name + ".jsonl";
  std::ofstream written(path);
  RecordReader reader(generated, false);
  for (Record record; reader.Next(&record);) {
    if (failed) record.episode.success = false;
    written << EpisodeToJson(record.episode) << "\n";
  }
  return path;
}

// Offline, updates start at once (the dataset is all there is), even when it holds fewer
// transitions than agent.learning_starts; --steps counts updates.
TEST(Train, OfflineLearnsFromADatasetSmallerThanLearningStarts) {
  const std::string run = TempRun("offline_small");
  TrainOptions options = CheckpointedOptions(run, 200);
  options.agent.eval_every = 200;
  options.offline = true;
  options.datasets = {ExpertDataset(options, "offline_small", 60)};
  const nlohmann::json last = Train(options);
  EXPECT_EQ(last["updates"], 200);
  EXPECT_EQ(last["env_steps"], 0);  // no env was stepped
  EXPECT_LT(last["replay_transitions"].get<int64_t>(), options.agent.learning_starts);
}

// 300 updates of behaviour cloning on 200 expert episodes, evaluated once on 40 per split.
TrainOptions OfflineCloning(const std::string& run, const std::string& name) {
  TrainOptions options = CheckpointedOptions(run, 300);
  options.agent.eval_every = 300;
  options.agent.eval_episodes = 40;
  options.agent.loss = "bc";
  options.offline = true;
  options.datasets = {ExpertDataset(options, name, 200)};
  return options;
}

// The success an offline run reports is its trained network's: the checkpoint, evaluated on
// the same episodes, scores the same (half of each split is played on the actor's copy, which
// offline once kept its initial weights).
TEST(Train, AnOfflineRunReportsItsTrainedNetworksSuccess) {
  const std::string run = TempRun("offline_reported");
  const TrainOptions options = OfflineCloning(run, "offline_reported");
  const nlohmann::json last = Train(options);
  const TrainedAgent agent = LoadTrainedAgent(run);
  EvalSpec spec;
  spec.episodes = options.agent.eval_episodes;
  const EvalResult result = Evaluate(*agent.learner, std::make_shared<const WorldModel>(agent.env), *agent.tokenizer, spec);
  EXPECT_DOUBLE_EQ(last["success_train"].get<double>(), result.success());
  EXPECT_GT(result.success(), 0.5);  // the expert's pushes, cloned: far above the random policy's
}

// --from: a new online run starts with a trained agent's networks. Before its first update
// (the buffer is short of learning_starts) it plays as that agent: the same success.
TEST(Train, ARunFromAnOfflineAgentStartsAsThatAgent) {
  const std::string offline_run = TempRun("from_offline");
  const nlohmann::json trained = Train(OfflineCloning(offline_run, "from_offline"));

  const std::string online_run = TempRun("from_online");
  TrainOptions online = CheckpointedOptions(online_run, 100);
  online.agent.eval_every = 100;
  online.agent.eval_episodes = 40;
  online.from = offline_run;
  const nlohmann::json first = Train(online);
  EXPECT_EQ(first["updates"], trained["updates"]);  // none of its own yet
  EXPECT_DOUBLE_EQ(first["success_train"].get<double>(), trained["success_train"].get<double>());

  // An agent for another world is refused by name.
  TrainOptions wider = CheckpointedOptions(TempRun("from_wider"), 100);
  wider.env.num_blocks = 3;
  wider.from = offline_run;
  try {
    Train(wider);
    FAIL() << "a 2-block agent started a 3-block run";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("the agent acts on 2 blocks, this run's world has 3"), std::string::npos) << e.what();
  }
}

TEST(Train, OfflineRefusesDatasetsItCannotLearnFrom) {
  const std::string run = TempRun("offline_refused");
  TrainOptions options = CheckpointedOptions(run, 200);
  options.offline = true;
  auto refusal = [&] {
    try {
      std::filesystem::remove_all(run);
      Train(options);
    } catch (const std::runtime_error& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  // Fewer transitions than a batch.
  options.datasets = {ExpertDataset(options, "offline_tiny", 3)};
  EXPECT_NE(refusal().find("fewer than agent.batch_size 64"), std::string::npos) << refusal();
  // Not one success, and nothing relabelled in hindsight.
  options.datasets = {ExpertDataset(options, "offline_failed", 60, true)};
  options.relabel = RelabelKind::kNone;
  EXPECT_NE(refusal().find("none of the 60 episodes in the datasets reached its instruction"), std::string::npos) << refusal();
  // With hindsight, the same failures teach: the run learns.
  options.relabel = RelabelKind::kOracle;
  EXPECT_EQ(refusal(), "accepted");
}

// After a kill, metrics.jsonl may hold evaluations newer than the checkpoint: the resumed run
// drops them, says how many, and writes its own.
TEST(Train, ResumeDropsMetricsLinesPastTheCheckpointAndSaysSo) {
  const std::string run = TempRun("resume_ahead");
  TrainOptions options = CheckpointedOptions(run, 1000);
  Train(options);
  std::ofstream(run + "/metrics.jsonl", std::ios::app) << R"({"env_steps": 2000, "written_before_a_kill": true})" << "\n";
  options.resume = true;
  options.steps = 2000;
  std::vector<std::string> messages;
  options.on_message = [&](const std::string& message) { messages.push_back(message); };
  Train(options);
  ASSERT_EQ(messages.size(), 1u);
  EXPECT_NE(messages[0].find("1 line of"), std::string::npos) << messages[0];
  EXPECT_NE(messages[0].find("at 1000 env steps"), std::string::npos) << messages[0];
  const std::vector<nlohmann::json> metrics = Metrics(run);
  ASSERT_EQ(metrics.size(), 2u);
  EXPECT_EQ(metrics[1]["env_steps"], 2000);
  EXPECT_FALSE(metrics[1].contains("written_before_a_kill"));
}

// A stop (Ctrl-C) during an evaluation ends it at once, with a checkpoint that owes it; the
// resumed run evaluates first (issue #19: the evaluation ran to its end, 5-33 s, or for ever).
TEST(Train, AStopDuringAnEvaluationReturnsAtOnceAndTheResumeEvaluatesFirst) {
  const std::string run = TempRun("stop_in_eval");
  TrainOptions options = QuickOptions(run);
  options.steps = 64;
  options.agent.eval_every = 64;
  options.agent.eval_episodes = 100000;  // minutes of evaluation
  std::atomic<bool> stop{false};
  options.stop = &stop;
  nlohmann::json result;
  std::thread trainer([&] { result = Train(options); });
  std::this_thread::sleep_for(std::chrono::seconds(4));  // 64 env steps take well under a second
  const auto stopped_at = std::chrono::steady_clock::now();
  stop = true;
  trainer.join();
  // The evaluation would take minutes; the stop, with its checkpoint, takes well under a second
  // alone and up to about 2 s on a loaded machine.
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - stopped_at).count(), 5.0);
  EXPECT_TRUE(result.value("interrupted", false)) << result.dump();
  EXPECT_EQ(result["env_steps"], 64);  // it was evaluating
  EXPECT_FALSE(std::filesystem::exists(run + "/metrics.jsonl"));
  const nlohmann::json meta = nlohmann::json::parse(ReadCheckpoint(run + "/checkpoint.bin").at("meta"));
  EXPECT_TRUE(meta.value("evaluation_due", false));

  // Resumed with the same steps, the owed evaluation runs, and the run ends.
  options.stop = nullptr;
  options.resume = true;
  options.agent.eval_episodes = 10;
  const nlohmann::json last = Train(options);
  EXPECT_EQ(last["env_steps"], 64);
  const std::vector<nlohmann::json> metrics = Metrics(run);
  ASSERT_EQ(metrics.size(), 1u);
  EXPECT_EQ(metrics[0]["env_steps"], 64);
}

// A run directory another process is writing is refused before anything in it is touched,
// fresh start or resume (issue #19: two trainings into one --out overwrote each other).
TEST(Train, ARunDirectoryInUseIsRefused) {
  const std::string run = TempRun("locked");
  std::filesystem::create_directories(run);
  const DirectoryLock holder(run);  // as another process would hold it
  TrainOptions options = QuickOptions(run);
  options.steps = 100;
  for (const bool resume : {false, true}) {
    options.resume = resume;
    try {
      Train(options);
      FAIL() << "trained into a directory in use";
    } catch (const FileError& e) {
      EXPECT_NE(std::string(e.what()).find("in use by another higher process"), std::string::npos) << e.what();
    }
  }
  EXPECT_FALSE(std::filesystem::exists(run + "/metrics.jsonl"));
  EXPECT_FALSE(std::filesystem::exists(run + "/config.json"));
}

TEST(Train, CorruptCheckpointsAreRefusedWithAClearError) {
  const std::string run = TempRun("corrupt");
  TrainOptions options = CheckpointedToResume(run);
  // A checkpoint from before the actor thread (no actor random stream) is refused by name.
  {
    const std::map<std::string, std::string> sections = ReadCheckpoint(run + "/checkpoint.bin");
    nlohmann::json meta = nlohmann::json::parse(sections.at("meta"));
    meta.erase("actor_rng");
    CheckpointSections old;
    for (const auto& [name, bytes] : sections) old.emplace_back(name, name == "meta" ? meta.dump() : bytes);
    const std::string path = TempRun("corrupt_old");
    std::filesystem::create_directories(path);
    WriteCheckpoint(path + "/checkpoint.bin", old);
    TrainOptions resume = options;
    resume.out = path;
    try {
      Train(resume);
      FAIL() << "no error";
    } catch (const std::runtime_error& e) {
      EXPECT_NE(std::string(e.what()).find("before training had an actor thread"), std::string::npos) << e.what();
    }
  }
  // Flip one byte in the middle.
  {
    std::fstream file(run + "/checkpoint.bin", std::ios::in | std::ios::out | std::ios::binary);
    file.seekp(5000);
    file.put('\x7f');
  }
  try {
    Train(options);
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("checksum mismatch"), std::string::npos) << e.what();
  }
}

// A run started before a config key existed resumes: the key's default keeps what runs did
// before it, so the checkpoint's config without it is that default (a run of the build before
// agent.relabel_error was refused "(absent)"). Another value is still refused.
TEST(Train, ACheckpointWithoutALaterKeyResumesWithItsDefault) {
  namespace fs = std::filesystem;
  const std::string run = TempRun("resume_older");
  TrainOptions options = CheckpointedToResume(run);
  const std::string older = TempRun("resume_older_copy");
  fs::remove_all(older);
  fs::copy(run, older, fs::copy_options::recursive);
  const std::map<std::string, std::string> sections = ReadCheckpoint(run + "/checkpoint.bin");
  nlohmann::json meta = nlohmann::json::parse(sections.at("meta"));
  meta["config"]["agent"].erase("relabel_error");
  CheckpointSections without;
  for (const auto& [name, bytes] : sections) without.emplace_back(name, name == "meta" ? meta.dump() : bytes);
  WriteCheckpoint(older + "/checkpoint.bin", without);
  nlohmann::json config_file = nlohmann::json::parse(std::ifstream(older + "/config.json"));
  config_file["agent"].erase("relabel_error");
  std::ofstream(older + "/config.json") << config_file.dump(2);

  options.out = older;
  TrainOptions other = options;
  other.agent.relabel_error = 0.2;
  try {
    Train(other);
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("agent.relabel_error is 0.2 in this command's config but 0.0"), std::string::npos)
        << e.what();
  }
  Train(options);
  EXPECT_EQ(Metrics(older).back()["env_steps"], 2000);
}

// The same config and seed give the same run, with the actor on its own thread or not: every
// metrics field but the times and memory agrees.
TEST(Train, TheSameSeedGivesTheSameMetricsWithOrWithoutTheActorThread) {
  std::vector<std::vector<nlohmann::json>> runs;
  for (const bool actor_thread : {true, true, false}) {
    TrainOptions options = QuickOptions(TempRun("same_" + std::to_string(runs.size())));
    options.steps = 3000;
    options.agent.eval_every = 1500;
    options.agent.actor_thread = actor_thread;
    Train(options);
    runs.push_back(Metrics(options.out));
  }
  for (std::vector<nlohmann::json>& run : runs) {
    ASSERT_EQ(run.size(), 2u);
    for (nlohmann::json& line : run) {
      line.erase("wall_s");
      line.erase("time_s");
      line.erase("peak_rss_mb");
    }
  }
  for (size_t i = 0; i < runs[0].size(); ++i) {
    EXPECT_EQ(runs[0][i].dump(), runs[1][i].dump()) << "evaluation " << i << ", two runs with the actor thread";
    EXPECT_EQ(runs[0][i].dump(), runs[2][i].dump()) << "evaluation " << i << ", with and without the actor thread";
  }
}

// A learner blown up by an absurd learning rate: its updates are skipped, then training stops
// with an error that says what to change.
TEST(Train, NonFiniteUpdatesInARowStopTheRun) {
  TrainOptions options = QuickOptions(TempRun("nonfinite"));
  options.agent.learning_rate = 1e30;
  options.agent.max_nonfinite_in_a_row = 20;
  try {
    Train(options);
    FAIL() << "the run finished";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find("20 updates in a row had a non-finite loss or Q"), std::string::npos) << e.what();
  }
}

TEST(ReadInstructionFile, BadLinesAreNamedByNumber) {
  const std::string path = testing::TempDir() + "/instructions.txt";
  std::ofstream(path) << "# training goals\npush the red block left of the blue block\n\npush the red blok near the blue block\n";
  try {
    ReadInstructionFile(path);
    FAIL() << "no error";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(path + ":4: word 4 \"blok\""), std::string::npos) << e.what();
  }
  // A line longer than any instruction is named by its length, not held or echoed.
  std::ofstream(path) << "push the red block left of the blue block\n" << std::string(1 << 20, 'x') << "\n";
  std::vector<std::string> bad;
  EXPECT_EQ(ReadInstructionFile(path, &bad).size(), 1u);
  ASSERT_EQ(bad.size(), 1u);
  EXPECT_EQ(bad[0], path + ":2: a line of 1048576 bytes (expected an instruction of at most 4096)");
  std::ofstream(path) << "push the red block left of the blue block\nmove the green cube to the centre\n";
  const auto instructions = ReadInstructionFile(path);
  ASSERT_EQ(instructions.size(), 2u);
  EXPECT_EQ(instructions[1].second, Goal::MakeRegion(Color::kGreen, Region::kCentre));
}

}  // namespace
}  // namespace higher
