// Play data labelled in hindsight by a generator (`higher data label`): each episode gets the
// generator's description of what it achieved, its last state described from its first. The
// oracle never labels; it only judges the labels afterwards, for the report.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <string>

#include <nlohmann/json.hpp>

#include "base/file_util.h"
#include "envs/config.h"
#include "envs/oracle.h"
#include "instruction_gen/offline.h"

namespace higher {

struct LabelOptions {
  int beam = 4;                  // descriptions considered per episode, best first
  double min_probability = 0.15; // a description less likely than this is not used
  int batch = 256;               // episodes decoded together
};

struct LabelSummary {
  int64_t episodes = 0;
  int64_t labelled = 0;  // episodes given an instruction; the others stay unlabelled
  // The oracle's verdicts on the labels (and, as "nothing", on the episodes left unlabelled),
  // by VerdictKindName: how many, and how many were right.
  std::array<int64_t, kNumVerdictKinds> judged{}, correct{};
  double seconds = 0;
  nlohmann::json ToJson() const;
};

// Reads the episode records of `in_path` (labelled or not), writes each to `out` with the
// generator's label as its instruction (success true: the generator says it holds at the end)
// and no goal or achieved list; an episode the generator says nothing of, or none of whose
// descriptions are usable (unparsed, held-out goals, too unlikely), is written unlabelled.
// Throws std::runtime_error naming FILE:LINE for an episode of another block count.
LabelSummary LabelEpisodes(const OpenedGenerator& generator, const EnvConfig& env, const std::string& in_path,
                           const LabelOptions& options, AtomicFile* out, const std::function<void(int64_t)>& progress);

}  // namespace higher
