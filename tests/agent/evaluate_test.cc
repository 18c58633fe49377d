#include "agent/evaluate.h"

#include <gtest/gtest.h>

#include "agent/relabel.h"
#include "envs/language.h"

namespace higher {
namespace {

struct Fixture {
  std::shared_ptr<const WorldModel> model = std::make_shared<const WorldModel>(EnvConfig{});
  Tokenizer tokenizer = Tokenizer::Train(GrammarCorpus(), TokenizerConfig{});
  Learner learner{AgentConfig{}, ObservationSize(3), 3 * kNumDirections, tokenizer.vocab_size(),
                  tokenizer.max_length(), 3, ColourTokenIds(tokenizer)};
};

// A user's instructions are each asked in a scene where they are open, under their own text,
// and the episode records replay to the same outcome.
TEST(Evaluate, InstructionsAreAskedInScenesWhereTheyAreOpen) {
  Fixture f;
  EvalSpec spec;
  spec.episodes = 12;
  for (const char* text : {"push the red block left of the blue block", "move the green cube into the centre",
                           "slide the yellow box near the purple box"}) {
    spec.instructions.emplace_back(text, Parse(text).goal);
  }
  std::vector<EvalEpisode> episodes;
  const EvalResult result = Evaluate(f.learner, f.model, f.tokenizer, spec, &episodes);
  ASSERT_EQ(episodes.size(), 12u);
  EXPECT_EQ(result.episodes, 12);
  EXPECT_EQ(result.episodes_by_kind[0] + result.episodes_by_kind[1] + result.episodes_by_kind[2], 12);
  EXPECT_EQ(result.episodes_by_kind[static_cast<int>(GoalKind::kRelation)], 4);

  BlockWorld world(f.model);
  std::vector<float> observation(world.observation_size());
  int successes = 0;
  for (size_t e = 0; e < episodes.size(); ++e) {
    const EvalEpisode& episode = episodes[e];
    EXPECT_EQ(episode.text, spec.instructions[e % 3].first);
    world.Reset(episode.seed, observation.data());
    EXPECT_TRUE(GoalOpen(world.oracle(), episode.goal, world.State())) << "episode " << e;
    world.SetGoal(episode.goal);
    StepResult step;
    for (int action : episode.actions) world.Step(action, observation.data(), &step);
    EXPECT_EQ(step.terminated, episode.success) << "episode " << e;
    EXPECT_TRUE(episode.success || static_cast<int>(episode.actions.size()) == world.config().max_steps);
    successes += episode.success;
  }
  EXPECT_EQ(successes, result.successes);

  // The same scenes and the same network give the same figures.
  const EvalResult again = Evaluate(f.learner, f.model, f.tokenizer, spec);
  EXPECT_EQ(again.successes, result.successes);
  EXPECT_EQ(again.steps_of_successes, result.steps_of_successes);
}

TEST(Evaluate, SampledTasksComeInEqualSharesOfKindsAndTheJsonHasItsFields) {
  Fixture f;
  EvalSpec spec;
  spec.episodes = 30;
  spec.goals = GoalSplit::kHeldout;
  const nlohmann::json json = Evaluate(f.learner, f.model, f.tokenizer, spec).ToJson();
  for (const char* field : {"success", "success_ci95", "episodes", "by_kind", "by_kind_ci95", "episodes_by_kind",
                            "by_relation", "mean_steps_to_success"}) {
    EXPECT_TRUE(json.contains(field)) << field;
  }
  for (const char* kind : {"relation", "region", "near"}) EXPECT_EQ(json["episodes_by_kind"][kind], 10) << kind;
  EXPECT_LE(json["success_ci95"][0].get<double>(), json["success"].get<double>());
  EXPECT_GE(json["success_ci95"][1].get<double>(), json["success"].get<double>());
}

}  // namespace
}  // namespace higher
