#include <sstream>

#include "data/dataset_tools.h"

namespace higher {

void DatasetStats::Add(const Record& record) {
  ++records;
  const bool is_episode = record.kind == Record::Kind::kEpisode;
  const std::string& instruction = is_episode ? record.episode.instruction : record.pair.instruction;
  const std::optional<Goal>& goal = is_episode ? record.episode.goal : record.pair.goal;
  if (is_episode) {
    ++episodes;
    successes += record.episode.success ? 1 : 0;
    ++lengths[record.episode.steps()];
  } else {
    ++pairs;
    nothing_pairs += instruction.empty() ? 1 : 0;
  }
  if (goal) {
    const int kind = static_cast<int>(goal->kind);
    ++by_kind[kind];
    if (is_episode && record.episode.success) ++successes_by_kind[kind];
    if (goal->kind == GoalKind::kRelation) ++by_relation[static_cast<int>(goal->relation)];
  }
  std::istringstream text(NormalizeText(instruction));
  for (std::string word; text >> word;) ++words[word];
}

DatasetStats CheckDataset(const std::string& path, bool skip_bad) {
  DatasetStats stats;
  RecordReader reader(path, skip_bad);
  Record record;
  while (reader.Next(&record)) stats.Add(record);
  stats.skipped = reader.skipped();
  stats.skipped_errors = reader.skipped_errors();
  return stats;
}

nlohmann::json DatasetStats::ToJson() const {
  nlohmann::json kinds, relations, length_histogram = nlohmann::json::object();
  for (int k = 0; k < kNumGoalKinds; ++k) {
    const char* name = GoalKindName(static_cast<GoalKind>(k));
    kinds[name] = {{"records", by_kind[k]}, {"successes", successes_by_kind[k]}};
  }
  for (int r = 0; r < kNumRelations; ++r) relations[RelationName(static_cast<Relation>(r))] = by_relation[r];
  for (const auto& [length, count] : lengths) length_histogram[std::to_string(length)] = count;
  // Vocabulary coverage: the grammar's words seen in the instructions.
  const std::vector<std::string> vocabulary = Vocabulary();
  nlohmann::json missing = nlohmann::json::array();
  for (const std::string& word : vocabulary) {
    if (words.count(word) == 0) missing.push_back(word);
  }
  return {{"records", records},
          {"episodes", episodes},
          {"pairs", pairs},
          {"nothing_pairs", nothing_pairs},
          {"skipped", skipped},
          {"skipped_errors", skipped_errors},
          {"success_rate", episodes > 0 ? static_cast<double>(successes) / episodes : 0.0},
          {"by_kind", kinds},
          {"by_relation", relations},
          {"lengths", length_histogram},
          {"vocabulary_coverage",
           static_cast<double>(vocabulary.size() - missing.size()) / vocabulary.size()},
          {"vocabulary_missing", missing},
          {"distinct_words", words.size()}};
}

std::string DatasetStats::ToText() const {
  const nlohmann::json json = ToJson();
  std::ostringstream out;
  out << records << " records (" << episodes << " episodes, " << pairs << " pairs";
  if (nothing_pairs > 0) out << ", " << nothing_pairs << " of them over which nothing was achieved";
  out << "), " << skipped << " bad lines skipped\n";
  if (episodes > 0) {
    out << "success rate " << json["success_rate"].get<double>() << "\nepisode lengths:";
    for (const auto& [length, count] : lengths) out << " " << length << ":" << count;
    out << "\n";
  }
  out << "by goal kind:";
  for (int k = 0; k < kNumGoalKinds; ++k) {
    out << " " << GoalKindName(static_cast<GoalKind>(k)) << " " << by_kind[k];
    if (episodes > 0) out << " (" << successes_by_kind[k] << " solved)";
  }
  out << "\nrelations:";
  for (int r = 0; r < kNumRelations; ++r) out << " " << RelationName(static_cast<Relation>(r)) << " " << by_relation[r];
  out << "\nvocabulary coverage " << json["vocabulary_coverage"].get<double>() << " ("
      << json["distinct_words"].get<size_t>() << " distinct words";
  if (!json["vocabulary_missing"].empty()) out << "; never used: " << json["vocabulary_missing"].dump();
  out << ")\n";
  for (const std::string& error : skipped_errors) out << "skipped " << error << "\n";
  return out.str();
}

}  // namespace higher
