// What `higher train` and the training benchmarks (bench learn, bench compare) share: the
// config's sections as TrainOptions, and training with a progress bar.
#pragma once

#include <string>

#include <nlohmann/json.hpp>

#include "agent/train.h"
#include "cli/config_file.h"

namespace higher {

// "none", "oracle" or "higher" (CLI11 checks the name).
RelabelKind ParseRelabel(const std::string& name);

// The config's sections in fresh TrainOptions. With --relabel higher, the generator's source,
// started from `pretrained` or else from generator.start_from (empty: from scratch).
TrainOptions OptionsFromConfig(const ProjectConfig& config, RelabelKind relabel, const std::string& pretrained = "");

// Trains with a progress bar; returns the last metrics line.
nlohmann::json TrainWithProgress(TrainOptions options, const std::string& label);

}  // namespace higher
