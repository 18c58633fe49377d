// The higher executable, driven as a user would drive it.
#include <gtest/gtest.h>
#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "tests/child_process.h"
#include "tests/run_metrics.h"

namespace {

using higher::ReadText;
using higher::WaitExit;
using higher::WeightChecksums;

struct Output {
  int exit_code;
  std::string text;  // stdout and stderr together
};

// A shell command's stdout (stderr too where the command sends it there) and exit code.
Output RunShellCommand(const std::string& command) {
  FILE* pipe = popen(command.c_str(), "r");
  Output output{-1, ""};
  if (pipe == nullptr) return output;
  std::array<char, 4096> buffer;
  size_t n;
  while ((n = fread(buffer.data(), 1, buffer.size(), pipe)) > 0) output.text.append(buffer.data(), n);
  const int status = pclose(pipe);
  output.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return output;
}

Output RunHigher(const std::string& arguments) {
  return RunShellCommand(std::string(HIGHER_BINARY) + " " + arguments + " 2>&1");
}

int Lines(const std::string& text) { return static_cast<int>(std::count(text.begin(), text.end(), '\n')); }

TEST(Cli, HelpListsTheCommands) {
  const Output out = RunHigher("--help");
  EXPECT_EQ(out.exit_code, 0);
  for (const char* command : {"scene", "render", "oracle", "bench"}) {
    EXPECT_NE(out.text.find(command), std::string::npos) << command;
  }
  const Output render = RunHigher("render --help");
  EXPECT_EQ(render.exit_code, 0);
  EXPECT_NE(render.text.find("--instruction"), std::string::npos);
  // Each option's default is shown where it says something: not an empty list, a required
  // option's, or a value that only means "not given".
  const Output train = RunHigher("train --help");
  EXPECT_NE(train.text.find("=300000"), std::string::npos) << train.text;
  EXPECT_NE(train.text.find("=oracle"), std::string::npos) << train.text;
  for (const char* nothing : {"=[]", "=-1", "=0 Excludes", "REQUIRED="}) EXPECT_EQ(train.text.find(nothing), std::string::npos) << nothing;
  EXPECT_EQ(render.text.find("=0 REQUIRED"), std::string::npos) << render.text;
}

TEST(Cli, OracleCheckExitCodes) {
  // Seed 1's scene has the purple block in the front-right corner and the red one far from
  // the yellow one (see `higher oracle describe --seed 1`).
  const Output truth = RunHigher("oracle check --seed 1 \"move the purple cube into the front-right corner\"");
  EXPECT_EQ(truth.exit_code, 0) << truth.text;
  EXPECT_EQ(truth.text.rfind("true:", 0), 0u) << truth.text;
  const Output falsehood = RunHigher("oracle check --seed 1 \"push the red block near the yellow block\"");
  EXPECT_EQ(falsehood.exit_code, 1) << falsehood.text;
  EXPECT_NE(falsehood.text.find("distance"), std::string::npos);
  const Output bad = RunHigher("oracle check --seed 1 \"push the red blok near the yellow block\"");
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.text.find("word 4 \"blok\""), std::string::npos) << bad.text;
  EXPECT_NE(bad.text.find("did you mean \"block\""), std::string::npos) << bad.text;
  EXPECT_EQ(Lines(bad.text), 1);
}

// A statement of the wanted state is the same goal as its command, and a reading that is a
// choice ("top" for the back of the table) is said under the verdict.
TEST(Cli, OracleCheckTakesStatementsAndSaysHowItReadAWord) {
  const Output statement = RunHigher("oracle check --seed 1 \"the purple cube should be in the front-right corner\"");
  EXPECT_EQ(statement.exit_code, 0) << statement.text;
  const Output top = RunHigher("oracle check --seed 1 \"push the red block to the top\"");
  EXPECT_NE(top.exit_code, 2) << top.text;
  EXPECT_NE(top.text.find("the red block is in the back"), std::string::npos) << top.text;
  EXPECT_NE(top.text.find("note: \"top\" is read as the back of the table"), std::string::npos) << top.text;
  const Output negated = RunHigher("oracle check --seed 1 \"push the red block not left of the blue block\"");
  EXPECT_EQ(negated.exit_code, 2) << negated.text;
  EXPECT_NE(negated.text.find("a negation is not a goal"), std::string::npos) << negated.text;
}

TEST(Cli, DescribeAgreesWithCheck) {
  const Output described = RunHigher("oracle describe --seed 5 --json");
  ASSERT_EQ(described.exit_code, 0) << described.text;
  // Every statement described as true is confirmed by check with its instruction.
  size_t pos = 0;
  int checked = 0;
  while ((pos = described.text.find("\"instruction\": \"", pos)) != std::string::npos) {
    pos += 16;
    const std::string instruction = described.text.substr(pos, described.text.find('"', pos) - pos);
    EXPECT_EQ(RunHigher("oracle check --seed 5 \"" + instruction + "\"").exit_code, 0) << instruction;
    ++checked;
  }
  EXPECT_GE(checked, 3);  // at least each block's region
}

TEST(Cli, BadValuesGiveOneLineAndNonZeroExit) {
  for (const char* arguments : {"render --seed x --out a.png", "render --out a.png",
                                "bench random --episodes 0", "oracle", "frobnicate"}) {
    const Output out = RunHigher(arguments);
    EXPECT_NE(out.exit_code, 0) << arguments;
    EXPECT_EQ(Lines(out.text), 1) << arguments << ":\n" << out.text;
  }
}

// Seeds are whole numbers as written; an instruction's bad word is shown escaped and cut
// (issue #19: "--seed -1" became 2^64 - 1, "1e23" was clamped, ESC reached the terminal).
TEST(Cli, SeedsAndEchoedInputAreChecked) {
  for (const char* seed : {"-1", "1e23", "18446744073709551616"}) {
    const Output out = RunHigher(std::string("oracle describe --seed ") + seed);
    EXPECT_EQ(out.exit_code, 2) << seed;
    EXPECT_NE(out.text.find("--seed"), std::string::npos) << out.text;
    EXPECT_NE(out.text.find("expected a whole number"), std::string::npos) << out.text;
  }
  EXPECT_EQ(RunHigher("oracle describe --seed 18446744073709551615").exit_code, 0);
  const Output escaped = RunHigher("oracle check --seed 1 \"$(printf 'push the red \\033[2Jblok near the yellow block')\"");
  EXPECT_EQ(escaped.exit_code, 2);
  EXPECT_EQ(escaped.text.find('\x1b'), std::string::npos) << escaped.text;
  EXPECT_NE(escaped.text.find("\\x1b[2Jblok"), std::string::npos) << escaped.text;
  const Output cut = RunHigher("oracle check --seed 1 \"push the red " + std::string(5000, 'q') + "\"");
  EXPECT_EQ(cut.exit_code, 2);
  EXPECT_EQ(Lines(cut.text), 1) << cut.text.size();
  EXPECT_LT(cut.text.size(), 400u) << cut.text;
  EXPECT_NE(cut.text.find("(and 4920 more bytes)"), std::string::npos) << cut.text;
}

// A word where a command was expected is named, with the commands known there (issue #19).
TEST(Cli, AnUnknownCommandIsNamedWithTheKnownOnes) {
  Output out = RunHigher("frobnicate");
  EXPECT_EQ(out.exit_code, 2);
  EXPECT_NE(out.text.find("unknown command \"frobnicate\""), std::string::npos) << out.text;
  EXPECT_NE(out.text.find("train"), std::string::npos) << out.text;
  out = RunHigher("bench frob");
  EXPECT_EQ(out.exit_code, 2);
  EXPECT_NE(out.text.find("unknown command \"bench frob\""), std::string::npos) << out.text;
  EXPECT_NE(out.text.find("compare"), std::string::npos) << out.text;
  // A missing command keeps CLI11's message.
  out = RunHigher("");
  EXPECT_EQ(out.exit_code, 2);
  EXPECT_NE(out.text.find("A subcommand is required"), std::string::npos) << out.text;
}

TEST(Cli, ConfigErrorsNameTheKey) {
  const std::string path = testing::TempDir() + "/cli_bad.json";
  std::ofstream(path) << R"({"env": {"num_blocks": 9}})";
  Output out = RunHigher("oracle describe --seed 1 --config " + path);
  EXPECT_EQ(out.exit_code, 2);
  EXPECT_NE(out.text.find("env.num_blocks"), std::string::npos) << out.text;
  std::ofstream(path) << R"({"envs": {}})";
  out = RunHigher("scene --config " + path);
  EXPECT_EQ(out.exit_code, 2);
  EXPECT_NE(out.text.find("did you mean \"env\""), std::string::npos) << out.text;
  out = RunHigher(std::string("scene --config ") + HIGHER_SOURCE_DIR + "/configs/default.json");
  EXPECT_EQ(out.exit_code, 0) << out.text;
}

// bench all reports each part with its raw limit, in the documented fields (a tiny run: the
// figures themselves are docs/performance.md's, measured with the full command).
TEST(Cli, BenchAllReportsEveryPartAgainstItsLimit) {
  const Output out = RunHigher("bench all --json --rounds 1 --seconds 0.05 --train-steps 200 --train-rounds 1");
  ASSERT_EQ(out.exit_code, 0) << out.text;
  const std::string last_line = out.text.substr(out.text.rfind('{', out.text.rfind("\"end_to_end\"")));
  const nlohmann::json report = nlohmann::json::parse(last_line);
  for (const char* part : {"env", "vec_env", "replay", "learner", "generator", "end_to_end"}) {
    EXPECT_TRUE(report.contains(part)) << part;
  }
  EXPECT_GT(report["env"]["overhead_ratio"].get<double>(), 0.3);
  EXPECT_LT(report["env"]["overhead_ratio"].get<double>(), 3.0);
  EXPECT_GT(report["learner"]["ratio_to_raw_dqn"].get<double>(), 0.0);
  EXPECT_GT(report["replay"]["relabelled_share_oracle"].get<double>(), 0.0);
  EXPECT_GT(report["replay"]["relabelled_share_generator"].get<double>(), 0.0) << "the generator's labels were used";
  EXPECT_GT(report["generator"]["labels_kept"].get<int>(), 0);
  EXPECT_EQ(report["end_to_end"]["env_steps"], 200);
  EXPECT_GT(report["end_to_end"]["speedup"].get<double>(), 0.0);
}

TEST(Cli, SceneXmlIsTheMjcf) {
  const Output out = RunHigher("scene --xml");
  EXPECT_EQ(out.exit_code, 0);
  EXPECT_EQ(out.text.rfind("<mujoco", 0), 0u);
  EXPECT_NE(out.text.find("pusher_x"), std::string::npos);
}

TEST(Cli, RenderWritesAPng) {
  const std::string path = testing::TempDir() + "/cli_scene.png";
  std::filesystem::remove(path);
  const Output out = RunHigher("render --seed 3 --width 160 --height 120 --out " + path +
                         " --instruction \"push the red block behind the blue block\"");
  ASSERT_EQ(out.exit_code, 0) << out.text;
  std::ifstream in(path, std::ios::binary);
  char signature[4] = {};
  in.read(signature, 4);
  EXPECT_EQ(std::string(signature + 1, 3), "PNG");
}

}  // namespace

namespace {

TEST(Cli, TokenizerTrainAndEncode) {
  const std::string model = testing::TempDir() + "/cli_tokenizer.model";
  const Output trained = RunHigher("tokenizer train --from-grammar --out " + model);
  ASSERT_EQ(trained.exit_code, 0) << trained.text;
  const Output encoded = RunHigher("tokenizer encode " + model + " \"Push the red block near the blue block\"");
  ASSERT_EQ(encoded.exit_code, 0) << encoded.text;
  EXPECT_NE(encoded.text.find("ids: 2 "), std::string::npos) << encoded.text;
  EXPECT_NE(encoded.text.find("decoded: push the red block near the blue block"), std::string::npos);
  EXPECT_NE(RunHigher("tokenizer train --out " + model).exit_code, 0);  // no corpus given
}

TEST(Cli, DataGenerateThenCheck) {
  const std::string path = testing::TempDir() + "/cli_data.jsonl";
  const Output generated = RunHigher("data generate --episodes 12 --policy expert --seed 3 --json --out " + path);
  ASSERT_EQ(generated.exit_code, 0) << generated.text;
  EXPECT_NE(generated.text.find("\"records\":12"), std::string::npos) << generated.text;
  const Output checked = RunHigher("data check --json " + path);
  ASSERT_EQ(checked.exit_code, 0) << checked.text;
  EXPECT_NE(checked.text.find("\"episodes\": 12"), std::string::npos) << checked.text;

  // A bad line: its number in the error, or counted with --skip-bad.
  { std::ofstream(path, std::ios::app) << "{\"format\": \"higher.episode/2\"}\n"; }
  const Output bad = RunHigher("data check " + path);
  EXPECT_EQ(bad.exit_code, 1);
  EXPECT_NE(bad.text.find(path + ":13: unknown format"), std::string::npos) << bad.text;
  const Output skipped = RunHigher("data check --skip-bad --json " + path);
  EXPECT_EQ(skipped.exit_code, 1);
  EXPECT_NE(skipped.text.find("\"skipped\": 1"), std::string::npos) << skipped.text;
  EXPECT_NE(skipped.text.find("\"records\": 12"), std::string::npos);

  // --prefer chooses among pairs' goals, so it means nothing for episode records.
  const Output prefer = RunHigher("data generate --episodes 2 --prefer relation --out " + path);
  EXPECT_EQ(prefer.exit_code, 1);
  EXPECT_NE(prefer.text.find("--prefer needs --pairs"), std::string::npos) << prefer.text;
  const Output unknown_kind = RunHigher("data generate --episodes 2 --pairs --prefer colour --out " + path);
  EXPECT_NE(unknown_kind.exit_code, 0);
  EXPECT_NE(unknown_kind.text.find("--prefer"), std::string::npos) << unknown_kind.text;
}

// Play data through the dataset commands as a user chains them: generated unlabelled,
// labelled by the shipped generator, exported to Minari and imported back unchanged.
TEST(Cli, PlayDataIsLabelledExportedAndImported) {
  const std::string dir = testing::TempDir();
  const std::string play = dir + "/cli_play.jsonl", labelled = dir + "/cli_labelled.jsonl", back = dir + "/cli_back.jsonl";
  ASSERT_EQ(RunHigher("data generate --episodes 8 --unlabelled --seed 4 --out " + play).exit_code, 0);
  const Output label = RunHigher("data label " + play + " --generator " + std::string(HIGHER_SOURCE_DIR) +
                                 "/models/relation_generator --json --out " + labelled);
  ASSERT_EQ(label.exit_code, 0) << label.text;
  const nlohmann::json report = nlohmann::json::parse(label.text.substr(label.text.rfind("{\"by_kind\"")));
  EXPECT_EQ(report["episodes"], 8);
  EXPECT_EQ(report["labelled"].get<int>() + report["unlabelled"].get<int>(), 8);
  const Output exported = RunHigher("data export " + labelled + " --minari " + dir + "/cli_minari");
  ASSERT_EQ(exported.exit_code, 0) << exported.text;
  ASSERT_EQ(RunHigher("data import " + dir + "/cli_minari --out " + back).exit_code, 0);
  std::ifstream a(labelled), b(back);
  std::stringstream left, right;
  left << a.rdbuf();
  right << b.rdbuf();
  EXPECT_EQ(left.str(), right.str());
  // A path that holds no dataset is named.
  const Output missing = RunHigher("data import " + dir + " --out " + back);
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.text.find("no Minari dataset there"), std::string::npos) << missing.text;
}

}  // namespace

namespace {

TEST(Cli, TrainGeneratorReportsAndDescribeReadsItsDirectory) {
  const std::string dir = testing::TempDir() + "/cli_generator";
  std::filesystem::remove_all(dir);
  const std::string data = std::string(HIGHER_SOURCE_DIR) + "/data/datasets/random_pairs_validation.jsonl";
  const Output trained = RunHigher("train-generator --data " + data + " --max-pairs 100 --epochs 2 --json --out " + dir +
                                   " --set generator.pair_codes=true");
  ASSERT_EQ(trained.exit_code, 0) << trained.text;
  for (const char* field : {"\"token_accuracy\"", "\"exact_match\"", "\"oracle_precision\"", "\"by_kind\"",
                            "\"relation_errors\"", "\"opposite_direction\"", "\"near_threshold\""}) {
    EXPECT_NE(trained.text.find(field), std::string::npos) << field;
  }
  // The data names held-out goals in some records: they are dropped, and counted.
  const nlohmann::json report = nlohmann::json::parse(trained.text.substr(trained.text.find('{')));
  EXPECT_GT(report["heldout_goal_records_dropped"].get<int>(), 0) << trained.text;
  EXPECT_TRUE(std::filesystem::exists(dir + "/generator.bin"));
  EXPECT_TRUE(std::filesystem::exists(dir + "/tokenizer.model"));
  EXPECT_TRUE(std::filesystem::exists(dir + "/pairs.bin")) << "the training pairs, for rehearsal";
  EXPECT_EQ(report["rehearsal_pairs"], report["training_pairs"]);
  {
    // --rehearsal-pairs keeps fewer of them, for a smaller directory to ship.
    const std::string thin = dir + "_thin";
    std::filesystem::remove_all(thin);
    const Output thinned = RunHigher("train-generator --data " + data + " --max-pairs 100 --epochs 1 --json --out " +
                                     thin + " --rehearsal-pairs 10");
    ASSERT_EQ(thinned.exit_code, 0) << thinned.text;
    const nlohmann::json thin_report = nlohmann::json::parse(thinned.text.substr(thinned.text.find('{')));
    EXPECT_EQ(thin_report["rehearsal_pairs"], 10);
    EXPECT_EQ(thin_report["training_pairs"], report["training_pairs"]);
    EXPECT_LT(std::filesystem::file_size(thin + "/pairs.bin") * 5, std::filesystem::file_size(dir + "/pairs.bin"));
  }
  {
    // An --out that cannot be written is refused before any training (issue #19).
    const std::string file = testing::TempDir() + "/cli_generator_not_a_directory";
    std::ofstream(file) << "x";
    const Output refused = RunHigher("train-generator --data " + data + " --epochs 30 --out " + file + "/g");
    EXPECT_NE(refused.exit_code, 0);
    EXPECT_EQ(Lines(refused.text), 1) << refused.text;
    EXPECT_NE(refused.text.find(file + "/g: cannot make the --out directory"), std::string::npos) << refused.text;
  }
  const Output described = RunHigher("describe --run " + dir + " --seed 3 --top 2");
  EXPECT_EQ(described.exit_code, 0) << described.text;
  EXPECT_NE(described.text.find("generator's descriptions"), std::string::npos);
  EXPECT_NE(described.text.find("oracle, achieved"), std::string::npos);
  // A run started from it takes the network's shape from the directory, whatever its own config says.
  const std::string run = testing::TempDir() + "/cli_pretrained_run";
  std::filesystem::remove_all(run);
  const Output pretrained = RunHigher(
      "train --relabel higher --generator " + dir + " --set generator.min_pairs=0 --steps 200 --out " + run +
      " --set agent.eval_every=200 --set agent.eval_episodes=4 --set agent.learning_starts=100 --set agent.num_envs=4");
  ASSERT_EQ(pretrained.exit_code, 0) << pretrained.text;
  std::ifstream config_file(run + "/config.json");
  const nlohmann::json run_config = nlohmann::json::parse(config_file);
  EXPECT_TRUE(run_config["generator"]["pair_codes"].get<bool>());
  EXPECT_EQ(run_config["generator"]["start_from"].get<std::string>(), dir);
  // Not a generator directory: one line, exit 1.
  const Output missing = RunHigher("describe --run " + testing::TempDir());
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.text.find("not a generator directory"), std::string::npos);
}

// A resume continues the run it names, as a user types it: without --seed and without the
// --set the run started with, it takes them from the run, and its metrics are the uninterrupted
// run's; a --seed that differs is refused by name (#37: 217 episodes at 2000 steps against 220,
// and the default eval schedule).
TEST(Cli, AResumeTakesTheRunsSeedAndSettings) {
  const std::string straight = testing::TempDir() + "/cli_resume_straight", resumed = testing::TempDir() + "/cli_resume_resumed";
  const std::string instructions = testing::TempDir() + "/cli_resume_instructions.txt";
  std::ofstream(instructions) << "push the red block to the centre\nput the blue block left of the green block\n";
  // Oracle with the actor thread, HIGhER on one thread, no relabelling, and given instructions.
  for (const std::string& source : std::vector<std::string>{"--relabel oracle", "--relabel higher --set agent.actor_thread=false",
                                                            "--relabel none", "--relabel oracle --instructions " + instructions}) {
    std::filesystem::remove_all(straight);
    std::filesystem::remove_all(resumed);
    const std::string settings = " --seed 3 " + source + " --set agent.eval_every=1000 --set agent.eval_episodes=30 --set agent.num_envs=4";
    ASSERT_EQ(RunHigher("train --steps 2000" + settings + " --out " + straight).exit_code, 0) << source;
    ASSERT_EQ(RunHigher("train --steps 1000" + settings + " --out " + resumed).exit_code, 0) << source;
    const Output continued = RunHigher("train --steps 2000 --resume --out " + resumed);
    ASSERT_EQ(continued.exit_code, 0) << source << ": " << continued.text;
    EXPECT_EQ(higher::MetricsWithoutWallTime(resumed), higher::MetricsWithoutWallTime(straight)) << source;
  }
  // Given again, --instructions must be the run's.
  std::ofstream(instructions) << "push the red block to the centre\n";
  const Output other_instructions = RunHigher("train --steps 3000 --resume --instructions " + instructions + " --out " + resumed);
  EXPECT_EQ(other_instructions.exit_code, 2) << other_instructions.text;
  EXPECT_NE(other_instructions.text.find("holds other instructions (1) than " + resumed + " was trained on (2)"),
            std::string::npos) << other_instructions.text;
  const Output other_seed = RunHigher("train --steps 3000 --resume --seed 5 --out " + resumed);
  EXPECT_EQ(other_seed.exit_code, 2) << other_seed.text;
  EXPECT_NE(other_seed.text.find("--seed: is 5 but " + resumed + " was started with --seed 3"), std::string::npos)
      << other_seed.text;
}

// A start refused after the run directory was made leaves no directory behind (#37); one the
// user made stays.
TEST(Cli, ARefusedStartLeavesNoRunDirectory) {
  const std::string run = testing::TempDir() + "/cli_refused_start";
  std::filesystem::remove_all(run);
  const std::string not_a_dataset = std::string(HIGHER_SOURCE_DIR) + "/bench/commands/everyday.txt";
  const Output refused = RunHigher("train --steps 100 --dataset " + not_a_dataset + " --out " + run);
  EXPECT_NE(refused.exit_code, 0) << refused.text;
  EXPECT_FALSE(std::filesystem::exists(run)) << refused.text;
  std::filesystem::create_directories(run);
  EXPECT_NE(RunHigher("train --steps 100 --dataset " + not_a_dataset + " --out " + run).exit_code, 0);
  EXPECT_TRUE(std::filesystem::is_directory(run));
}

// A run ends a little past its steps (whole vector steps: 104 of 100 with 8 envs); the progress
// bar stops at 100% with no negative ETA (#37: "104% ... ETA -0s").
TEST(Cli, TheProgressBarEndsAtItsTotal) {
  const std::string run = testing::TempDir() + "/cli_progress";
  std::filesystem::remove_all(run);
  const Output trained = RunHigher("train --relabel none --steps 100 --set agent.eval_episodes=4 --out " + run);
  ASSERT_EQ(trained.exit_code, 0) << trained.text;
  EXPECT_NE(trained.text.find("100% 104/100"), std::string::npos) << trained.text;
  EXPECT_EQ(trained.text.find("104%"), std::string::npos) << trained.text;
  EXPECT_EQ(trained.text.find("ETA -"), std::string::npos) << trained.text;
}

// `higher train --relabel higher` with no flags starts from the shipped relation generator,
// found from any working directory; an empty start_from starts from scratch.
TEST(Cli, DefaultHigherTrainingStartsFromTheShippedGenerator) {
  const std::string run = testing::TempDir() + "/cli_default_higher";
  const std::string small = " --steps 200 --set agent.eval_every=200 --set agent.eval_episodes=4"
                            " --set agent.learning_starts=100 --set agent.num_envs=4 --out " + run;
  std::filesystem::remove_all(run);
  const Output trained = RunHigher("train --relabel higher" + small);
  ASSERT_EQ(trained.exit_code, 0) << trained.text;
  std::ifstream config_file(run + "/config.json");
  const nlohmann::json config = nlohmann::json::parse(config_file);
  EXPECT_EQ(std::filesystem::canonical(config["generator_dir"].get<std::string>()),
            std::filesystem::canonical(std::string(HIGHER_SOURCE_DIR) + "/models/relation_generator"));
  std::ifstream metrics_file(run + "/metrics.jsonl");
  std::string line;
  std::getline(metrics_file, line);
  const nlohmann::json metrics = nlohmann::json::parse(line);
  EXPECT_TRUE(metrics["generator_active"].get<bool>()) << "active from the first episode";
  EXPECT_GT(metrics["generator_labels"].get<int>(), 0);

  std::filesystem::remove_all(run);
  const Output scratch = RunHigher("train --relabel higher --set generator.start_from=" + small);
  ASSERT_EQ(scratch.exit_code, 0) << scratch.text;
  std::ifstream scratch_config(run + "/config.json");
  EXPECT_FALSE(nlohmann::json::parse(scratch_config).contains("generator_dir"));

  std::filesystem::remove_all(run);
  const Output missing = RunHigher("train --relabel higher --set generator.start_from=no/such/dir" + small);
  EXPECT_NE(missing.exit_code, 0);
  EXPECT_NE(missing.text.find("generator.start_from: no/such/dir"), std::string::npos) << missing.text;
}

TEST(Cli, BadDatasetLinesAndOverridesAreNamed) {
  const std::string bad = testing::TempDir() + "/cli_bad_pairs.jsonl";
  {
    std::ifstream in(std::string(HIGHER_SOURCE_DIR) + "/data/datasets/random_pairs_validation.jsonl");
    std::string first;
    std::getline(in, first);
    std::ofstream out(bad);
    out << first << "\n{\"format\": \"higher.pair/1\"}\n";
  }
  const Output data = RunHigher("train-generator --data " + bad + " --epochs 1 --out " + testing::TempDir() + "/g");
  EXPECT_EQ(data.exit_code, 1);
  EXPECT_NE(data.text.find("cli_bad_pairs.jsonl:2:"), std::string::npos) << data.text;
  const Output override_key = RunHigher("train --steps 10 --out /tmp/never --set generator.min_pair=3");
  EXPECT_EQ(override_key.exit_code, 2);
  EXPECT_NE(override_key.text.find("did you mean \"min_pairs\""), std::string::npos) << override_key.text;
  const Output override_form = RunHigher("train --steps 10 --out /tmp/never --set gamma");
  EXPECT_EQ(override_form.exit_code, 2);
  EXPECT_NE(override_form.text.find("expected section.key=value"), std::string::npos) << override_form.text;
  const Output variant = RunHigher("bench compare --variants oracel --out /tmp/never");
  EXPECT_EQ(variant.exit_code, 1);
  EXPECT_NE(variant.text.find("unknown variant \"oracel\""), std::string::npos) << variant.text;
}

}  // namespace

namespace {

// The model that ships in models/default (trained by `higher train --relabel higher`, see its
// COMMAND file); these tests drive it as a user would.
const std::string kModel = std::string(HIGHER_SOURCE_DIR) + "/models/default";

// Block counts the world does not take are refused by name on every command that makes a
// world, before anything is written.
TEST(CliAgent, BadBlockCountsAreNamed) {
  const std::vector<std::string> commands = {"oracle describe --seed 1", "render --seed 1 --out a.png", "bench random",
                                             "data generate --out a.jsonl", "eval --run " + kModel,
                                             "run --run " + kModel + " \"push the red block\""};
  for (const std::string count : {"1", "9", "5-2", "3.5", "03"}) {
    // The one-digit counts on every command, the others on one.
    for (size_t c = 0; c < (count.size() == 1 ? commands.size() : 1); ++c) {
      const Output out = RunHigher(commands[c] + " --blocks " + count);
      EXPECT_EQ(out.exit_code, 2) << commands[c] << " --blocks " << count;
      EXPECT_NE(out.text.find("--blocks: expected a block count from 2 to 5, got \"" + count + "\""), std::string::npos)
          << commands[c] << ":\n" << out.text;
    }
  }
  EXPECT_FALSE(std::filesystem::exists("a.jsonl"));
}

TEST(CliAgent, RunOnTheShippedModelAchievesAnInstruction) {
  const std::string gif = testing::TempDir() + "/cli_run.gif";
  const Output out = RunHigher("run --run " + kModel + " \"move the red block into the centre\" --seed 3 --json --render " + gif);
  ASSERT_EQ(out.exit_code, 0) << out.text;
  const nlohmann::json result = nlohmann::json::parse(out.text);
  EXPECT_TRUE(result["success"]);
  EXPECT_TRUE(result["steps"].back()["done"]);
  EXPECT_LE(result["steps"].size(), result["max_steps"].get<size_t>());
  const std::string bytes = ReadText(gif);
  EXPECT_EQ(bytes.substr(0, 6), "GIF89a");
  // The GIF's logical screen: width and height, little-endian, after the signature.
  auto le16 = [](const std::string& gif_bytes, size_t at) {
    return static_cast<unsigned char>(gif_bytes[at]) | static_cast<unsigned char>(gif_bytes[at + 1]) << 8;
  };
  EXPECT_EQ(le16(bytes, 6), 320);  // the default frame
  EXPECT_EQ(le16(bytes, 8), 240);
  // --size sets the frame; a size the renderer cannot draw is refused by name.
  const Output sized = RunHigher("run --run " + kModel + " \"move the red block into the centre\" --seed 3 --size 200x150 --render " + gif);
  ASSERT_EQ(sized.exit_code, 0) << sized.text;
  const std::string small = ReadText(gif);
  EXPECT_EQ(le16(small, 6), 200);
  EXPECT_EQ(le16(small, 8), 150);
  // Sizes the renderer cannot draw, and numbers that would wrap around (#37: 4294967360x64 was
  // read as 64x64, and 1920x1080 failed only after the whole episode).
  for (const char* size : {"10x10", "1920x1080", "4294967360x64", "640x-480", "640x480x2", "x480"}) {
    const Output bad = RunHigher("run --run " + kModel + " \"move the red block into the centre\" --size " + size + " --render " + gif);
    EXPECT_EQ(bad.exit_code, 2) << size;
    EXPECT_NE(bad.text.find("--size: expected WxH, the width 64 to 1280 and the height 64 to 960"), std::string::npos) << bad.text;
  }
  const Output largest = RunHigher("run --run " + kModel + " \"move the red block into the centre\" --seed 3 --size 1280x960 --max-steps 1 --render " + gif);
  EXPECT_NE(largest.exit_code, 2) << largest.text;
  EXPECT_EQ(le16(ReadText(gif), 6), 1280);
  // A GIF or reports that cannot be written are refused before any episode, naming the path.
  const Output unwritable = RunHigher("run --run " + kModel + " \"move the red block into the centre\" --render /proc/no/such.gif");
  EXPECT_NE(unwritable.exit_code, 0);
  EXPECT_NE(unwritable.text.find("/proc/no/such.gif"), std::string::npos) << unwritable.text;
  EXPECT_EQ(unwritable.text.find("step "), std::string::npos) << unwritable.text;
  const Output eval_unwritable = RunHigher("eval --run " + kModel + " --episodes 1 --split train --out /proc/no/such");
  EXPECT_NE(eval_unwritable.exit_code, 0);
  EXPECT_NE(eval_unwritable.text.find("/proc/no/such"), std::string::npos) << eval_unwritable.text;
}

// A command that parses but is longer than the agent reads is refused before a scene is drawn,
// with the goal's shortest wording (it failed after "scene N:" before).
TEST(CliAgent, RunRefusesACommandLongerThanTheAgentReadsBeforeTheScene) {
  const Output out = RunHigher("run --run " + kModel +
                               " \"slide the red block so that it ends up on the left side of the blue block\"");
  EXPECT_EQ(out.exit_code, 2) << out.text;
  EXPECT_NE(out.text.find("longer than this agent reads; say it shorter, e.g. \"push the red block left of the blue block\""),
            std::string::npos) << out.text;
  EXPECT_EQ(out.text.find("scene "), std::string::npos) << out.text;
}

TEST(CliAgent, RunRefusesAMisspelledWordWithTheSuggestion) {
  const Output out = RunHigher("run --run " + kModel + " \"push the red blok left of the blue block\"");
  EXPECT_EQ(out.exit_code, 2);
  EXPECT_NE(out.text.find("did you mean \"block\""), std::string::npos) << out.text;
  // And the whole command it would take.
  EXPECT_NE(out.text.find("did you mean: \"push the red block left of the blue block\"?"), std::string::npos) << out.text;
  EXPECT_EQ(Lines(out.text), 1) << out.text;  // one line, as instruction files say it
}

TEST(CliAgent, ShellRunsAScriptedSessionFromPipedInput) {
  const std::string png = testing::TempDir() + "/cli_shell.png";
  const std::string script = testing::TempDir() + "/cli_shell.txt";
  {
    std::ofstream out(script);
    // "quit now" is not quit (#37: a line that began with "quit" ended the shell).
    out << "help\nquit now\n\ndescribe\nmove the red block into the centre\npush the red blok\nrender " << png
        << "\nrender bad\x1b[2Jname.png\nreset 7\nreset seven\n" << std::string(5000, 'x') << "\n\x01\xff\xfe binary\x7f\nquit\nhelp\n";
  }
  const Output out = RunHigher("shell --run " + kModel + " --seed 3 < " + script);
  ASSERT_EQ(out.exit_code, 0) << out.text;
  for (const char* expected : {"scene 3:", "reset [SEED]", "true now:", "step  1", "did you mean \"block\"",
                               "wrote " , "scene 7:", "reset: expected a seed",
                               "a line of 5000 bytes (expected at most 4096)",
                               "render: expected a file name without control bytes, got \"bad\\x1b[2Jname.png\""}) {
    EXPECT_NE(out.text.find(expected), std::string::npos) << expected << "\n" << out.text;
  }
  EXPECT_EQ(ReadText(png).substr(1, 3), "PNG");
  // Nothing after quit runs: help is printed once.
  EXPECT_EQ(out.text.find("reset [SEED]"), out.text.rfind("reset [SEED]"));
}

TEST(CliAgent, EvalWritesItsReportsAndNamesEveryBadInstructionLine) {
  const std::string dir = testing::TempDir() + "/cli_eval";
  std::filesystem::remove_all(dir);
  const Output out = RunHigher("eval --run " + kModel + " --episodes 30 --split heldout-goals --out " + dir);
  ASSERT_EQ(out.exit_code, 0) << out.text;
  const nlohmann::json report = nlohmann::json::parse(ReadText(dir + "/eval.json"));
  EXPECT_EQ(report["format"], "higher.eval/1");
  const nlohmann::json& split = report["splits"]["heldout-goals"];
  for (const char* field : {"success", "success_ci95", "by_kind", "by_kind_ci95", "by_relation", "mean_steps_to_success"}) {
    EXPECT_TRUE(split.contains(field)) << field;
  }
  EXPECT_EQ(split["episodes"], 30);
  EXPECT_NE(ReadText(dir + "/eval.md").find("## heldout-goals"), std::string::npos);

  const std::string lines = testing::TempDir() + "/cli_eval_instructions.txt";
  std::ofstream(lines) << "# mine\nmove the red block into the centre\npush the green cube behnd the blue cube\n"
                        << "push the red blok\x01 left of the blue block\n";
  const Output bad = RunHigher("eval --run " + kModel + " --episodes 2 --instructions " + lines + " --out " + dir);
  EXPECT_EQ(bad.exit_code, 2);
  EXPECT_NE(bad.text.find("cli_eval_instructions.txt:3:"), std::string::npos) << bad.text;
  EXPECT_NE(bad.text.find("did you mean: \"push the green cube behind the blue cube\"?"), std::string::npos) << bad.text;
  EXPECT_NE(bad.text.find("cli_eval_instructions.txt:4:"), std::string::npos) << bad.text;
  EXPECT_EQ(bad.text.find('\x01'), std::string::npos) << "a control character is never echoed raw";
  EXPECT_NE(bad.text.find("--skip-bad"), std::string::npos) << bad.text;

  // --skip-bad: the same report of the bad lines, and the good one evaluated.
  const Output skipped =
      RunHigher("eval --run " + kModel + " --episodes 2 --instructions " + lines + " --skip-bad --out " + dir);
  ASSERT_EQ(skipped.exit_code, 0) << skipped.text;
  EXPECT_NE(skipped.text.find("cli_eval_instructions.txt:4:"), std::string::npos) << skipped.text;
  const nlohmann::json evaluated = nlohmann::json::parse(ReadText(dir + "/eval.json"));
  EXPECT_EQ(evaluated["splits"]["instructions"]["episodes"], 2) << evaluated.dump();
}

// An exported model stays as shipped: eval without --out writes runs/eval-NAME (below the
// working directory) and says so (#21: `eval --run models/default` rewrote the shipped eval.md).
TEST(CliAgent, EvalLeavesAnExportedModelAsShipped) {
  const std::string dir = testing::TempDir() + "/cli_eval_shipped";
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  std::filesystem::copy(kModel, dir + "/model", std::filesystem::copy_options::recursive);
  const std::string shipped = ReadText(dir + "/model/eval.md");
  const Output out =
      RunShellCommand("cd " + dir + " && " + HIGHER_BINARY + " eval --run model --episodes 2 --split train 2>&1");
  const std::string& text = out.text;
  EXPECT_EQ(out.exit_code, 0) << text;
  EXPECT_NE(text.find("model is an exported model and stays as shipped; the reports go to runs/eval-model"), std::string::npos)
      << text;
  EXPECT_EQ(ReadText(dir + "/model/eval.md"), shipped);
  EXPECT_TRUE(std::filesystem::exists(dir + "/runs/eval-model/eval.json"));

  // The 3-block model in scenes of 5 blocks: its report says so, in a folder of its own.
  const Output five =
      RunShellCommand("cd " + dir + " && " + HIGHER_BINARY + " eval --run model --blocks 5 --episodes 4 --split train 2>&1");
  ASSERT_EQ(five.exit_code, 0) << five.text;
  EXPECT_NE(five.text.find("the reports go to runs/eval-model/blocks-5"), std::string::npos) << five.text;
  const nlohmann::json report = nlohmann::json::parse(ReadText(dir + "/runs/eval-model/blocks-5/eval.json"));
  EXPECT_EQ(report["blocks"], 5);
  EXPECT_EQ(report["trained_blocks"], 3);
  EXPECT_EQ(report["splits"]["train"]["episodes"], 4);
  EXPECT_NE(ReadText(dir + "/runs/eval-model/blocks-5/eval.md").find("scenes of 5 blocks (trained with 3)"), std::string::npos);
  EXPECT_EQ(nlohmann::json::parse(ReadText(dir + "/runs/eval-model/eval.json"))["blocks"], 3);
}

// A failure GIF that cannot be written loses neither the reports nor the figures: eval writes
// eval.json and eval.md, names the GIF, and exits 1 (#37: one output's failure lost the others).
TEST(CliAgent, EvalWritesItsReportsWhenAGifCannotBeWritten) {
  namespace fs = std::filesystem;
  const std::string dir = testing::TempDir() + "/cli_eval_gif_fails";
  fs::remove_all(dir);
  // Every GIF name this evaluation could use is taken by a folder, so no GIF can be renamed into place.
  for (int e = 0; e < 20; ++e) fs::create_directories(dir + "/gifs/train_" + std::to_string(e) + ".gif");
  const Output out = RunHigher("eval --run " + kModel + " --episodes 20 --split train --max-failures 1 --render-failures " +
                               dir + "/gifs --out " + dir + "/reports");
  EXPECT_EQ(out.exit_code, 1) << out.text;
  EXPECT_NE(out.text.find("a failure GIF was not written"), std::string::npos) << out.text;
  EXPECT_TRUE(fs::exists(dir + "/reports/eval.json")) << out.text;
  EXPECT_TRUE(fs::exists(dir + "/reports/eval.md"));
}

// The recorded figures of the shipped models are what a user gets: 300 held-out episodes
// reproduce each within 0.05 (the scenes are fixed; the tolerance covers libtorch's arithmetic
// differing across CPUs). models/blocks_2-5 records scenes of 5 blocks in eval.json and of each
// other count in blocks-N/.
TEST(CliAgent, ShippedModelsReachTheirRecordedHeldOutSuccess) {
  const std::string mixed = std::string(HIGHER_SOURCE_DIR) + "/models/blocks_2-5";
  const struct {
    std::string model, report;
    int blocks;
  } recordings[] = {{kModel, kModel + "/eval.json", 3},
                    {mixed, mixed + "/eval.json", 5},
                    {mixed, mixed + "/blocks-2/eval.json", 2}};
  for (const auto& recording : recordings) {
    const nlohmann::json recorded = nlohmann::json::parse(ReadText(recording.report));
    ASSERT_EQ(recorded["episodes_per_split"].get<int>(), 300) << recording.report;
    ASSERT_EQ(recorded.value("blocks", 3), recording.blocks) << recording.report;  // reports before --blocks had 3
    const std::string dir = testing::TempDir() + "/cli_eval_shipped";
    const Output out = RunHigher("eval --run " + recording.model + " --blocks " + std::to_string(recording.blocks) +
                                 " --episodes 300 --split heldout-goals --json --out " + dir);
    ASSERT_EQ(out.exit_code, 0) << out.text;
    const nlohmann::json measured = nlohmann::json::parse(out.text);
    EXPECT_NEAR(measured["splits"]["heldout-goals"]["success"].get<double>(),
                recorded["splits"]["heldout-goals"]["success"].get<double>(), 0.05)
        << recording.report;
  }
}

// export writes the model directory whole (issue #19: onto a full disk it left agent.bin without
// the generator, and run accepted it): a failed export leaves the old directory as it was.
TEST(CliAgent, ExportWritesTheModelWholeOrNotAtAll) {
  namespace fs = std::filesystem;
  const std::string out = testing::TempDir() + "/cli_export";
  fs::remove_all(out);
  const Output made = RunHigher("export --run " + kModel + " --out " + out);
  ASSERT_EQ(made.exit_code, 0) << made.text;
  for (const char* file : {"agent.bin", "config.json", "metrics.jsonl", "generator/generator.json"}) {
    EXPECT_TRUE(fs::exists(out + "/" + file)) << file;
  }
  const std::string broken = testing::TempDir() + "/cli_export_broken_run";
  fs::remove_all(broken);
  fs::create_directories(broken);
  std::ofstream(broken + "/config.json") << "{}";
  const Output failed = RunHigher("export --run " + broken + " --out " + out);
  EXPECT_NE(failed.exit_code, 0) << failed.text;
  EXPECT_TRUE(fs::exists(out + "/agent.bin"));
  EXPECT_TRUE(fs::exists(out + "/generator/generator.json"));
  for (const auto& entry : fs::directory_iterator(testing::TempDir())) {
    EXPECT_EQ(entry.path().filename().string().find("cli_export.export."), std::string::npos) << entry.path();
  }
}

// export replaces only an earlier export (#37: `--out PARENT` deleted the run and a file beside
// it; `--out RUN` deleted its checkpoint): anything else is refused by name and left as it was.
TEST(CliAgent, ExportReplacesOnlyAnEarlierExport) {
  namespace fs = std::filesystem;
  const std::string parent = testing::TempDir() + "/cli_export_parent";
  fs::remove_all(parent);
  fs::create_directories(parent);
  const std::string run = parent + "/runA";
  fs::copy(kModel, run, fs::copy_options::recursive);
  for (const char* file : {"checkpoint.bin", "commands.txt", "tokenizer.model"}) std::ofstream(run + "/" + file) << "mine";
  std::ofstream(parent + "/notes.txt") << "mine";
  auto files_of = [](const std::string& dir) {
    std::vector<std::string> names;
    for (const auto& entry : fs::recursive_directory_iterator(dir)) names.push_back(entry.path().string());
    std::sort(names.begin(), names.end());
    return names;
  };
  const std::vector<std::string> before = files_of(parent);
  for (const std::string& out : {parent, run, parent + "/notes.txt", parent + "/"}) {
    const Output refused = RunHigher("export --run " + run + " --out " + out);
    EXPECT_NE(refused.exit_code, 0) << out << ": " << refused.text;
    EXPECT_NE(refused.text.find("export --out " + fs::path(parent).lexically_normal().string()), std::string::npos)
        << refused.text;
    EXPECT_EQ(Lines(refused.text), 1) << refused.text;
    EXPECT_EQ(files_of(parent), before) << out;
  }
  // A folder being trained (its lock) is not an export either.
  const std::string training = parent + "/training";
  fs::create_directories(training);
  std::ofstream(training + "/.lock") << "123";
  EXPECT_NE(RunHigher("export --run " + kModel + " --out " + training).exit_code, 0);
  EXPECT_TRUE(fs::exists(training + "/.lock"));

  // An earlier export, with eval's reports beside it, is replaced; one with a file of the user's is not.
  const std::string model = parent + "/model";
  ASSERT_EQ(RunHigher("export --run " + kModel + " --out " + model).exit_code, 0);
  EXPECT_EQ(fs::status(model).permissions() & fs::perms::others_read, fs::perms::others_read);
  fs::copy(kModel + "/eval.json", model + "/eval.json");
  fs::create_directories(model + "/blocks-5");  // eval's reports in scenes of another count
  fs::copy(kModel + "/eval.md", model + "/blocks-5/eval.md");
  const Output again = RunHigher("export --run " + kModel + " --out " + model + "/");
  EXPECT_EQ(again.exit_code, 0) << again.text;
  EXPECT_FALSE(fs::exists(model + "/eval.json"));
  EXPECT_FALSE(fs::exists(model + "/blocks-5"));
  // A file of the user's in a report folder keeps the export out.
  fs::create_directories(model + "/blocks-4");
  std::ofstream(model + "/blocks-4/notes.txt") << "mine";
  const Output in_reports = RunHigher("export --run " + kModel + " --out " + model);
  EXPECT_NE(in_reports.exit_code, 0);
  EXPECT_NE(in_reports.text.find("blocks-4/notes.txt"), std::string::npos) << in_reports.text;
  fs::remove_all(model + "/blocks-4");
  std::ofstream(model + "/README.md") << "mine";
  const Output kept = RunHigher("export --run " + kModel + " --out " + model);
  EXPECT_NE(kept.exit_code, 0);
  EXPECT_NE(kept.text.find("README.md"), std::string::npos) << kept.text;
  EXPECT_TRUE(fs::exists(model + "/README.md"));
  for (const auto& entry : fs::directory_iterator(parent)) {
    EXPECT_EQ(entry.path().filename().string().find(".export."), std::string::npos) << entry.path();
    EXPECT_EQ(entry.path().filename().string().find(".old."), std::string::npos) << entry.path();
  }
}

// The memory estimate train checks before it starts covers what the run really takes, the
// checkpoint written at its end included (#37: 3M states peaked at 1.99 GB against 0.72 GB
// estimated, and 50M were let through to the kernel's out-of-memory kill).
TEST(CliTrain, TheMemoryEstimateCoversTheRunsPeak) {
  const Output out = RunShellCommand(std::string(HIGHER_BINARY) +
                                     " bench memory --relabel oracle --capacity 1000000 --steps 100 --json 2>/dev/null");
  ASSERT_EQ(out.exit_code, 0) << out.text;
  const nlohmann::json run = nlohmann::json::parse(out.text)["runs"].at(0);
  EXPECT_GE(run["estimate_over_peak"].get<double>(), 1.0) << run.dump();
  EXPECT_LE(run["estimate_over_peak"].get<double>(), 1.5) << run.dump();  // and is not far above it
}

// A truncated file of a generator directory is named (issue #19: a truncated tokenizer.model was
// blamed on the network's shapes, a truncated generator.bin gave torch's zip error alone).
TEST(CliAgent, DescribeNamesATruncatedGeneratorFile) {
  namespace fs = std::filesystem;
  const std::string dir = testing::TempDir() + "/cli_truncated_generator";
  for (const std::string file : {"tokenizer.model", "generator.bin"}) {
    fs::remove_all(dir);
    fs::create_directories(dir);
    for (const auto& entry : fs::directory_iterator(kModel + "/generator")) fs::copy(entry.path(), dir + "/" + entry.path().filename().string());
    const std::string bytes = ReadText(dir + "/" + file);
    std::ofstream(dir + "/" + file, std::ios::binary | std::ios::trunc) << bytes.substr(0, bytes.size() / 3);
    const Output out = RunHigher("describe --run " + dir + " --seed 1");
    EXPECT_NE(out.exit_code, 0) << out.text;
    EXPECT_NE(out.text.find(dir + "/" + file + ": "), std::string::npos) << out.text;
    EXPECT_EQ(Lines(out.text), 1) << out.text;
  }
  // One byte changed, the size kept (#37: a generator.bin with a bad CRC loaded and described
  // with changed probabilities): the checksum generator.json records names the file.
  fs::remove_all(dir);
  fs::copy(kModel + "/generator", dir);
  std::string bytes = ReadText(dir + "/generator.bin");
  bytes[bytes.size() / 2] ^= 0x01;
  std::ofstream(dir + "/generator.bin", std::ios::binary | std::ios::trunc) << bytes;
  const Output flipped = RunHigher("describe --run " + dir + " --seed 1");
  EXPECT_NE(flipped.exit_code, 0) << flipped.text;
  EXPECT_NE(flipped.text.find(dir + "/generator.bin: its bytes differ from those generator.json records"), std::string::npos)
      << flipped.text;
  // shell names it too, and goes on without it.
  const std::string model = testing::TempDir() + "/cli_flipped_model";
  fs::remove_all(model);
  fs::copy(kModel, model, fs::copy_options::recursive);
  fs::copy(dir + "/generator.bin", model + "/generator/generator.bin", fs::copy_options::overwrite_existing);
  const Output shell = RunShellCommand("echo quit | " + std::string(HIGHER_BINARY) + " shell --run " + model + " 2>&1");
  EXPECT_EQ(shell.exit_code, 0) << shell.text;
  EXPECT_NE(shell.text.find("shell: " + model + "/generator/generator.bin: its bytes differ"), std::string::npos) << shell.text;
}

// bench compare on a tiny budget: its JSON alone on stdout, and the page of its runs, one group
// of curves per variant, named by its folder.
TEST(CliReport, BenchCompareWritesItsFiguresAndThePageOfItsRuns) {
  const std::string dir = testing::TempDir() + "/cli_bench_compare";
  std::filesystem::remove_all(dir);
  const Output out = RunShellCommand(std::string(HIGHER_BINARY) +
                                     " bench compare --steps 1000 --seeds 0 --variants none,oracle --json --out " + dir +
                                     " --set agent.eval_every=500 --set agent.eval_episodes=8 --set env.num_blocks=2"
                                     " --set agent.learning_starts=200 --set agent.num_envs=4 2>/dev/null");
  ASSERT_EQ(out.exit_code, 0) << out.text;
  const nlohmann::json figures = nlohmann::json::parse(out.text);
  EXPECT_TRUE(figures["variants"].contains("none"));
  EXPECT_TRUE(figures["variants"].contains("oracle"));
  const std::string page = ReadText(dir + "/report/index.html");
  EXPECT_NE(page.find("<td>" + dir + "/oracle/seed0</td>"), std::string::npos);
  EXPECT_NE(page.find("<td>" + dir + "/none/seed0</td>"), std::string::npos);
  EXPECT_TRUE(std::filesystem::exists(dir + "/report/kinds.png"));
  // Curves are named by the runs' paths below their shared folder.
  const Output points = RunHigher("plot " + dir + "/none/seed0 " + dir + "/oracle/seed0 --json");
  ASSERT_EQ(points.exit_code, 0) << points.text;
  const nlohmann::json curves = nlohmann::json::parse(points.text);
  ASSERT_EQ(curves.size(), 2u);
  EXPECT_EQ(curves[0]["label"], "none: none/seed0");
  EXPECT_EQ(curves[1]["label"], "oracle: oracle/seed0");
  // Run again into the same --out: the finished runs of this config are reused; with another
  // config they are trained again (#37: a gamma=0.5 run was reported as the gamma=0.7 one).
  const std::string settings = " --steps 1000 --seeds 0 --variants none --json --out " + dir +
                               " --set agent.eval_every=500 --set agent.eval_episodes=8 --set env.num_blocks=2"
                               " --set agent.learning_starts=200 --set agent.num_envs=4";
  const Output again = RunShellCommand(std::string(HIGHER_BINARY) + " bench compare" + settings + " 2>&1 >/dev/null");
  EXPECT_EQ(again.exit_code, 0) << again.text;
  EXPECT_EQ(again.text.find("trained with another config"), std::string::npos) << again.text;
  const Output other = RunShellCommand(std::string(HIGHER_BINARY) + " bench compare" + settings +
                                       " --set agent.gamma=0.7 2>&1 >/dev/null");
  EXPECT_EQ(other.exit_code, 0) << other.text;
  EXPECT_NE(other.text.find(dir + "/none/seed0 was trained with another config; training it again"), std::string::npos)
      << other.text;
  EXPECT_NE(ReadText(dir + "/none/seed0/config.json").find("\"gamma\": 0.7"), std::string::npos);
}

// The ladder from the paper's recipe to the default (docs/higher.md): every rung, the variant
// without the grammar and the default with the text decoder train on a short budget; the recipe writes text from scratch, and
// the last rung's run is the default HIGhER run's, config for config.
TEST(CliBench, EveryLadderRungTrainsAndTheLastIsTheDefault) {
  const std::string dir = testing::TempDir() + "/cli_bench_ladder";
  std::filesystem::remove_all(dir);
  const std::string variants =
      "higher-paper,ladder-1-all-states,ladder-2-colour-augment,ladder-3-parse,ladder-4-consistent-reward,"
      "ladder-5-pretrained,ladder-6-goal-decoder,ladder-7-transition-start,ladder-8-paraphrase,higher,higher-no-grammar,"
      "higher-text-decoder";
  const Output out = RunShellCommand(std::string(HIGHER_BINARY) + " bench compare --steps 600 --seeds 0 --variants " +
                                     variants + " --json --out " + dir +
                                     " --set agent.eval_every=600 --set agent.eval_episodes=4"
                                     " --set agent.learning_starts=200 --set generator.min_pairs=5"
                                     " --set generator.round_steps_per_work=0 --set generator.max_round_steps=20 2>/dev/null");
  ASSERT_EQ(out.exit_code, 0) << out.text;
  const nlohmann::json figures = nlohmann::json::parse(out.text);
  auto run_config = [&](const std::string& variant) {
    return nlohmann::json::parse(ReadText(dir + "/" + variant + "/seed0/config.json"));
  };
  // Every rung's generator trained; those without a parse requirement or with a pretrained
  // generator relabel already (an untrained text decoder's text rarely parses).
  for (const std::string variant : {"higher-paper", "ladder-1-all-states", "ladder-2-colour-augment", "ladder-3-parse",
                                    "ladder-4-consistent-reward", "ladder-5-pretrained", "ladder-6-goal-decoder",
                                    "ladder-7-transition-start", "ladder-8-paraphrase", "higher-no-grammar",
                                    "higher-text-decoder"}) {
    ASSERT_TRUE(figures["variants"].contains(variant)) << variant;
    const std::vector<std::string> lines = higher::MetricsWithoutWallTime(dir + "/" + variant + "/seed0");
    ASSERT_FALSE(lines.empty()) << variant;
    const nlohmann::json last = nlohmann::json::parse(lines.back());
    EXPECT_TRUE(last["generator_active"].get<bool>()) << variant;
    EXPECT_GT(last["generator_steps"].get<int64_t>(), 0) << variant;
    if (variant == "higher-paper" || variant == "ladder-5-pretrained" || variant == "ladder-8-paraphrase" ||
        variant == "higher-no-grammar" || variant == "higher-text-decoder") {
      EXPECT_GT(last["relabel_share"].get<double>(), 0) << variant << " relabelled nothing";
    }
  }
  EXPECT_EQ(run_config("higher-paper")["generator"]["decoder"], "text");
  EXPECT_EQ(run_config("higher-paper")["generator"]["start_from"], "");
  EXPECT_EQ(run_config("higher-paper")["generator"]["paraphrase"], false);
  EXPECT_EQ(run_config("ladder-8-paraphrase"), run_config("higher"));
  EXPECT_EQ(run_config("higher-no-grammar")["generator"]["decoder"], "text");
  EXPECT_EQ(run_config("higher-no-grammar")["generator"]["require_parse"], false);
  EXPECT_EQ(run_config("higher-no-grammar")["generator"]["paraphrase"], false);
  // The text decoder in the default's place: its text parsed and said again.
  EXPECT_EQ(run_config("higher-text-decoder")["generator"]["decoder"], "text");
  EXPECT_EQ(run_config("higher-text-decoder")["generator"]["require_parse"], true);
  EXPECT_EQ(run_config("higher-text-decoder")["generator"]["paraphrase"], true);
}

TEST(CliAgent, CompareAndPlotReadRuns) {
  const Output table = RunHigher("compare " + kModel + " --json");
  ASSERT_EQ(table.exit_code, 0) << table.text;
  const nlohmann::json rows = nlohmann::json::parse(table.text);
  ASSERT_EQ(rows.size(), 1u);
  EXPECT_EQ(rows[0]["relabel"], "higher");
  const std::string png = testing::TempDir() + "/cli_curves.png";
  const Output plot = RunHigher("plot " + kModel + " " + kModel + " --out " + png);
  ASSERT_EQ(plot.exit_code, 0) << plot.text;
  const std::string bytes = ReadText(png);
  ASSERT_GT(bytes.size(), 24u);
  EXPECT_EQ(bytes.substr(1, 3), "PNG");
  // IHDR: width and height, big-endian, after the signature and the chunk header.
  auto be32 = [&](size_t at) {
    return (static_cast<unsigned char>(bytes[at]) << 24) | (static_cast<unsigned char>(bytes[at + 1]) << 16) |
           (static_cast<unsigned char>(bytes[at + 2]) << 8) | static_cast<unsigned char>(bytes[at + 3]);
  };
  EXPECT_EQ(be32(16), 960);
  EXPECT_EQ(be32(20), 600);
  EXPECT_FALSE(std::filesystem::exists(png + ".tmp.png"));
  const Output missing = RunHigher("plot " + testing::TempDir() + " --out " + png);
  EXPECT_EQ(missing.exit_code, 1);
  EXPECT_NE(missing.text.find("no metrics.jsonl"), std::string::npos) << missing.text;

  // One curve per goal kind, of any per-kind figure; any numeric field, nested ones included.
  const Output by_kind = RunHigher("plot " + kModel + " --metric generator_precision --by-kind --out " + png);
  ASSERT_EQ(by_kind.exit_code, 0) << by_kind.text;
  EXPECT_NE(by_kind.text.find("(3 curves, generator_precision by kind)"), std::string::npos) << by_kind.text;
  // --by-kind with the default metric (one kind's success) plots that success for every kind.
  const Output default_by_kind = RunHigher("plot " + kModel + " --by-kind --out " + png);
  ASSERT_EQ(default_by_kind.exit_code, 0) << default_by_kind.text;
  EXPECT_NE(default_by_kind.text.find("(3 curves,"), std::string::npos) << default_by_kind.text;
  const Output nested = RunHigher("plot " + kModel + " --metric time_s.learn --out " + png);
  EXPECT_EQ(nested.exit_code, 0) << nested.text;
  const Output no_kinds = RunHigher("plot " + kModel + " --metric mean_q --by-kind --out " + png);
  EXPECT_EQ(no_kinds.exit_code, 1);
  EXPECT_NE(no_kinds.text.find("no \"mean_q_by_kind\""), std::string::npos) << no_kinds.text;
}

}  // namespace

namespace {

// A small training run, started as a child process so that the test can signal it.
// `more` are further arguments; stderr goes to `errors` (default: nowhere).
pid_t StartTraining(const std::string& dir, int64_t steps, bool resume, std::vector<std::string> more = {},
                    const std::string& errors = "/dev/null") {
  std::vector<std::string> args = {HIGHER_BINARY, "train", "--relabel", "oracle", "--steps", std::to_string(steps),
                                   "--out", dir, "--set", "env.num_blocks=2",
                                   "--set", R"(env.task_weights={"relation": 0, "region": 1, "near": 0})",
                                   "--set", "agent.eval_every=1000", "--set", "agent.eval_episodes=16",
                                   "--set", "agent.replay_capacity=20000", "--set", "agent.learning_starts=200",
                                   "--set", "agent.num_envs=4"};
  if (resume) args.push_back("--resume");
  args.insert(args.end(), more.begin(), more.end());
  const pid_t pid = higher::StartChild(args, errors);
  EXPECT_GT(pid, 0) << "cannot start " << HIGHER_BINARY;
  return pid;
}

int MetricLines(const std::string& dir) {
  std::ifstream in(dir + "/metrics.jsonl");
  int lines = 0;
  for (std::string line; std::getline(in, line);) lines += !line.empty();
  return lines;
}

// Waits (up to a minute) until the run has written `lines` evaluations.
bool WaitForMetrics(const std::string& dir, int lines) {
  for (int i = 0; i < 600 && MetricLines(dir) < lines; ++i) usleep(100000);
  return MetricLines(dir) >= lines;
}

// SIGINT saves a checkpoint and exits 130; SIGKILL at any moment leaves the last complete
// checkpoint, from which --resume finishes the run with one metrics line per evaluation.
TEST(CliReliability, InterruptAndKillThenResumeFinishTheRun) {
  const std::string dir = testing::TempDir() + "/cli_kill_resume";
  std::filesystem::remove_all(dir);
  pid_t pid = StartTraining(dir, 1000000, false);
  ASSERT_TRUE(WaitForMetrics(dir, 1));
  kill(pid, SIGINT);
  EXPECT_EQ(WaitExit(pid), 130);
  const Output evaluated = RunHigher("eval --run " + dir + " --episodes 4 --split train --out " + dir + "/e");
  EXPECT_EQ(evaluated.exit_code, 0) << evaluated.text;

  // Stopped by SIGTERM (it checkpoints as SIGINT does), then killed twice, mid-run (sometimes
  // mid-checkpoint: checkpoints follow each evaluation).
  for (const int signal : {SIGTERM, SIGKILL, SIGKILL}) {
    const int before = MetricLines(dir);
    pid = StartTraining(dir, 1000000, true);
    ASSERT_TRUE(WaitForMetrics(dir, before + 1));
    usleep(50000 * (before % 3 + 1));
    kill(pid, signal);
    EXPECT_EQ(WaitExit(pid), signal == SIGTERM ? 130 : 128 + SIGKILL);
  }
  pid = StartTraining(dir, 8000, true);
  EXPECT_EQ(WaitExit(pid), 0);
  std::ifstream in(dir + "/metrics.jsonl");
  int64_t previous = 0;
  for (std::string line; std::getline(in, line);) {
    const int64_t steps = nlohmann::json::parse(line)["env_steps"];
    EXPECT_GT(steps, previous) << line;
    previous = steps;
  }
  EXPECT_EQ(previous, 8000);
  // Each start and resume is recorded, with its command line as given.
  const std::string commands = ReadText(dir + "/commands.txt");
  int starts = 0, resumes = 0;
  std::istringstream command_lines(commands);
  for (std::string line; std::getline(command_lines, line);) {
    if (line.rfind("# ", 0) == 0) {
      ++starts;
      resumes += line.find(", resumed at ") != std::string::npos;
    } else {
      EXPECT_NE(line.find("higher train --relabel oracle --steps "), std::string::npos) << line;
    }
  }
  EXPECT_EQ(starts, 5) << commands;
  EXPECT_EQ(resumes, 4) << commands;

  // And the run is the one that was never stopped: the same metrics, wall time aside.
  const std::string straight = dir + "_straight";
  std::filesystem::remove_all(straight);
  EXPECT_EQ(WaitExit(StartTraining(straight, 8000, false)), 0);
  EXPECT_EQ(higher::MetricsWithoutWallTime(dir), higher::MetricsWithoutWallTime(straight));
}

// The PID the launcher's stderr gave rank `rank` last ("train: rank 1 is PID N"); -1 if none yet.
pid_t LastRankPid(const std::string& errors, int rank) {
  const std::string text = ReadText(errors), key = "train: rank " + std::to_string(rank) + " is PID ";
  const size_t at = text.rfind(key);
  return at == std::string::npos ? -1 : std::stoi(text.substr(at + key.size()));
}

// train --workers 2: rank 1 killed with SIGKILL mid-run; rank 0 stops within --rank-timeout
// naming it, and --resume on two workers finishes the run from the last checkpoint.
TEST(CliDistributed, AKilledRankStopsTheOtherByNameAndTheRunResumes) {
  const std::string dir = testing::TempDir() + "/cli_workers";
  const std::string errors = testing::TempDir() + "/cli_workers.stderr";
  std::filesystem::remove_all(dir);
  const std::vector<std::string> workers = {"--workers", "2", "--rank-timeout", "10"};
  pid_t pid = StartTraining(dir, 1000000, false, workers, errors);
  ASSERT_TRUE(WaitForMetrics(dir, 1));
  // The metrics line comes before its checkpoint, which needs rank 1's state: kill after it.
  for (int i = 0; i < 600 && !std::filesystem::exists(dir + "/checkpoint.bin"); ++i) usleep(100000);
  ASSERT_TRUE(std::filesystem::exists(dir + "/checkpoint.bin"));
  const pid_t rank1 = LastRankPid(errors, 1);
  ASSERT_GT(rank1, 0) << ReadText(errors);
  const auto killed = std::chrono::steady_clock::now();
  kill(rank1, SIGKILL);
  EXPECT_NE(WaitExit(pid), 0);
  EXPECT_LT(std::chrono::steady_clock::now() - killed, std::chrono::seconds(20));
  const std::string ended = ReadText(errors);
  EXPECT_NE(ended.find("rank 1 (PID " + std::to_string(rank1) + ") was killed by signal 9"), std::string::npos) << ended;
  EXPECT_NE(ended.find("rank 0: "), std::string::npos) << ended;
  EXPECT_NE(ended.find("rank 1 ended or the network broke"), std::string::npos) << ended;

  EXPECT_EQ(WaitExit(StartTraining(dir, 6000, true, workers, errors)), 0) << ReadText(errors);
  const std::vector<std::string> lines = higher::MetricsWithoutWallTime(dir);
  ASSERT_FALSE(lines.empty());
  EXPECT_EQ(nlohmann::json::parse(lines.back())["env_steps"], 6000);
  // The two processes' networks are the same bits: the checkpoint holds each rank's checksum of
  // its weights (rank 0's meta, and rank 1's inside its section), and they agree.
  const std::vector<std::string> checksums = WeightChecksums(dir);
  ASSERT_EQ(checksums.size(), 2u);
  EXPECT_EQ(checksums[0], checksums[1]);
  // The run records the command as launched, not the ranks' own arguments.
  const std::string commands = ReadText(dir + "/commands.txt");
  EXPECT_NE(commands.find(" --workers 2 --rank-timeout 10"), std::string::npos) << commands;
  EXPECT_EQ(commands.find("--world-size"), std::string::npos) << commands;
  // On one process instead, the two-rank run is refused by name.
  const Output single = RunHigher("train --steps 8000 --resume --out " + dir);
  EXPECT_NE(single.text.find("was trained on 2 ranks; resume it with --workers 2"), std::string::npos) << single.text;
}

// train --workers 2 --max-restarts 2: rank 1 SIGKILLed twice, each time after a checkpoint; the
// launcher restarts the group from the last checkpoint each time, the run ends as an
// uninterrupted one, and commands.txt records each restart with its cause.
TEST(CliDistributed, AGroupRestartsItselfFromItsCheckpointWhenARankDies) {
  const std::string dir = testing::TempDir() + "/cli_workers_restarts", straight = dir + "_straight";
  const std::string errors = dir + ".stderr";
  std::filesystem::remove_all(dir);
  std::filesystem::remove_all(straight);
  const std::vector<std::string> workers = {"--workers", "2", "--rank-timeout", "10", "--seed", "4"};
  std::vector<std::string> restarting = workers;
  restarting.insert(restarting.end(), {"--max-restarts", "2"});
  const pid_t launcher = StartTraining(dir, 6000, false, restarting, errors);
  for (int kill_number = 1; kill_number <= 2; ++kill_number) {
    // Kill the rank started last, once its group has written a checkpoint of its own.
    const int lines = MetricLines(dir);
    ASSERT_TRUE(WaitForMetrics(dir, lines + 1)) << ReadText(errors);
    const auto written = std::filesystem::exists(dir + "/checkpoint.bin") ? std::filesystem::last_write_time(dir + "/checkpoint.bin")
                                                                           : std::filesystem::file_time_type::min();
    for (int i = 0; i < 600 && (!std::filesystem::exists(dir + "/checkpoint.bin") ||
                                std::filesystem::last_write_time(dir + "/checkpoint.bin") == written); ++i) {
      usleep(100000);
    }
    const pid_t rank1 = LastRankPid(errors, 1);
    ASSERT_GT(rank1, 0) << ReadText(errors);
    kill(rank1, SIGKILL);
    for (int i = 0; i < 300 && LastRankPid(errors, 1) == rank1; ++i) usleep(100000);  // the restart
    ASSERT_NE(LastRankPid(errors, 1), rank1) << "no restart after kill " << kill_number << ":\n" << ReadText(errors);
  }
  EXPECT_EQ(WaitExit(launcher), 0) << ReadText(errors);
  const std::string said = ReadText(errors);
  EXPECT_NE(said.find("train --workers: restart 1 of 2 after rank 1 (PID "), std::string::npos) << said;
  EXPECT_NE(said.find("train --workers: restart 2 of 2 after rank 1 (PID "), std::string::npos) << said;
  const std::string commands = ReadText(dir + "/commands.txt");
  EXPECT_NE(commands.find(", restart 1 of 2 after rank 1 (PID "), std::string::npos) << commands;
  EXPECT_NE(commands.find(", restart 2 of 2 after rank 1 (PID "), std::string::npos) << commands;
  EXPECT_NE(commands.find("was killed by signal 9 (Killed)"), std::string::npos) << commands;

  EXPECT_EQ(WaitExit(StartTraining(straight, 6000, false, workers)), 0);
  EXPECT_EQ(higher::MetricsWithoutWallTime(dir), higher::MetricsWithoutWallTime(straight));
}

// A loopback port no process listens on now (the kernel's pick).
int FreePort() {
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t length = sizeof(address);
  bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address));
  getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length);
  close(fd);
  return ntohs(address.sin_port);
}

// Ranks started by hand with --max-restarts: rank 1 is SIGKILLed; rank 0 returns to the rendezvous
// and waits there; rank 1 started again by hand with --resume rejoins, and the run ends as an
// uninterrupted one, its commands.txt saying why it restarted.
TEST(CliDistributed, RanksStartedByHandWaitForALostRankAndResume) {
  const std::string dir = testing::TempDir() + "/cli_hand_restart", straight = dir + "_straight";
  const std::string errors0 = dir + ".rank0.stderr", errors1 = dir + ".rank1.stderr";
  for (const std::string& run : {dir, dir + "_rank1", straight}) std::filesystem::remove_all(run);
  const std::string master = "127.0.0.1:" + std::to_string(FreePort());
  auto rank_options = [&](int rank) {
    return std::vector<std::string>{"--rank", std::to_string(rank), "--world-size", "2", "--master", master,
                                    "--rank-timeout", "10", "--max-restarts", "2", "--seed", "4"};
  };
  const pid_t rank0 = StartTraining(dir, 4000, false, rank_options(0), errors0);
  pid_t rank1 = StartTraining(dir + "_rank1", 4000, false, rank_options(1), errors1);
  for (int i = 0; i < 600 && !std::filesystem::exists(dir + "/checkpoint.bin"); ++i) usleep(100000);
  ASSERT_TRUE(std::filesystem::exists(dir + "/checkpoint.bin")) << ReadText(errors0);
  kill(rank1, SIGKILL);
  WaitExit(rank1);
  for (int i = 0; i < 300 && ReadText(errors0).find("waiting for the group to re-form") == std::string::npos; ++i) usleep(100000);
  ASSERT_NE(ReadText(errors0).find("restart 1 of 2 in 1 s: waiting for the group to re-form"), std::string::npos) << ReadText(errors0);
  rank1 = StartTraining(dir + "_rank1", 4000, true, rank_options(1), errors1);
  EXPECT_EQ(WaitExit(rank1), 0) << ReadText(errors1);
  EXPECT_EQ(WaitExit(rank0), 0) << ReadText(errors0);
  const std::string commands = ReadText(dir + "/commands.txt");
  EXPECT_NE(commands.find(", restart 1 of 2 after rank 0: "), std::string::npos) << commands;

  EXPECT_EQ(WaitExit(StartTraining(straight, 4000, false, {"--workers", "2", "--seed", "4"})), 0);
  EXPECT_EQ(higher::MetricsWithoutWallTime(dir), higher::MetricsWithoutWallTime(straight));
}

// A master that accepts connections but never answers (here a socket that listens and is never
// read) stops the rank with a one-line error after the rendezvous's time (#37: it hung past
// --rank-timeout).
TEST(CliDistributed, AMasterThatNeverAnswersIsNamedWithinTheTimeout) {
  const int listener = socket(AF_INET, SOCK_STREAM, 0);
  ASSERT_GE(listener, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  ASSERT_EQ(bind(listener, reinterpret_cast<sockaddr*>(&address), sizeof(address)), 0);
  ASSERT_EQ(listen(listener, 8), 0);
  socklen_t length = sizeof(address);
  getsockname(listener, reinterpret_cast<sockaddr*>(&address), &length);
  const std::string master = "127.0.0.1:" + std::to_string(ntohs(address.sin_port));
  const auto started = std::chrono::steady_clock::now();
  const Output out = RunHigher("train --rank 1 --world-size 2 --master " + master + " --rank-timeout 2 --steps 100 --out " +
                               testing::TempDir() + "/cli_silent_master");
  const auto took = std::chrono::steady_clock::now() - started;
  close(listener);
  EXPECT_EQ(out.exit_code, 1) << out.text;
  EXPECT_NE(out.text.find("rank 1: the rendezvous at " + master + " did not finish within 9 s"), std::string::npos) << out.text;
  EXPECT_EQ(Lines(out.text), 1) << out.text;
  EXPECT_LT(took, std::chrono::seconds(30));
}

// No rank outlives its launcher: SIGKILL of `train --workers 2` stops both ranks (they
// checkpoint on the SIGTERM their parent's death sends), and the run resumes to its end (#37:
// they trained on as orphans and kept the lock).
TEST(CliDistributed, RanksDieWithTheirLauncher) {
  const std::string dir = testing::TempDir() + "/cli_workers_orphans";
  const std::string errors = testing::TempDir() + "/cli_workers_orphans.stderr";
  std::filesystem::remove_all(dir);
  const std::vector<std::string> workers = {"--workers", "2", "--rank-timeout", "10"};
  const pid_t launcher = StartTraining(dir, 1000000, false, workers, errors);
  ASSERT_TRUE(WaitForMetrics(dir, 1));
  std::vector<pid_t> ranks;
  for (const int rank : {0, 1}) {
    ranks.push_back(LastRankPid(errors, rank));
    ASSERT_GT(ranks.back(), 0) << ReadText(errors);
  }
  kill(launcher, SIGKILL);
  WaitExit(launcher);
  // Both ranks end: no such process, or one left for its new parent to reap.
  auto gone = [](pid_t pid) {
    const std::string stat = ReadText("/proc/" + std::to_string(pid) + "/stat");
    const size_t state = stat.rfind(") ");
    return stat.empty() || (state != std::string::npos && stat[state + 2] == 'Z');
  };
  bool ended = false;
  for (int i = 0; i < 300 && !ended; ++i) {
    ended = gone(ranks[0]) && gone(ranks[1]);
    if (!ended) usleep(100000);
  }
  ASSERT_TRUE(ended) << ReadText(errors);
  // They checkpointed as they stopped: the run goes on from there to 2000 env steps more.
  const std::string checkpoint = ReadText(dir + "/checkpoint.bin");
  const size_t at = checkpoint.find("\"env_steps\":");
  ASSERT_NE(at, std::string::npos);
  const int64_t steps = std::stoll(checkpoint.substr(at + 12));
  EXPECT_EQ(WaitExit(StartTraining(dir, steps + 2000, true, workers, errors)), 0) << ReadText(errors);
}

// A group run resumes as typed: `train --resume --workers 2 --out RUN --steps M` takes the seed,
// the relabel source and every --set from the run, and its metrics are the uninterrupted group
// run's (#37).
TEST(CliDistributed, AGroupRunResumedAsTypedIsTheUninterruptedRun) {
  const std::string straight = testing::TempDir() + "/cli_group_straight", resumed = testing::TempDir() + "/cli_group_resumed";
  std::filesystem::remove_all(straight);
  std::filesystem::remove_all(resumed);
  const std::string settings = " --workers 2 --seed 3 --relabel oracle --set env.num_blocks=2 --set agent.eval_every=1000"
                               " --set agent.eval_episodes=16 --set agent.num_envs=4 --set agent.learning_starts=200";
  ASSERT_EQ(RunHigher("train --steps 2000" + settings + " --out " + straight).exit_code, 0);
  ASSERT_EQ(RunHigher("train --steps 1000" + settings + " --out " + resumed).exit_code, 0);
  const Output continued = RunHigher("train --resume --workers 2 --steps 2000 --out " + resumed);
  ASSERT_EQ(continued.exit_code, 0) << continued.text;
  EXPECT_EQ(higher::MetricsWithoutWallTime(resumed), higher::MetricsWithoutWallTime(straight));
}

// Launch values are checked before anything trains: one line, and no run directory made.
TEST(CliDistributed, BadLaunchArgumentsAreRefusedBeforeTraining) {
  const std::string dir = testing::TempDir() + "/cli_bad_launch";
  std::filesystem::remove_all(dir);
  const std::string train = "train --steps 100 --out " + dir + " ";
  struct Case {
    std::string arguments, expected;
    int exit_code;
  };
  const std::vector<Case> cases = {
      {"--rank 2 --world-size 2 --master 127.0.0.1:29500", "expected 0 to 1 for --world-size 2", 2},
      {"--rank 1 --world-size 2", "--master: needs HOST:PORT of rank 0", 2},
      {"--rank 1 --world-size 2 --master localhost", "expected HOST:PORT", 2},
      {"--workers 2 --rank 0", "excludes", 2},
      {"--workers 0", "--workers", 2},
      {"--rank 1 --world-size 2 --master 127.0.0.1:9 --rank-timeout 2", "rank 1 cannot reach the master at 127.0.0.1:9", 1},
      // A bad rank is told in one short line (#37: a 300-digit range).
      {"--rank -1 --world-size 2 --master 127.0.0.1:29500", "--rank: Value -1 not in range 0 to 1023", 2},
      {"--rank abc --world-size 2 --master 127.0.0.1:29500", "--rank", 2},
  };
  for (const Case& c : cases) {
    const Output out = RunHigher(train + c.arguments);
    EXPECT_EQ(out.exit_code, c.exit_code) << c.arguments << "\n" << out.text;
    EXPECT_LT(out.text.size(), 400u) << c.arguments << "\n" << out.text;
    EXPECT_NE(out.text.find(c.expected), std::string::npos) << c.arguments << "\n" << out.text;
    EXPECT_FALSE(std::filesystem::exists(dir)) << c.arguments;
  }
  // torchrun's variables are read too.
  setenv("RANK", "one", 1);
  setenv("WORLD_SIZE", "2", 1);
  const Output environment = RunHigher(train);
  unsetenv("RANK");
  unsetenv("WORLD_SIZE");
  EXPECT_EQ(environment.exit_code, 2) << environment.text;
  EXPECT_NE(environment.text.find("RANK: expected a whole number, got \"one\""), std::string::npos) << environment.text;
  EXPECT_FALSE(std::filesystem::exists(dir));
  // WORLD_SIZE has --world-size's bounds (#37: WORLD_SIZE=0 trained as one process).
  setenv("WORLD_SIZE", "0", 1);
  const Output zero = RunHigher(train);
  unsetenv("WORLD_SIZE");
  EXPECT_EQ(zero.exit_code, 2) << zero.text;
  EXPECT_NE(zero.text.find("WORLD_SIZE: expected 1 to 1024, got \"0\""), std::string::npos) << zero.text;
  EXPECT_FALSE(std::filesystem::exists(dir));
}

// higher report: one page with its images beside it, every text from the run escaped; opened in
// headless Chromium, every image loads, every episode GIF shows its blocks, and the screenshot is
// a page, not a blank.
TEST(CliReport, APageOfTheRunOpensInABrowserWithEveryImage) {
  const std::string dir = testing::TempDir() + "/cli_report";
  std::filesystem::remove_all(dir);
  const std::string run = dir + "/a<b&c";  // a run name a page must escape
  std::filesystem::create_directories(dir);
  std::filesystem::copy(kModel, run, std::filesystem::copy_options::recursive);
  std::ofstream(run + "/commands.txt") << "# a start\nhigher train --set 'env.task_weights={\"near\": 1}' --out 'a<b&c'\n";
  // The last evaluation's table gives a rate its interval from the episodes behind it, and none
  // where the line records none (as lines written before the counts).
  std::vector<nlohmann::json> lines;
  {
    std::ifstream in(run + "/metrics.jsonl");
    for (std::string line; std::getline(in, line);) lines.push_back(nlohmann::json::parse(line));
  }
  ASSERT_FALSE(lines.empty());
  lines.back()["success_heldout_by_kind"]["relation"] = 0.5;
  lines.back()["episodes_heldout_by_kind"]["relation"] = 10;
  for (const char* key : {"episodes_train", "episodes_train_by_kind"}) lines.back().erase(key);
  {
    std::ofstream out(run + "/metrics.jsonl");
    for (const nlohmann::json& line : lines) out << line.dump() << "\n";
  }
  const Output out = RunHigher("report '" + run + "' --out " + dir + "/page");
  ASSERT_EQ(out.exit_code, 0) << out.text;
  const std::string page = ReadText(dir + "/page/index.html");
  EXPECT_NE(page.find("a&lt;b&amp;c"), std::string::npos);
  EXPECT_EQ(page.find("a<b&c"), std::string::npos);
  EXPECT_NE(page.find("higher train --set &#39;env.task_weights={&quot;near&quot;: 1}&#39;"), std::string::npos);
  EXPECT_NE(page.find("<td>50.0% <small>[23.7, 76.3] of 10</small></td>"), std::string::npos);
  const size_t training_row = page.find("<tr><td>training goals</td>");
  ASSERT_NE(training_row, std::string::npos);
  const std::string training = page.substr(training_row, page.find("</tr>", training_row) - training_row);
  EXPECT_EQ(training.find("<small>"), std::string::npos) << "an interval where the run recorded no episodes: " << training;
  EXPECT_EQ(page.find("http"), std::string::npos) << "the page reaches for the network";
  EXPECT_EQ(page.find("<script"), std::string::npos);
  int images = 0, gifs = 0;
  for (size_t at = page.find("src=\""); at != std::string::npos; at = page.find("src=\"", at + 1)) {
    const std::string file = page.substr(at + 5, page.find('"', at + 5) - at - 5);
    const std::string bytes = ReadText(dir + "/page/" + file);
    EXPECT_TRUE(bytes.substr(1, 3) == "PNG" || bytes.substr(0, 6) == "GIF89a") << file;
    gifs += file.size() > 4 && file.substr(file.size() - 4) == ".gif";
    ++images;
  }
  EXPECT_GE(images - gifs, 6);  // splits, kinds, the generator's precision and labels, loss, Q, time
  EXPECT_GE(gifs, 2);           // episodes of the agent, successes and failures
  EXPECT_NE(page.find("success: "), std::string::npos);

  if (RunShellCommand("command -v chromium").text.empty()) {
    GTEST_SKIP() << "chromium is not installed (bash scripts/install-deps.sh installs it): the page was not opened";
  }
  // The browser: a copy of the page that counts its images that did not load and, in each
  // episode GIF as the browser draws it, the strongly coloured pixels above the caption band
  // (the lowest fifth): the blocks (the table and the captions are grey and white).
  std::string checked = page;
  checked.insert(checked.find("</body>"),
                 "<script>window.onload=function(){var b=0,shown=[];for(var i of document.images){"
                 "if(!(i.complete&&i.naturalWidth>0)){b++;continue;}if(!/\\.gif$/.test(i.src))continue;"
                 "var c=document.createElement('canvas');c.width=i.naturalWidth;c.height=i.naturalHeight;"
                 "var x=c.getContext('2d');x.drawImage(i,0,0);"
                 "var d=x.getImageData(0,0,c.width,Math.floor(c.height*4/5)).data,n=0;"
                 "for(var p=0;p<d.length;p+=4){if(Math.max(d[p],d[p+1],d[p+2])-Math.min(d[p],d[p+1],d[p+2])>80)n++;}"
                 "shown.push(n);}"
                 "document.body.setAttribute('data-broken',b);document.body.setAttribute('data-block-pixels',shown.join(' '));}"
                 "</script>");
  std::ofstream(dir + "/page/check.html") << checked;
  const std::string chromium = "timeout 120 chromium --headless --no-sandbox --disable-gpu --hide-scrollbars ";
  const std::string dom = RunShellCommand(chromium + "--allow-file-access-from-files --virtual-time-budget=5000 --dump-dom file://" +
                                          dir + "/page/check.html 2>/dev/null").text;
  EXPECT_NE(dom.find("data-broken=\"0\""), std::string::npos) << dom.substr(0, 300);
  // Three blocks at 320x240 show about 250-300 such pixels; one block hidden would leave ~2/3.
  const size_t shown_at = dom.find("data-block-pixels=\"");
  ASSERT_NE(shown_at, std::string::npos) << dom.substr(0, 300);
  std::istringstream shown(dom.substr(shown_at + 19, dom.find('"', shown_at + 19) - shown_at - 19));
  int gifs_seen = 0;
  for (int pixels; shown >> pixels; ++gifs_seen) EXPECT_GE(pixels, 180) << "GIF " << gifs_seen << " hides its blocks";
  EXPECT_EQ(gifs_seen, gifs);
  RunShellCommand(chromium + "--window-size=1100,2400 --screenshot=" + dir + "/page/shot.png file://" + dir + "/page/index.html 2>&1");
  const std::string shot = ReadText(dir + "/page/shot.png");
  EXPECT_EQ(shot.substr(1, 3), "PNG");
  EXPECT_GT(shot.size(), 50000u) << "a blank page compresses to a few kB";
}

}  // namespace

namespace {

// A run directory with these metrics lines and config, as training leaves one.
void WriteRun(const std::string& dir, const std::string& config, const std::vector<std::string>& lines) {
  std::filesystem::create_directories(dir);
  std::ofstream(dir + "/config.json") << config;
  std::ofstream metrics(dir + "/metrics.jsonl");
  for (const std::string& line : lines) metrics << line << "\n";
}

nlohmann::json PlotPoints(const std::string& arguments) {
  const Output out = RunHigher("plot " + arguments + " --json");
  EXPECT_EQ(out.exit_code, 0) << out.text;
  return out.exit_code == 0 ? nlohmann::json::parse(out.text) : nlohmann::json::array();
}

TEST(CliReport, CurveBandsAre95PercentIntervals) {
  const std::string dir = testing::TempDir() + "/cli_bands";
  std::filesystem::remove_all(dir);
  // One run: its rate out of the episodes it was measured on (Wilson); the generator's
  // precision out of its labels, the same way.
  WriteRun(dir + "/one", "{\"one\": 1}",
           {R"({"env_steps": 1000, "relabel": "higher", "success_heldout": 0.5, "episodes_heldout": 10, )"
            R"("generator_precision_by_kind": {"relation": 1.0}, "generator_labels_by_kind": {"relation": 100}})"});
  nlohmann::json curves = PlotPoints(dir + "/one --metric success_heldout");
  ASSERT_EQ(curves.size(), 1u);
  nlohmann::json point = curves[0]["points"][0];
  EXPECT_EQ(point["band"], "episodes");
  EXPECT_NEAR(point["ci95"][0].get<double>(), 0.2366, 1e-4);
  EXPECT_NEAR(point["ci95"][1].get<double>(), 0.7634, 1e-4);
  curves = PlotPoints(dir + "/one --metric generator_precision --by-kind");
  ASSERT_EQ(curves.size(), 1u);
  EXPECT_NEAR(curves[0]["points"][0]["ci95"][0].get<double>(), 0.9630, 1e-4);

  // Three seeds of one config: the mean and Student's t over them, kept within [0, 1].
  for (const auto& [seed, rate] : std::vector<std::pair<int, double>>{{0, 0.8}, {1, 0.9}, {2, 1.0}}) {
    WriteRun(dir + "/seed" + std::to_string(seed), "{\"three\": 1}",
             {R"({"env_steps": 1000, "relabel": "oracle", "episodes_heldout": 10, "success_heldout": )" + std::to_string(rate) + "}"});
  }
  curves = PlotPoints(dir + "/seed0 " + dir + "/seed1 " + dir + "/seed2 --metric success_heldout");
  ASSERT_EQ(curves.size(), 1u);
  point = curves[0]["points"][0];
  EXPECT_EQ(point["band"], "seeds");
  EXPECT_EQ(point["runs"], 3);
  EXPECT_NEAR(point["mean"].get<double>(), 0.9, 1e-9);
  EXPECT_NEAR(point["ci95"][0].get<double>(), 0.9 - 4.303 * 0.1 / std::sqrt(3.0), 1e-6);
  EXPECT_DOUBLE_EQ(point["ci95"][1].get<double>(), 1.0);

  // A figure with no trials recorded (as runs before the episode counts), in one run: no band
  // is invented.
  WriteRun(dir + "/old", "{\"old\": 1}", {R"({"env_steps": 1000, "relabel": "none", "success_heldout": 0.5})"});
  point = PlotPoints(dir + "/old --metric success_heldout")[0]["points"][0];
  EXPECT_EQ(point["band"], "none");
  EXPECT_EQ(point["ci95"][0], point["ci95"][1]);
}

// A run without an agent (its metrics alone) still gets its page, which says why it has no
// episodes; an --out that cannot be a folder is named.
TEST(CliReport, ARunWithoutAnAgentStillGetsItsPage) {
  const std::string dir = testing::TempDir() + "/cli_no_agent";
  std::filesystem::remove_all(dir);
  WriteRun(dir + "/one", "{}", {R"({"env_steps": 1000, "relabel": "oracle", "success_heldout": 0.5, "episodes_heldout": 10})"});
  const Output page = RunHigher("report " + dir + "/one --out " + dir + "/one_page");
  ASSERT_EQ(page.exit_code, 0) << page.text;
  EXPECT_NE(ReadText(dir + "/one_page/index.html").find("none filmed: " + dir + "/one: no checkpoint.bin or agent.bin"),
            std::string::npos);
  const Output nowhere = RunHigher("report " + dir + "/one --out /dev/null/page");
  EXPECT_EQ(nowhere.exit_code, 1);
  EXPECT_NE(nowhere.text.find("--out /dev/null/page: cannot create the folder (Not a directory)"), std::string::npos)
      << nowhere.text;
}

}  // namespace
