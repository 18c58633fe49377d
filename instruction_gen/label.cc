#include "instruction_gen/label.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <memory>
#include <vector>

#include "data/records.h"
#include "envs/block_world.h"
#include "envs/config.h"
#include "envs/language.h"
#include "envs/oracle.h"

namespace higher {
namespace {

// The first of a row's descriptions that relabelling could use: it names a goal (not "nothing"),
// parses, is likely enough and names a training goal (a held-out goal said the other way round
// when that is a training goal, as the relabel source does). "" when none is.
std::string UsableLabel(const Descriptions& d, int row, const Tokenizer& tokenizer, double min_probability) {
  for (int k = 0; k < d.per_row; ++k) {
    if (d.count(row, k) <= 2 || std::exp(d.log_prob(row, k)) < min_probability) continue;
    ParseResult parsed = Parse(tokenizer.Decode(d.ids(row, k), d.count(row, k)));
    if (!parsed.ok) continue;
    if (SplitOf(parsed.goal) != GoalSplit::kTrain) parsed.goal = OtherWayRound(parsed.goal);
    if (SplitOf(parsed.goal) == GoalSplit::kTrain) return Describe(parsed.goal);
  }
  return "";
}

}  // namespace

nlohmann::json LabelSummary::ToJson() const {
  nlohmann::json by_kind = nlohmann::json::object();
  int64_t labels = 0, right = 0;
  for (int kind = 0; kind < kNumVerdictKinds; ++kind) {
    if (judged[kind] == 0) continue;
    by_kind[VerdictKindName(kind)] = {{"labels", judged[kind]},
                                      {"precision", static_cast<double>(correct[kind]) / judged[kind]}};
    if (kind == kVerdictNothing) continue;
    labels += judged[kind];
    right += correct[kind];
  }
  return {{"episodes", episodes},
          {"labelled", labelled},
          {"unlabelled", episodes - labelled},
          {"precision", labels > 0 ? static_cast<double>(right) / labels : 0.0},
          {"by_kind", by_kind},
          {"episodes_per_s", seconds > 0 ? episodes / seconds : 0.0},
          {"wall_s", seconds}};
}

LabelSummary LabelEpisodes(const OpenedGenerator& generator, const EnvConfig& env, const std::string& in_path,
                           const LabelOptions& options, AtomicFile* out, const std::function<void(int64_t)>& progress) {
  const auto start_time = std::chrono::steady_clock::now();
  const Oracle oracle(env);
  const std::vector<int> counts = BlockCounts(env);
  LabelSummary summary;
  int batch_size = 0;  // the observation size of the batch's episodes (one block count a batch)
  RecordReader reader(in_path, false);
  std::vector<EpisodeRecord> batch;
  std::vector<float> starts, ends;

  // Decodes the batch's episodes together, writes them labelled and judges the labels.
  auto flush = [&] {
    const int n = static_cast<int>(batch.size());
    if (n == 0) return;
    const Descriptions d = generator.network->Beam(starts.data(), ends.data(), n, options.beam, options.beam, batch_size);
    for (int i = 0; i < n; ++i) {
      EpisodeRecord& episode = batch[i];
      episode.instruction = UsableLabel(d, i, *generator.tokenizer, options.min_probability);
      episode.goal.reset();
      episode.achieved.clear();
      episode.success = !episode.instruction.empty();
      summary.labelled += episode.success ? 1 : 0;
      const DescriptionVerdict verdict = JudgeDescription(oracle, episode.instruction, episode.state(0),
                                                          episode.state(episode.steps()), episode.num_blocks);
      summary.judged[verdict.kind] += 1;
      summary.correct[verdict.kind] += verdict.achieved ? 1 : 0;
      out->Write(EpisodeToJson(episode) + "\n");
    }
    summary.episodes += n;
    if (progress) progress(summary.episodes);
    batch.clear();
    starts.clear();
    ends.clear();
  };

  for (Record record; reader.Next(&record);) {
    if (record.kind != Record::Kind::kEpisode) {
      throw std::runtime_error(in_path + ":" + std::to_string(reader.line()) + ": a pair record; data label labels episodes");
    }
    if (std::find(counts.begin(), counts.end(), record.episode.num_blocks) == counts.end()) {
      throw std::runtime_error(in_path + ":" + std::to_string(reader.line()) + ": an episode of " +
                               std::to_string(record.episode.num_blocks) + " blocks; the config has " +
                               BlockCountsText(counts));
    }
    const EpisodeRecord& episode = record.episode;
    const int size = ObservationSize(episode.num_blocks);
    if (size != batch_size) flush();
    batch_size = size;
    starts.insert(starts.end(), episode.state(0), episode.state(0) + size);
    ends.insert(ends.end(), episode.state(episode.steps()), episode.state(episode.steps()) + size);
    batch.push_back(std::move(record.episode));
    if (static_cast<int>(batch.size()) == options.batch) flush();
  }
  flush();
  summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_time).count();
  return summary;
}

}  // namespace higher
